"""``bump``: one cosine bump of height H and length L_b, z(s) = H/2 (1 - cos(2 pi s / L_b)) on 0 <= s <= L_b,
met by the front wheel at s = v t - s_0 and by the rear wheel one wheelbase later.  Packed data
``(H, L_b, v, s_0, wheelbase)``."""

from __future__ import annotations

import math

from .._jit import njit
from ..integrate.plugins import register_road
from . import Road

ROAD = {"name": "bump", "order": 30, "periodic": False,
        "doc": "one cosine bump (road.bump_height, bump_length) met at road.speed"}


@njit(inline="always")
def _profile(s, height, length):
    if s <= 0.0 or s >= length:
        return 0.0, 0.0
    k = 2.0 * math.pi / length
    return 0.5 * height * (1.0 - math.cos(k * s)), 0.5 * height * k * math.sin(k * s)


@njit(inline="always")
def evaluate(t, rp):
    height, length, v, s0, wheelbase = rp[1]
    sf = v * t - s0
    zf, df = _profile(sf, height, length)
    zr, dr = _profile(sf - wheelbase, height, length)
    return zf, zr, v * df, v * dr


BUMP = register_road("bump", evaluate)


def make(cfg) -> Road:
    r = cfg.road
    wheelbase = cfg.vehicle.lf + cfg.vehicle.lr
    d = (float(r.bump_height), float(r.bump_length), float(r.speed), float(r.bump_start), float(wheelbase))
    return Road("bump", (BUMP.tag, d), None,
                f"cosine bump H={r.bump_height:g} m L={r.bump_length:g} m at v={r.speed:g} m/s")
