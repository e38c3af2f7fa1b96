"""What both estimators share: the tilt low-pass and the wheel-slip detector (thesis section
2.1.4), and their settings.

Tilt: pitch and roll low-passed over `tilt_tau_s` (the sensor is noisy; the slope changes
slowly) for the gravity feed-forward. Slip: the radar's longitudinal ground speed against the
wheels'; a difference beyond `slip_fraction` of it (and `slip_min_mps`) for `slip_persist_s`
flags slip, and it clears the same way once they agree again.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class GroundConfig(BaseModel):
    """The tilt filter's and the slip detector's settings."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tilt_tau_s: float = Field(default=1.0, gt=0)
    slip_fraction: float = Field(default=0.15, gt=0)
    slip_min_mps: float = Field(default=0.1, gt=0)
    slip_persist_s: float = Field(default=0.5, ge=0)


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
        self.slip = False
        self.radar: float | None = None  # the radar's last ground speed [m/s]
        self.scale = 1.0  # radar / wheels while they disagree
        self._since: float | None = None  # the radar has disagreed with the flag since

    def check(self, t: float, wheels: float, radar: float) -> bool:
        """Fold in one radar sample against the wheels' longitudinal speed; the flag."""
        cfg = self.cfg
        self.radar = radar
        off = abs(wheels - radar) > max(cfg.slip_min_mps, cfg.slip_fraction * radar)
        if off:
            self.scale = radar / wheels if wheels > 1e-3 else 1.0
        if off == self.slip:
            self._since = None
            return self.slip
        if self._since is None:
            self._since = t
        if t - self._since >= cfg.slip_persist_s:
            self.slip = off
            self._since = None
        return self.slip
