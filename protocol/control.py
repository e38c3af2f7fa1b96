"""Controller settings a mission leg carries (thesis chapter 7)."""

from __future__ import annotations

from typing import Self

from pydantic import BaseModel, ConfigDict, Field, model_validator


class ControllerSettings(BaseModel):
    """Gains of the passivity-based controller for one leg.

    kd: damping injection per wheel [N m s/rad], net of the motor's own D2 (the start value of
        the adaptive damping). None: start where a speed-controlled leg will settle, from the
        steady state v = Ka r_w^2 / (4 kd) (section 7.5.3; the thesis notes that a good start
        value avoids the overshoot of figure 7.16), or 8 without v_ref.
    ki: integral gain k_I of (7.16-7.17); 0 turns integral action off.
    integral_p1_bound: integral action switches on once |p1| falls below this (anti-windup), and
        stays on for the rest of the leg.
    integral_force_bound: ... and once the pull along the motion, |Sigma^T R g| [N], is below
        this: a vehicle that starts at rest far from its target has |p1| = 0 but must not
        integrate the large early pull (the thesis's physical test waited until 5 m from it).
    v_ref: reference speed [m/s] of the adaptive damping (7.5.3); None keeps kd constant.
    td: integration time T_d of the adaptive damping [s].
    kd_min / kd_max: bounds of the adaptive damping (kd_min > 0 keeps the loop passive).
    friction_compensation: fraction of the estimated static friction fed forward along the
        energy-shaping force (0 = the thesis's controller as printed).
    gravity_compensation: fraction of gravity's pull along the motion, from the tilt sensor's
        pitch and roll, cancelled by the torques (0 = the thesis's controller; it closes the
        gap a slope leaves with integral action instead, section 7.4).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    kd: float | None = Field(default=8.0, gt=0.0, allow_inf_nan=False)
    ki: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    integral_p1_bound: float = Field(default=1.0, gt=0.0, allow_inf_nan=False)
    integral_force_bound: float = Field(default=400.0, gt=0.0, allow_inf_nan=False)
    v_ref: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    td: float = Field(default=0.2, gt=0.0, allow_inf_nan=False)
    kd_min: float = Field(default=4.0, gt=0.0, allow_inf_nan=False)
    kd_max: float = Field(default=400.0, gt=0.0, allow_inf_nan=False)
    friction_compensation: float = Field(default=0.0, ge=0.0, le=1.5, allow_inf_nan=False)
    gravity_compensation: float = Field(default=0.0, ge=0.0, le=1.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _bounds(self) -> Self:
        if self.kd_min > self.kd_max:
            raise ValueError("kd_min must not exceed kd_max")
        return self
