"""The tilt low-pass and the wheel-slip detector both estimators run (thesis section 2.1.4;
their settings: `vehicle_agent.estimation.common.GroundConfig`).

Tilt: pitch and roll low-passed over `tilt_tau_s` (the sensor is noisy; the slope changes
slowly) for the gravity feed-forward. Slip: the radar's longitudinal ground speed against the
wheels'; a difference beyond `slip_fraction` of it (and `slip_min_mps`) for `slip_persist_s`
flags slip, and it clears the same way once they agree again. Compiled with the EKF
(`vehicle_agent.accel`): both run every tick.
"""

from __future__ import annotations

from vehicle_agent.estimation.common import GroundConfig


class TiltFilter:
    """First-order low-pass of (pitch, roll) samples with time constant `tau_s`."""

    def __init__(self, tau_s: float) -> None:
        self.tau_s = tau_s
        self.value: tuple[float, float] | None = None
        self._t = 0.0

    def update(self, t: float, tilt: tuple[float, float]) -> tuple[float, float]:
        if self.value is None:
            self.value = tilt
        else:
            a = (t - self._t) / (self.tau_s + t - self._t)
            p, q = self.value
            self.value = (p + a * (tilt[0] - p), q + a * (tilt[1] - q))
        self._t = t
        return self.value


class SlipDetector:
    """The wheels turning faster or slower than the ground passes under them (radar)."""

    def __init__(self, cfg: GroundConfig) -> None:
        self.cfg = cfg
        # read once: a pydantic model's attribute is a Python look-up each
        self._min_mps = cfg.slip_min_mps
        self._fraction = cfg.slip_fraction
        self._persist_s = cfg.slip_persist_s
        self.slip = False
        self.radar: float | None = None  # the radar's last ground speed [m/s]
        self.scale = 1.0  # radar / wheels while they disagree
        self._since: float | None = None  # the radar has disagreed with the flag since

    def check(self, t: float, wheels: float, radar: float) -> bool:
        """Fold in one radar sample against the wheels' longitudinal speed; the flag."""
        self.radar = radar
        off = abs(wheels - radar) > max(self._min_mps, self._fraction * radar)
        if off:
            self.scale = radar / wheels if wheels > 1e-3 else 1.0
        if off == self.slip:
            self._since = None
            return self.slip
        if self._since is None:
            self._since = t
        if t - self._since >= self._persist_s:
            self.slip = off
            self._since = None
        return self.slip
