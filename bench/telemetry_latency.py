"""Telemetry latency on loopback (issue 4): the agent's link publishes `Telemetry` at 10 Hz
through a real Zenoh router; a base-side subscriber decodes each message. Latency is the wall
time from just before `put` to after `decode`, for 300 messages; p50 and p99."""

from __future__ import annotations

import statistics
import threading
import time
from typing import Any

from protocol.keys import Topic, VehicleKeys
from protocol.messages import Telemetry, decode
from protocol.transport import ZenohEndpoints
from transport import Sample, ZenohLink
from vehicle_agent.link.agent_link import AgentLink
from vehicle_agent.sim.harness import free_port

N = 300
RATE_HZ = 10.0


def _telemetry(k: int) -> Telemetry:
    return Telemetry(
        t=k / RATE_HZ, mode="running", x=1.0, y=2.0, theta=0.1, speed=1.0,
        beta=(0.0, 0.0, 0.0, 0.0), phidot=(4.3, 4.3, 4.3, 4.3), torque=(1.0, 1.0, 1.0, 1.0),
        kd=20.9, p_i=0.0, gps_ok=True, position_sigma=0.015, seq=k,
    )  # fmt: skip


def run() -> dict[str, Any]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    router = ZenohLink(ZenohEndpoints(mode="router", listen=[ep]))
    client = ZenohEndpoints(mode="client", connect=[ep])
    base, agent = ZenohLink(client), ZenohLink(client)
    keys = VehicleKeys("bench", "v1")
    sent: dict[int, float] = {}
    lat: list[float] = []
    done = threading.Event()

    def on_sample(sample: Sample) -> None:
        msg = decode(sample.payload, expect=Telemetry)
        t1 = time.perf_counter()
        assert msg.seq is not None
        lat.append(t1 - sent[msg.seq])
        if len(lat) >= N:
            done.set()

    sub = base.declare_subscriber(keys.key(Topic.TELEMETRY), on_sample)
    link = AgentLink(agent, keys)
    time.sleep(0.5)  # let the subscription reach the router
    try:
        for k in range(N):
            msg = _telemetry(k)
            sent[k] = time.perf_counter()
            link.publish(msg)
            time.sleep(1.0 / RATE_HZ)
        done.wait(5.0)
    finally:
        link.close()
        sub.remove()
        for s in (agent, base, router):
            s.close()
    ms = sorted(x * 1e3 for x in lat)
    return {
        "messages": N,
        "received": len(ms),
        "p50_ms": statistics.median(ms),
        "p99_ms": ms[min(len(ms) - 1, int(0.99 * len(ms)))],
        "max_ms": ms[-1],
    }


def report(r: dict[str, Any]) -> str:
    return (
        f"telemetry latency on loopback through a router, {r['received']}/{r['messages']} "
        f"received at {RATE_HZ:g} Hz: p50 {r['p50_ms']:.2f} ms, p99 {r['p99_ms']:.2f} ms, "
        f"max {r['max_ms']:.2f} ms"
    )


if __name__ == "__main__":
    print(report(run()))
