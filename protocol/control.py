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
    integral_force_bound: the largest disturbance [N] integral action is meant to cancel. It
        switches on only once the potential's whole pull |dU/dchi| is below this as well (a
        vehicle that starts at rest far from its target has |p1| = 0, and with its wheels
        across the pull the part along the motion is small too, but it must not integrate the
        large early pull; the thesis's physical test waited until 5 m from the target), and
        the integral's own force is clamped to it (a blocked vehicle cannot wind it up).
    v_ref: reference speed [m/s] of the adaptive damping (7.5.3); None keeps kd constant.
    td: integration time T_d of the adaptive damping [s].
    kd_min / kd_max: bounds of the adaptive damping (kd_min > 0 keeps the loop passive).
    friction_compensation: fraction of the estimated static friction fed forward along the
        energy-shaping force (0 = the thesis's controller as printed).
    gravity_compensation: fraction of gravity's pull along the motion, from the tilt sensor's
        pitch and roll, cancelled by the torques (0 = the thesis's controller; it closes the
        gap a slope leaves with integral action instead, section 7.4).
    feasible_steering: steer the four wheels to (7.13) only as fast as they can all follow:
        each tick the commanded configuration is the one on the way from the present one to
        (7.13)'s (on the sphere of twist directions) that no wheel is further from than its
        steering loop covers at its rate limit, and the whole configuration keeps one branch
        modulo pi with hysteresis (False = (7.13) per wheel, the thesis's law).
    aligned_propulsion: while the wheels' twist is phi from (7.13)'s, the energy shaping keeps
        the share (cos phi - cos a) / (1 - cos a) of (7.4), none from phi = a = `align_angle`
        on: the damping stops a vehicle whose wheels are across the pull while they turn
        (False = the thesis's law, which pushes along whatever direction the wheels give).
    align_angle: [rad] see aligned_propulsion.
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
    feasible_steering: bool = False
    aligned_propulsion: bool = False
    align_angle: float = Field(default=0.5, gt=0.0, le=1.5, allow_inf_nan=False)

    @model_validator(mode="after")
    def _bounds(self) -> Self:
        if self.kd_min > self.kd_max:
            raise ValueError("kd_min must not exceed kd_max")
        return self
