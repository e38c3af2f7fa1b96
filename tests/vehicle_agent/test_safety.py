"""The safety supervisor: which stops latch, which clear by themselves, what resume may do."""

from __future__ import annotations

from typing import get_args

from hypothesis import given
from hypothesis import strategies as st

from protocol.messages import CommandName
from vehicle_agent.safety import SafetyConfig, Supervisor


def halt(sup: Supervisor) -> str | None:
    """(A function, so that mypy does not narrow the property across calls.)"""
    return sup.halt


def _ok(sup: Supervisor, t: float, **kw: object) -> None:
    args: dict[str, object] = {"link_age_s": 0.1, "gps_ok": True, "position_sigma": 0.02}
    args.update(kw)
    sup.update(t, **args)  # type: ignore[arg-type]


def test_pause_brakes_and_resume_releases() -> None:
    sup = Supervisor()
    assert halt(sup) is None and sup.mode() == "running"
    assert sup.command("pause") == (True, None)
    assert halt(sup) == "brake" and sup.mode() == "paused"
    assert sup.command("resume") == (True, None)
    assert halt(sup) is None and sup.mode() == "running"
    assert [(c.reason, c.on) for c in sup.changes()] == [("paused", True), ("paused", False)]


def test_emergency_stop_latches_until_cleared_and_then_waits_for_resume() -> None:
    sup = Supervisor()
    sup.command("emergency_stop")
    assert halt(sup) == "off" and sup.mode() == "emergency_stop"
    ok, why = sup.command("resume")
    assert not ok and why is not None and "clear it first" in why
    _ok(sup, 10.0)  # nothing that clears by itself clears it
    assert halt(sup) == "off"
    assert sup.command("clear_emergency_stop")[0]
    assert halt(sup) == "brake" and sup.mode() == "paused"  # not driving off by itself
    assert sup.command("resume")[0] and halt(sup) is None


def test_link_loss_holds_until_the_link_is_back_and_the_operator_resumes() -> None:
    sup = Supervisor(SafetyConfig(link_timeout_s=2.0))
    _ok(sup, 1.0, link_age_s=1.99)
    assert halt(sup) is None
    _ok(sup, 2.0, link_age_s=2.01)
    assert sup.mode() == "holding" and halt(sup) == "brake"
    ok, why = sup.command("resume")
    assert not ok and why == "the base link is still down"
    _ok(sup, 5.0, link_age_s=0.1)  # back, but it holds until told
    assert sup.mode() == "holding"
    assert sup.command("resume") == (True, None) and halt(sup) is None


def test_link_loss_may_be_configured_to_resume_by_itself() -> None:
    sup = Supervisor(SafetyConfig(auto_resume_on_link=True))
    _ok(sup, 2.0, link_age_s=3.0)
    assert halt(sup) == "brake"
    _ok(sup, 5.0, link_age_s=0.1)
    assert halt(sup) is None


def test_gps_loss_stops_after_the_limit_and_clears_when_the_fix_returns() -> None:
    sup = Supervisor(SafetyConfig(gps_outage_limit_s=5.0))
    _ok(sup, 0.0)
    for k in range(1, 51):  # 5 s without a fix, in 0.1 s ticks
        _ok(sup, k * 0.1, gps_ok=False, position_sigma=0.05)
    assert halt(sup) is None
    _ok(sup, 5.02, gps_ok=False, position_sigma=0.05)
    assert sup.mode() == "holding"
    _ok(sup, 9.0)
    assert halt(sup) is None and not sup.reasons


def test_position_uncertainty_above_the_bound_stops_even_with_a_fix() -> None:
    sup = Supervisor(SafetyConfig(position_sigma_max=0.3))
    _ok(sup, 1.0, position_sigma=0.5)
    assert "gps_lost" in sup.reasons


def test_geofence_stop_refuses_resume_while_outside() -> None:
    sup = Supervisor()
    _ok(sup, 1.0, inside_fence=False)
    assert sup.mode() == "stopped"
    assert not sup.command("resume")[0]
    _ok(sup, 2.0, inside_fence=True)
    assert sup.command("resume")[0] and halt(sup) is None


def test_a_stalled_loop_stops_until_resumed() -> None:
    sup = Supervisor(SafetyConfig(loop_stall_s=0.2))
    _ok(sup, 1.0, tick_late_s=0.19)
    assert halt(sup) is None
    _ok(sup, 2.0, tick_late_s=0.35)
    assert sup.mode() == "stopped" and "350 ms" in sup.reasons["loop_stall"]
    assert sup.command("resume")[0] and halt(sup) is None


