"""``passive``: u = 0 (no actuator), the uncontrolled car run through the closed-loop machinery (the reference case)."""

from __future__ import annotations

from .._jit import njit
from ..integrate.plugins import register_system
from ..models.halfcar import rhs_actuated
from .common import C_OWN, N_CL_OUTPUTS, W_AUX, W_T1, W_U, W_UC, cl_outputs

N_STATES = 0
CP_SIZE = C_OWN


@njit(inline="always")
def _rhs(t, y, system, out):
    rhs_actuated(t, y, system[1], system[2], 0.0, 0.0, out)
    for m in range(8, y.shape[0]):
        out[m] = 0.0


@njit(inline="always")
def _outputs(t, y, system, out):
    w = system[5]
    for m in range(8):
        w[W_U + m] = 0.0
    w[W_UC] = 0.0
    w[W_UC + 1] = 0.0
    cl_outputs(t, y, system[1], system[2], w[W_U:W_U + 2], w[W_AUX:W_AUX + 6], w[W_T1:W_T1 + 8], out,
               w[W_UC:W_UC + 2])


SYSTEM = register_system("closed_loop_passive", _rhs, outputs=_outputs, n_outputs=N_CL_OUTPUTS)


def parameters(config, model):
    """No parameters beyond the common ones."""
    import numpy as np

    return np.zeros(CP_SIZE)
