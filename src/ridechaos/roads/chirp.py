"""``chirp``: a sinusoidal road whose frequency sweeps linearly from f_0 to f_1 over T_s, a frequency sweep in
one run (the shaker-rig test of a suspension).

    phi(t) = 2 pi (f_0 t + (f_1 - f_0) t^2 / (2 T_s))          0 <= t <= T_s,
    phi(t) = phi(T_s) + 2 pi f_1 (t - T_s)                      t > T_s  (held at f_1),
    X_fd = A sin(phi(t)),  X_rd = A sin(phi(t) + alpha),

with A = ``road.amplitude``, alpha = ``road.phase`` (the paper's constant rear phase, as for ``sine``) and the
instantaneous frequency f(t) = phi'(t) / (2 pi) = f_0 + (f_1 - f_0) min(t, T_s) / T_s, which ``simulate``
writes as the output ``road_frequency`` [Hz].  For t < 0 the road is at its start, phi = 2 pi f_0 t.  Not
periodic: it runs with ``solver.dt`` (RK4) or adaptively.

A sweep this slow is quasi-static when the frequency changes little over the response's decay time,
(f_1 - f_0) / T_s << f^2 zeta (R. Markert, M. Seidler, "Analytically based estimation of the maximum
amplitude during passage through resonance", Int. J. Solids Struct. 38 (2001) 1975-1992): then the response
envelope against f(t) traces the frequency response.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..config import ConfigError
from ..integrate.plugins import register_road
from . import Road

ROAD = {
    "name": "chirp", "order": 50, "periodic": False,
    "doc": "a linear frequency sweep road.chirp_f0 -> road.chirp_f1 over road.chirp_duration (A, alpha as sine)",
    "keys": [
        ("chirp_f0", "float", 1.0, "Hz", "chirp: start frequency f_0", "positive"),
        ("chirp_f1", "float", 6.0, "Hz", "chirp: end frequency f_1 (held after the sweep)", "positive"),
        ("chirp_duration", "float", 60.0, "s", "chirp: sweep duration T_s", "positive"),
    ],
    "outputs": [["road_frequency", "Hz"]],
}


@njit(inline="always")
def evaluate(t, rp):
    """(z_f, z_r, dz_f/dt, dz_r/dt) [m, m/s] from the packed (A, f_0, f_1, T_s, cos alpha, sin alpha)."""
    d = rp[1]
    amp = d[0]
    f0 = d[1]
    f1 = d[2]
    ts = d[3]
    if t <= 0.0:
        phi = 2.0 * math.pi * f0 * t
        f = f0
    elif t <= ts:
        phi = 2.0 * math.pi * t * (f0 + 0.5 * (f1 - f0) * t / ts)
        f = f0 + (f1 - f0) * t / ts
    else:
        phi = 2.0 * math.pi * (0.5 * (f0 + f1) * ts + f1 * (t - ts))
        f = f1
    s = math.sin(phi)
    c = math.cos(phi)
    ca = d[4]
    sa = d[5]
    w = 2.0 * math.pi * f
    return amp * s, amp * (s * ca + c * sa), amp * w * c, amp * w * (c * ca - s * sa)


CHIRP = register_road("chirp", evaluate)


def instantaneous_frequency(t: np.ndarray, f0: float, f1: float, ts: float) -> np.ndarray:
    """f(t) = f_0 + (f_1 - f_0) clip(t / T_s, 0, 1) [Hz]."""
    return f0 + (f1 - f0) * np.clip(np.asarray(t, dtype=float) / ts, 0.0, 1.0)


def make(cfg) -> Road:
    r = cfg.road
    f0, f1, ts = r.chirp_f0, r.chirp_f1, r.chirp_duration
    if f0 == f1:
        raise ConfigError(f"road.chirp_f1: must differ from road.chirp_f0 = {f0!r} (a constant frequency is "
                          "road.kind = sine)")
    d = np.array([r.amplitude, f0, f1, ts, math.cos(r.phase), math.sin(r.phase)])

    def extra(t):
        return {"road_frequency": (instantaneous_frequency(t, f0, f1, ts), "Hz")}

    return Road("chirp", (CHIRP.tag, d), None,
                f"chirp A={r.amplitude:g} m {f0:g} -> {f1:g} Hz over {ts:g} s, alpha={r.phase:g} rad", extra)
