"""``fuzzy-sliding-delayed`` (the source paper's controller): the sliding-mode delayed feedback of
:mod:`ridechaos.control.sliding_delayed` whose switching gain K is tuned online by the fuzzy system of
:mod:`ridechaos.control.fuzzy` from |S| and |dS/dt|, removing the chattering of a fixed K sign(S).

dS/dt is the derivative of a first-order filter of S (time constant ``control.fuzzy_filter_tau``):
z' = (S - z) / tau_f, dS/dt ~ (S - z) / tau_f, integrated with the plant.
"""

from __future__ import annotations

from . import sliding_delayed
from .sliding_delayed import MODE_FUZZY, lane_system, law, switch_on  # noqa: F401  (the shared law and hooks)

CONTROLLER = {
    "name": "fuzzy-sliding-delayed", "order": 30, "road_free": True,
    "doc": "the paper's controller: sliding-mode delayed feedback with a fuzzy-tuned switching gain",
    "hooks": ["switch_on", "lane_system"], "keeps_force_history": True, "fullcar": True,
    "report": ["comparison", "robustness", "stops"], "metrics": ["gain_bound_eq13"], "compile_s": 20,
    "states": [["error_integral_heave", "m s"], ["error_integral_pitch", "rad s"], ["sdot_filter_heave", "m/s"],
               ["sdot_filter_pitch", "rad/s"]],
}


def parameters(config, model):
    return sliding_delayed.parameters(config, model, mode=MODE_FUZZY)
