"""Step-size controllers of the adaptive kernel, as tagged plug-ins (:func:`register_step_control`).

A controller is a tuple ``(tag, state)``; after every trial step of scaled error err (RMS of the local error
estimate over atol + rtol |y|, accepted when err <= 1) the kernel multiplies the step by
``step_factor_of(ctrl, err, expo, accepted, just_rejected)``, expo = -1 / (q + 1) with q the order of the
embedded estimate (4 for DOPRI5).

``standard`` (the default, :data:`STANDARD`): the elementary (I) controller of Hairer, Norsett & Wanner,
Solving ODE I (2nd ed., 1993), sec. II.4, eq. (4.13): factor = 0.9 err^expo clipped to [0.2, 10], no increase
right after a rejection; on a non-finite trial the step shrinks by 0.2.

``pi`` (:data:`PI`): the proportional-integral controller of Hairer's DOPRI5 code (Gustafsson 1991; Hairer,
Norsett & Wanner, Solving ODE II (2nd ed., 1996), sec. IV.2): after an accepted step
factor = 0.9 err^(-a) err_prev^beta clipped to [0.2, 10], a = -expo - 0.75 beta, beta = 0.04, err_prev the
error of the last accepted step (at least 1e-4); after a rejection factor = min(1, 0.9 err^(-a)), at least
0.2.  Its memory err_prev is its state ``(1,)``, carried through pieces and checkpoints.  It smooths the
step sequence where the step is bounded by stability rather than accuracy.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from .plugins import register_step_control

__all__ = ["PI", "STANDARD", "STEP_CONTROLS", "make_step_control", "SAFETY", "MIN_FACTOR", "MAX_FACTOR"]

# Step-size controller constants (Hairer, Norsett & Wanner, Solving ODE I, sec. II.4).
SAFETY = 0.9  # Safety factor applied to the optimal step.
MIN_FACTOR = 0.2  # Minimum allowed decrease of the step size.
MAX_FACTOR = 10.0  # Maximum allowed increase of the step size.
PI_BETA = 0.04  # the integral gain of Hairer's DOPRI5 code


@njit(inline="always")
def _standard(ctrl, err, expo, accepted, just_rejected):
    if accepted:
        factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err**expo)
        if just_rejected:
            factor = min(factor, 1.0)
        return factor
    if math.isfinite(err):
        return max(MIN_FACTOR, SAFETY * err**expo)
    return MIN_FACTOR


@njit(inline="always")
def _pi(ctrl, err, expo, accepted, just_rejected):
    state = ctrl[1]
    a = -expo - 0.75 * PI_BETA
    if not math.isfinite(err):
        return MIN_FACTOR
    if accepted:
        factor = MAX_FACTOR if err == 0.0 else SAFETY * err**(-a) * state[0]**PI_BETA
        factor = min(MAX_FACTOR, max(MIN_FACTOR, factor))
        if just_rejected:
            factor = min(factor, 1.0)
        state[0] = max(err, 1e-4)
        return factor
    return max(MIN_FACTOR, min(1.0, SAFETY * err**(-a)))


STANDARD = register_step_control("standard", _standard)
PI = register_step_control("pi", _pi)
STEP_CONTROLS = {"standard": STANDARD, "pi": PI}


def make_step_control(name: str = "standard") -> tuple:
    """A fresh controller state ``(tag, state)`` of ``name`` (``solver.step_control``)."""
    if name == "pi":
        return (PI.tag, np.array([1e-4]))
    return (STEP_CONTROLS[name].tag, np.zeros(1))