def test_a_stall_clears_itself_once_the_loop_keeps_its_rate_again() -> None:
    """One slow tick on a busy computer stops the vehicle, but does not end its job."""
    sup = Supervisor(SafetyConfig(loop_stall_s=0.2, loop_recover_s=1.0))
    _ok(sup, 10.0, tick_late_s=0.65)
    assert sup.mode() == "stopped" and halt(sup) == "brake"
    _ok(sup, 10.5, tick_late_s=0.01)
    _ok(sup, 10.6, tick_late_s=0.3)  # late again while stopped: the recovery starts over
    _ok(sup, 11.5, tick_late_s=0.01)
    assert sup.mode() == "stopped"
    sup.changes()
    _ok(sup, 11.6, tick_late_s=0.01)  # 1 s of punctual ticks since the last late one
    assert sup.mode() == "running" and halt(sup) is None
    assert [(c.reason, c.on) for c in sup.changes()] == [("loop_stall", False)]


def test_a_wheel_fault_stops_the_vehicle_until_the_platform_clears_it() -> None:
    """The CAN platform's fault (a wheel controller silent) is said as a stop, not only logged:
    the heartbeat carries it to the base and the farmer's banner; no resume is needed."""
    sup = Supervisor()
    _ok(sup, 1.0, faults=["no feedback from wheel(s) [2]"])
    assert sup.mode() == "stopped" and halt(sup) == "brake"
    assert sup.reasons["wheel_fault"] == "no feedback from wheel(s) [2]"
    assert sup.command("resume")[0] and halt(sup) == "brake"  # resume cannot clear it
    sup.command("manual")
    _ok(sup, 1.1, faults=["no feedback from wheel(s) [2]"], teleop_age_s=0.0)
    assert halt(sup) == "brake"  # nor can a driver drive on it
    sup.command("auto")
    sup.command("resume")
    sup.changes()
    _ok(sup, 2.0)
    assert halt(sup) is None and sup.mode() == "running"
    assert [(c.reason, c.on) for c in sup.changes()] == [("wheel_fault", False)]


def test_stalls_that_keep_coming_wait_for_the_operator() -> None:
    sup = Supervisor(SafetyConfig(loop_stall_latch=3, loop_stall_window_s=60.0))
    for t in (0.0, 20.0):  # two stalls within a minute: each clears itself
        _ok(sup, t, tick_late_s=0.5)
        _ok(sup, t + 2.0)
        assert halt(sup) is None
    _ok(sup, 50.0, tick_late_s=0.5)  # the third
    assert "waiting for resume" in sup.reasons["loop_stall"]
    _ok(sup, 200.0)
    assert sup.mode() == "stopped"
    assert sup.command("resume")[0] and halt(sup) is None
    _ok(sup, 300.0, tick_late_s=0.5)  # the earlier ones a minute past: this one clears again
    _ok(sup, 302.0)
    assert halt(sup) is None


def test_a_running_vehicle_stopped_by_a_stall_resumes_without_a_pause_first() -> None:
    # the base sends resume to a running job whose vehicle holds (server.jobs.RESUMABLE)
    sup = Supervisor(SafetyConfig(loop_stall_s=0.2, wait_for_start=True))
    assert sup.command("start")[0]
    _ok(sup, 1.0, tick_late_s=0.5)
    assert sup.mode() == "stopped" and halt(sup) == "brake"
    sup.changes()
    ok, why = sup.command("resume")
    assert ok and why is None and halt(sup) is None and sup.mode() == "running"
    assert [(c.reason, c.on) for c in sup.changes()] == [("loop_stall", False)]
    _ok(sup, 1.1, tick_late_s=0.01)  # the next, punctual tick keeps it going
    assert halt(sup) is None and "loop_stall" not in sup.reasons
    _ok(sup, 1.2, tick_late_s=0.3)  # a new stall stops it again
    assert sup.mode() == "stopped"


def test_abort_is_final() -> None:
    sup = Supervisor()
    sup.command("abort")
    assert sup.aborted and sup.mode() == "aborted" and halt(sup) == "brake"
    for name in ("resume", "start", "pause"):
        assert not sup.command(name)[0]
    assert sup.command("emergency_stop")[0] and halt(sup) == "off"


