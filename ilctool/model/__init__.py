"""The bundled rig's model: parameters, nonlinear dynamics, linearization and LQR design.

Light to import: scipy and python-control are imported inside the functions that need them.
"""

from __future__ import annotations

from ilctool.model.physics import (
    N_PLANT,
    PLANT_STATE,
    body_rates_from_rotating,
    euler_zyx_matrix,
    inertial_to_rotating,
    nominal_plant_state,
    pendulum_fallen,
    pendulum_tilt_deg,
    pendulum_zeta,
    plant_derivative,
    plant_derivative_v,
    plant_step_v,
    reference_position,
    rk4_step,
    rk4_step_t,
    rotating_derivative,
    rotating_to_inertial,
    thrust_axis_and_rates,
    thrust_direction,
)
from ilctool.model.rig import (
    INPUT_NAMES,
    N_INPUTS,
    N_STATES,
    OUTPUT_NAMES,
    PENDULUM_LIMIT_DEG,
    STATE_NAMES,
    Nominal,
    RigParameters,
    default_omega,
    nominal,
    nominal_pendulum_offset,
)

__all__ = [
    "INPUT_NAMES",
    "N_INPUTS",
    "N_PLANT",
    "N_STATES",
    "OUTPUT_NAMES",
    "PENDULUM_LIMIT_DEG",
    "PLANT_STATE",
    "STATE_NAMES",
    "Nominal",
    "RigParameters",
    "body_rates_from_rotating",
    "default_omega",
    "euler_zyx_matrix",
    "inertial_to_rotating",
    "nominal",
    "nominal_pendulum_offset",
    "nominal_plant_state",
    "pendulum_fallen",
    "pendulum_tilt_deg",
    "pendulum_zeta",
    "plant_derivative",
    "plant_derivative_v",
    "plant_step_v",
    "reference_position",
    "rk4_step",
    "rk4_step_t",
    "rotating_derivative",
    "rotating_to_inertial",
    "thrust_axis_and_rates",
    "thrust_direction",
]
