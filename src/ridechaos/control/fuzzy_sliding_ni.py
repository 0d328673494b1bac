"""``fuzzy-sliding-ni``: the source paper's fuzzy sliding-mode delayed feedback made non-invasive.

The law of :mod:`ridechaos.control.sliding_delayed` (fuzzy-tuned switching gain, model terms, the delayed
switching term cancelled) with three changes, each removing a way the paper's law holds a steady force
(docs/paper-notes.md, "Control III"):

* no switch-on offsets: S = a_1 z + a_2 e + a_3 e', so S = 0 wherever e = x - x(t - T) and e' vanish;
* a washed-out error integral z' = e - lambda z (``control.ni_washout`` = lambda [1/s]): on a T-periodic
  orbit e = 0 and z decays to 0, instead of freezing at any value;
* a boundary layer sat(S / phi) (``control.ni_layer_heave``, ``control.ni_layer_pitch``) instead of sign(S):
  the switching term is continuous and 0 on S = 0, so a constant force cannot hold itself.

On a T-periodic orbit of the loop the commanded acceleration is then
a = M [f^(t - T, y~) - f^(t, y)] - (a_1 e + a_2 e' + K sat(S / phi)) / a_3 - R s~ -> 0: every such
orbit with e = 0 is an orbit of the uncontrolled car, its unstable periodic orbit, and the force there
vanishes as Pyragas' does.  The fuzzy system still tunes K from |S| and |dS/dt| (large while the error is
large, small near the orbit), which keeps the paper's low chattering.
"""

from __future__ import annotations

from . import sliding_delayed
from .sliding_delayed import MODE_FUZZY, lane_system, law, switch_on  # noqa: F401  (the shared law and hooks)

CONTROLLER = {
    "name": "fuzzy-sliding-ni", "order": 80, "road_free": True,
    "doc": "the paper's law made non-invasive: no offsets, a washed-out integral, a boundary layer",
    "hooks": ["switch_on", "lane_system"], "keeps_force_history": True, "fullcar": True,
    "report": ["comparison", "robustness", "stops"], "metrics": ["gain_bound_eq13"], "compile_s": 20,
    "states": [["error_integral_heave", "m s"], ["error_integral_pitch", "rad s"], ["sdot_filter_heave", "m/s"],
               ["sdot_filter_pitch", "rad/s"]],
    "keys": [
        ('ni_washout', 'float', 1.0, '1/s',
         "fuzzy-sliding-ni: washout rate lambda of the error integral, z' = e - lambda z", 'positive'),
        ('ni_layer_heave', 'float', 1.0, 'm/s', 'fuzzy-sliding-ni: boundary layer phi of sat(S / phi) (heave)',
         'positive'),
        ('ni_layer_pitch', 'float', 1.0, 'rad/s', 'fuzzy-sliding-ni: the same, pitch', 'positive'),
    ],
}


def parameters(config, model):
    return sliding_delayed.parameters(config, model, mode=MODE_FUZZY, non_invasive=True)
