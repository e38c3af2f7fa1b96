"""Carry out a mission over the link: ask for a leg, drive it, report it, until done.

`drive(leg)` drives one leg and returns the completion time (or None if it was interrupted:
the leg will be served again). Unanswered queries are simply asked again on the next round.
"""

from __future__ import annotations

from collections.abc import Callable

from protocol.mission import MissionLeg
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.link.mission_client import MissionClient


def run_mission(
    link: AgentLink,
    client: MissionClient,
    drive: Callable[[MissionLeg], float | None],
    *,
    max_rounds: int = 1_000_000,
    clock: Callable[[], float] | None = None,
    wait: Callable[[], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> bool:
    """True once the base says the mission is done. `clock`: the agent's time, sent with each
    request (the base records when a leg was first served). `wait`: called after a query
    went unanswered, before it is asked again (the vehicle holds meanwhile). `stop`: end the
    mission (aborted) when it says so."""
    for _ in range(max_rounds):
        if stop is not None and stop():
            return False
        nxt = client.next_message()
        if nxt is None:
            if client.finished:
                return True
            leg = client.current
            assert leg is not None
            t = drive(leg)
            if t is None:
                client.abandon_current()
            else:
                client.completed(t)
            continue
        kind, msg = nxt
        if kind == "request":
            if clock is not None:
                msg = msg.model_copy(update={"t": clock()})
            reply = link.request_leg(msg)  # type: ignore[arg-type]
            if reply is not None:
                client.on_reply(reply)
            if (reply is None or reply.status == "error") and wait is not None:
                wait()
        else:
            ack = link.report_done(msg)  # type: ignore[arg-type]
            if ack is not None:
                client.on_ack(ack)
            elif wait is not None:
                wait()
    return client.finished