def test_waiting_for_start_holds_until_started() -> None:
    sup = Supervisor(SafetyConfig(wait_for_start=True))
    assert sup.mode() == "idle" and halt(sup) == "brake"
    assert sup.command("start")[0] and halt(sup) is None


def test_manual_mode_drives_on_the_joystick_and_stops_without_it() -> None:
    sup = Supervisor(SafetyConfig(teleop_timeout_s=0.5))
    assert sup.command("manual") == (True, None)
    assert sup.mode() == "manual" and halt(sup) == "brake"  # no joystick state yet
    _ok(sup, 1.0, teleop_age_s=0.05)
    assert halt(sup) is None and sup.manual_speed_limit is None
    _ok(sup, 1.6, teleop_age_s=0.6)  # the dead man's switch
    assert halt(sup) == "brake" and "teleop_lost" in sup.reasons
    _ok(sup, 1.7, teleop_age_s=0.0)
    assert halt(sup) is None
    sup.command("pause")
    assert halt(sup) == "brake"
    assert sup.command("resume")[0] and halt(sup) is None
    sup.command("emergency_stop")
    assert halt(sup) == "off"
    sup.command("clear_emergency_stop")
    assert sup.command("resume")[0] and halt(sup) is None


def test_manual_mode_creeps_back_into_the_geofence_and_hands_back_paused() -> None:
    sup = Supervisor(SafetyConfig(manual_creep_mps=0.3))
    _ok(sup, 1.0, inside_fence=False)
    assert sup.mode() == "stopped" and not sup.command("resume")[0]
    sup.command("manual")
    _ok(sup, 1.1, inside_fence=False)
    assert halt(sup) is None and sup.manual_speed_limit == 0.3
    assert sup.command("resume")[0] and "geofence" in sup.reasons  # still outside
    _ok(sup, 5.0, inside_fence=True)
    assert sup.command("resume")[0] and sup.manual_speed_limit is None
    _ok(sup, 5.1, link_age_s=3.0)  # no base link: the driver sees it, but only creeps
    assert halt(sup) is None and sup.manual_speed_limit == 0.3
    _ok(sup, 5.2)
    sup.command("resume")
    sup.command("auto")
    assert not sup.manual and sup.mode() == "paused" and halt(sup) == "brake"
    assert sup.command("resume")[0] and halt(sup) is None and sup.mode() == "running"


names = st.sampled_from(get_args(CommandName))
inputs = st.fixed_dictionaries(
    {
        "link_age_s": st.floats(0, 5),
        "gps_ok": st.booleans(),
        "position_sigma": st.floats(0, 1),
        "inside_fence": st.booleans(),
        "tick_late_s": st.floats(0, 0.5),
        "teleop_age_s": st.floats(0, 1),
        "faults": st.lists(st.just("no feedback from wheel(s) [1]"), max_size=1),
    }
)


@given(st.lists(st.one_of(names, inputs), max_size=40))
def test_invariants_hold_for_any_sequence(steps: list[object]) -> None:
    """Propulsion is off exactly while an e-stop is latched; the vehicle moves only with no
    reason to stop (in manual mode: none of pause, stall, lost joystick); an e-stop is cleared
    by nothing but its clear command; abort is final."""
    sup = Supervisor()
    t = 0.0
    estop = aborted = False
    for step in steps:
        t += 0.1
        if isinstance(step, str):
            sup.command(step)  # type: ignore[arg-type]
            if step == "emergency_stop":
                estop = True
            elif step == "clear_emergency_stop":
                estop = False
            elif step == "abort" and not aborted:
                aborted = True
        else:
            sup.update(t, **step)  # type: ignore[arg-type]
        assert ("emergency_stop" in sup.reasons) == estop
        assert (halt(sup) == "off") == estop
        if sup.manual:
            stops = {"emergency_stop", "paused", "loop_stall", "teleop_lost", "wheel_fault"}
            assert (halt(sup) is None) == (not stops & set(sup.reasons))
            assert (sup.manual_speed_limit is None) == (
                not {"link_lost", "gps_lost", "geofence"} & set(sup.reasons)
            )
        else:
            assert (halt(sup) is None) == (not sup.reasons and sup.started)
            assert "teleop_lost" not in sup.reasons
        assert sup.aborted == aborted
        if not isinstance(step, str):
            assert ("wheel_fault" in sup.reasons) == bool(step["faults"])  # type: ignore[index]
