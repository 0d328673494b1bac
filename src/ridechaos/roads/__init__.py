"""Road inputs: the displacement and rate that the front and rear tires see, one kind per file.

A road kind is a file of this package that declares ``ROAD = {...}`` (its ``road.kind`` names, whether it is
periodic, its own ``[road]`` keys and extra outputs; :mod:`ridechaos.registry`, docs/howto/extend.md),
registers its compiled ``evaluate(t, rp)`` with :func:`ridechaos.integrate.plugins.register_road` and
defines ``make(cfg) -> Road``.  A packed road is ``rp = (tag, ...)``: :func:`road_eval` (the plug-in
dispatch :func:`~ridechaos.integrate.plugins.road_of`) picks the kind's implementation from the tag's type
when a kernel is compiled, so every kind gets a branch-free right-hand side.  The kinds:

* ``sine``, ``wavelength`` (:mod:`.sine`): X_fd = A sin(omega t), X_rd = A sin(omega t + alpha), the paper's
  road; ``wavelength``: omega = 2 pi v / lambda, the rear wheel one wheelbase behind;
* ``bump`` (:mod:`.bump`): one cosine bump met by both wheels;
* ``iso8608``, ``table`` (:mod:`.table`): two profiles on a uniform time grid, cubic Hermite;
* ``chirp`` (:mod:`.chirp`): a linear frequency sweep in one run.

References
----------
ISO 8608:2016, Mechanical vibration - Road surface profiles - Reporting of measured data.
D. Cebon, Handbook of Vehicle-Road Interaction, Swets & Zeitlinger (1999), ch. 2
(random profiles as sums of harmonics with random phases).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import registry
from .._jit import njit
from ..config import Config
from ..integrate.plugins import road_of as road_eval

__all__ = [
    "ISO8608_GD0", "ISO8608_N0", "ISO8608_WAVINESS", "Road", "frequency_from_speed", "iso8608_psd",
    "iso8608_profile", "make_road", "road_eval", "speed_from_frequency", "KMH", "MAX_TABLE_NODES",
]


#: Largest number of nodes of a table road (ISO 8608 profile or resampled CSV), 8 bytes x 4 each.
MAX_TABLE_NODES = 50_000_000
#: One km/h in m/s.
KMH = 1000.0 / 3600.0
#: ISO 8608 reference spatial frequency n0 [cycles/m].
ISO8608_N0 = 0.1
#: ISO 8608 waviness exponent w (Gd(n) = Gd(n0) (n / n0)^-w).
ISO8608_WAVINESS = 2.0
#: ISO 8608 Table 1: geometric mean of Gd(n0) per class [m^3].
ISO8608_GD0 = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}


def frequency_from_speed(speed_m_s: float, wavelength_m: float) -> float:
    """Forcing frequency f = v / lambda [Hz] of a sinusoidal road."""
    return speed_m_s / wavelength_m


def speed_from_frequency(frequency_hz: float, wavelength_m: float) -> float:
    """Vehicle speed v = f lambda [m/s] that excites ``frequency_hz`` on a road of wavelength ``wavelength_m``."""
    return frequency_hz * wavelength_m


def iso8608_psd(n: np.ndarray, road_class: str) -> np.ndarray:
    """One-sided displacement PSD Gd(n) [m^3] of an ISO 8608 class at spatial frequency ``n`` [cycles/m].

    The power is libm's (``math.pow``), element by element: numpy's own vector ``power`` and ``log`` differ
    from it in the last bit on machines with AVX-512 (measured: 14 of 200 values), which made a seeded road,
    and so every run on it, depend on the machine's instruction set."""
    n = np.asarray(n, dtype=float)
    g0 = ISO8608_GD0[road_class]
    return np.array([g0 * math.pow(x / ISO8608_N0, -ISO8608_WAVINESS) for x in n.ravel().tolist()]).reshape(n.shape)


def _geomspace(start: float, stop: float, num: int) -> np.ndarray:
    """``numpy.geomspace(start, stop, num)`` for 0 < start < stop, its formula (10 ** linspace of the decimal
    logarithms, the ends exact) with libm's log10 and pow, so that the result is the same on every machine
    (:func:`iso8608_psd`)."""
    e = np.array([math.pow(10.0, v) for v in np.linspace(math.log10(start), math.log10(stop), num).tolist()])
    e[0] = start
    e[-1] = stop
    return e


