"""The passivity-based controller of thesis chapter 7."""

from vehicle_agent.control.pbc import (
    Command,
    ControllerState,
    Measured,
    initial_state,
    pbc_step,
    steering_references,
)

__all__ = [
    "Command",
    "ControllerState",
    "Measured",
    "initial_state",
    "pbc_step",
    "steering_references",
]
