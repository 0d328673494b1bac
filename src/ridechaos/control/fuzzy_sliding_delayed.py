"""``fuzzy-sliding-delayed`` (the source paper's controller): the sliding-mode delayed feedback of
:mod:`ridechaos.control.sliding_delayed` whose switching gain K is tuned online by the fuzzy system of
:mod:`ridechaos.control.fuzzy` from |S| and |dS/dt|, removing the chattering of a fixed K sign(S).

dS/dt is the derivative of a first-order filter of S (time constant ``control.fuzzy_filter_tau``):
z' = (S - z) / tau_f, dS/dt ~ (S - z) / tau_f, integrated with the plant.
"""

from __future__ import annotations

from ..integrate.plugins import register_system
from .common import N_CL_OUTPUTS
from .sliding_delayed import MODE_FUZZY, N_STATES, closed_loop_outputs, closed_loop_rhs, switch_on  # noqa: F401
from . import sliding_delayed

KEEPS_FORCE_HISTORY = True
SYSTEM = register_system("closed_loop_fuzzy_sliding_delayed", closed_loop_rhs, outputs=closed_loop_outputs,
                         n_outputs=N_CL_OUTPUTS)


def parameters(config, model):
    return sliding_delayed.parameters(config, model, mode=MODE_FUZZY)