@dataclass(frozen=True)
class Road:
    """A packed road.

    Attributes
    ----------
    kind : str
        Configuration kind (``road.kind``).
    rp : tuple
        ``(tag, ...)``: the packed road for :func:`road_eval` (module docstring).
    period : float or None
        Forcing period [s] of a periodic road, None otherwise.
    description : str
    extra : callable or None
        ``extra(t) -> {name: (values, unit)}``: the kind's own outputs at times ``t`` [s] (the chirp's
        instantaneous frequency), written beside the trajectory by ``simulate``.
    """

    kind: str
    rp: tuple
    period: float | None
    description: str
    extra: Callable | None = field(default=None, compare=False)

    @property
    def data(self):
        """The kind's own packed data (``rp`` without its tag): what ensembles stack across members."""
        return self.rp[1]

    def outputs(self, t: np.ndarray) -> dict:
        """The kind's own outputs at times ``t`` [s] (empty for most kinds)."""
        return {} if self.extra is None else self.extra(np.asarray(t, dtype=float))

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """Front/rear displacement and rate at times ``t`` [s]: array (len(t), 4) = (z_f, z_r, dz_f, dz_r)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = np.empty((t.size, 4))
        _road_eval_many(t, self.rp, out)
        return out


@njit
def _road_eval_many(t, rp, out):
    for i in range(t.shape[0]):
        zf, zr, vf, vr = road_eval(t[i], rp)
        out[i, 0] = zf
        out[i, 1] = zr
        out[i, 2] = vf
        out[i, 3] = vr


def iso8608_profile(road_class: str, s: np.ndarray, *, seed: int, n_min: float, n_max: float, n_waves: int):
    """Random ISO 8608 profile z(s) [m] and slope dz/ds at positions ``s`` [m].

    Harmonic superposition over ``n_waves`` logarithmically spaced bands of
    [n_min, n_max] cycles/m: z(s) = sum_i sqrt(2 Gd(n_i) dn_i) cos(2 pi n_i s + phi_i),
    phi_i uniform on [0, 2 pi) from ``numpy.random.default_rng(seed)``, so that
    the variance in each band equals Gd(n_i) dn_i.  Log spacing keeps the
    profile aperiodic.
    """
    edges = _geomspace(n_min, n_max, n_waves + 1)  # libm's, not numpy's vector functions: the same on every CPU
    n_i = np.sqrt(edges[:-1] * edges[1:])
    dn = np.diff(edges)
    amp = np.sqrt(2.0 * iso8608_psd(n_i, road_class) * dn)
    phi = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, n_waves)
    s = np.asarray(s, dtype=float)
    k = 2.0 * np.pi * n_i
    z = np.zeros_like(s)
    dz = np.zeros_like(s)
    if s.ndim == 1 and s.size > 1 and np.all(np.abs(np.diff(s) - (s[1] - s[0])) <= 1e-12 * max(1.0, abs(s[-1]))):
        _harmonics_uniform(float(s[0]), float(s[1] - s[0]), k, amp, phi, z, dz)  # a uniform grid: rotations
        return z, dz
    for lo in range(0, n_waves, 64):  # chunks bound the temporary (len(s), 64)
        arg = np.multiply.outer(s, k[lo:lo + 64]) + phi[lo:lo + 64]
        z += np.cos(arg) @ amp[lo:lo + 64]
        dz -= np.sin(arg) @ (amp[lo:lo + 64] * k[lo:lo + 64])
    return z.reshape(s.shape), dz.reshape(s.shape)


#: Nodes between the exact re-evaluations of the rotating phasors of :func:`_harmonics_uniform`.
_ANCHOR_EVERY = 256


@njit(cache=True)
def _harmonics_uniform(s0, ds, k, amp, phi, z, dz):
    """z_j = sum_i amp_i cos(k_i s_j + phi_i), dz_j = -sum_i amp_i k_i sin(k_i s_j + phi_i) on s_j = s0 + j ds:
    each harmonic's phasor exp(i (k_i s_j + phi_i)) advances by one rotation exp(i k_i ds) per node and is
    re-evaluated exactly every :data:`_ANCHOR_EVERY` nodes, so the rounding error stays at ~1e-13 relative
    while the cost is a complex multiply-add per node and harmonic (no trigonometric call)."""
    n = z.shape[0]
    m = k.shape[0]
    cr = np.empty(m)
    ci = np.empty(m)
    rr = np.empty(m)
    ri = np.empty(m)
    for i in range(m):
        rr[i] = math.cos(k[i] * ds)
        ri[i] = math.sin(k[i] * ds)
    for j in range(n):
        if j % _ANCHOR_EVERY == 0:
            sj = s0 + j * ds
            for i in range(m):
                a = k[i] * sj + phi[i]
                cr[i] = math.cos(a)
                ci[i] = math.sin(a)
        zz = 0.0
        dd = 0.0
        for i in range(m):
            zz += amp[i] * cr[i]
            dd -= amp[i] * k[i] * ci[i]
            c = cr[i] * rr[i] - ci[i] * ri[i]
            ci[i] = cr[i] * ri[i] + ci[i] * rr[i]
            cr[i] = c
        z[j] = zz
        dz[j] = dd


def make_road(cfg: Config) -> Road:
    """Pack the road of configuration ``cfg``: the file that declares ``road.kind`` (:mod:`ridechaos.registry`)
    is imported and its ``make(cfg)`` called.

    Raises
    ------
    ConfigError
        For an unknown kind, or what the kind rejects (an unreadable ``road.table_file``, ...).
    """
    decl = registry.road(cfg.road.kind)
    return importlib.import_module(decl.module).make(cfg)
