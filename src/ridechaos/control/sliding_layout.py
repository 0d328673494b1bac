"""The parameter layout ``cp`` of the sliding-mode delayed-feedback laws (:mod:`ridechaos.control.sliding_delayed`),
shared by the scalar law and its lane form (:mod:`ridechaos.control.sliding_lanes`): the common block
(:mod:`ridechaos.control.common`, up to ``C_OWN``), then the slots below."""

from __future__ import annotations

from .common import C_OWN

__all__ = ["CP_ALPHA", "CP_K", "CP_EON", "CP_MODE", "CP_PHI", "CP_TAUF", "CP_KMIN", "CP_SREF", "CP_SDREF", "CP_UDELAY",
           "CP_MODEL", "CP_WASH", "CP_FUZZY", "MODE_SIGN", "MODE_LAYER", "MODE_FUZZY"]

CP_ALPHA = C_OWN  # a1h a2h a3h a1p a2p a3p
CP_K = CP_ALPHA + 6  # K_h [m/s^2], K_p [rad/s^2] (K_max when fuzzy)
CP_EON = CP_K + 2  # e_h(t_on), e'_h(t_on), e_p(t_on), e'_p(t_on)
CP_MODE = CP_EON + 4  # 0 sign, 1 boundary layer, 2 fuzzy gain
CP_PHI = CP_MODE + 1  # boundary-layer widths (heave, pitch) [units of S]
CP_TAUF = CP_PHI + 2  # dS/dt filter time constant [s]
CP_KMIN = CP_TAUF + 1  # fuzzy K_min (heave, pitch)
CP_SREF = CP_KMIN + 2  # fuzzy |S| scale (heave, pitch)
CP_SDREF = CP_SREF + 2  # fuzzy |dS/dt| scale (heave, pitch)
CP_UDELAY = CP_SDREF + 2  # share R of the delayed switching term cancelled (1 all, 0 none: the paper)
CP_MODEL = CP_UDELAY + 1  # weight of the model terms
CP_WASH = CP_MODEL + 1  # > 0: the non-invasive variant's washout rate lambda [1/s] (no offsets, leaky integral)
CP_FUZZY = CP_WASH + 1  # the packed fuzzy system (fuzzy.packed_size(control.fuzzy_universe) values) to the end
MODE_SIGN, MODE_LAYER, MODE_FUZZY = 0.0, 1.0, 2.0
