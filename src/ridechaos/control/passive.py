"""``passive``: u = 0 (no actuator), the uncontrolled car run through the closed-loop machinery (the reference case)."""

from __future__ import annotations

import numpy as np

from .._jit import njit
from .common import C_OWN, W_U

CONTROLLER = {
    "name": "passive", "order": 0, "road_free": True, "doc": "u = 0: the uncontrolled car through the closed-loop machinery",
    "fullcar": True, "report": ["comparison", "stops"], "compile_s": 8, "hooks": ["lane_law", "register_law"],
}
CP_SIZE = C_OWN
#: the lane law reads no delayed state (control/lane_loop.py)
LANE_READS_DELAY = False


@njit(inline="always")
def law(t, y, system, dz):
    """u = 0."""
    w = system.w
    w[W_U] = 0.0
    w[W_U + 1] = 0.0


@njit(inline="always")
def lane_law(l, y, F, Q, sth, cth):
    """:func:`law` for lane l of a controlled ensemble (:mod:`ridechaos.control.lane_loop`)."""
    return 0.0, 0.0


@njit(inline="always")
def register_law(system, y, yd, sd, cd, sth, cth, variant):
    """:func:`law` on values for one run in registers (:mod:`ridechaos.control.register_loop`)."""
    return 0.0, 0.0


def parameters(config, model) -> np.ndarray:
    """No parameters beyond the common ones."""
    return np.zeros(CP_SIZE)
