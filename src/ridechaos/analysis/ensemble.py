"""Batched ensembles: N independent configurations integrated in one compiled call, parallel over cores.

Every member is the passive half car on a periodic road (any set of config keys varied: road
frequency and amplitude, vehicle parameters, ...), run for the same number of forcing periods with
``solver.steps_per_period`` RK4 steps each, from rest.  The members' packed parameters and roads are
stacked into arrays and one ``numba.prange`` loop runs the ordinary stepping kernel
(:func:`ridechaos.integrate.rk.fixed_kernel`) on each row with its own recorder: the stroboscopic
samples and the max |.| / RMS over the last quarter (the window of :func:`ridechaos.simulation.simulate`).
No Python runs per step; per member only the packing (static equilibrium, road) before the call.
With ``solver.ensemble = "exact"`` a member gives exactly the numbers :func:`~ridechaos.simulation.simulate`
gives for its configuration on ``solver.trajectory = "exact"`` (the same kernel; tests/test_ensemble.py),
whatever the thread count.

By default (``solver.ensemble = "lanes"``) the members run in SIMD lanes instead
(:mod:`ridechaos.integrate.lanes`), about 2x the scalar speed on AVX2 (docs/performance.md), within 1e-12
relative of the scalar kernel on regular members (tests/test_lanes.py); a system or road without a lane
form, and a road whose phase outgrows the lanes' sincos, runs the scalar kernel.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numba import prange

from .._jit import njit
from ..config import Config, ConfigError
from ..integrate.lanes import lane_width, lanes_of, provenance as lanes_provenance, road_lanes_valid, run_ensemble, run_pairs
from ..integrate.observers import Recorder
from ..integrate.rk import _message, fixed_kernel
from ..integrate.tableau import RK4

__all__ = ["EnsembleResult", "ensemble", "grid_updates"]


@njit(parallel=True, cache=True)
def _ensemble_kernel(tag, P, rtag, RP, otag, IP, FP, A, b, c, Pm, Y, H, nsteps, WORK, CODES):
    for i in prange(P.shape[0]):
        system = (tag, P[i], (rtag, RP[i]))
        ostate = (otag, IP[i], FP[i])
        code, steps, t_end = fixed_kernel(system, ostate, A, b, c, Pm, Y[i], 0.0, H[i], nsteps, WORK[i], 0, False)
        CODES[i] = code


@njit(parallel=True, cache=True)
def _pair_kernel(ptag, btag, P, roadtag, RP, rtag, IPR, FPR, A, b, c, Pm, Y2, H, T0, nsteps, WORK, CODES):
    for i in prange(P.shape[0]):
        system = (ptag, (btag, P[i], (roadtag, RP[i])))
        ostate = (rtag, IPR[i], FPR[i])
        code, steps, t_end = fixed_kernel(system, ostate, A, b, c, Pm, Y2[i], T0[i], H[i], nsteps, WORK[i], 0, False)
        CODES[i] = code


def _pair_lle(tag, P, roadtag, RP, Y, H, t0, spp: int, periods: int, bound: float, seed: int = 0,
              lanes: int | None = None, band: bool = False):
    """Largest exponent [1/s] per member: the two-trajectory method of
    :func:`ridechaos.analysis.lyapunov.lyapunov_two_trajectory` (twin at 1e-8, rescaled every period) from
    the states Y at times t0, over ``periods`` periods, all members in one parallel call (in SIMD lanes of
    ``lanes`` members, :func:`ridechaos.integrate.lanes.run_pairs`, unless None).  NaN if a pair failed.
    ``band``: also return the standard error of the estimate [1/s], std(log growth per period) /
    sqrt(periods) / T (the periods taken as independent)."""
    from .lyapunov import MODE_PAIR, PAIR, PAIR_SEPARATION, Q_CAP, Q_COUNT, Q_EVERY, Q_ISIZE, Q_K, Q_MODE, Q_N, RENORM

    N, n = Y.shape
    d = np.random.default_rng(seed).normal(size=n)
    d *= PAIR_SEPARATION / np.linalg.norm(d)
    if lanes is not None:
        out = run_pairs(tag, P, roadtag, RP, Y, Y + d, H, t0, periods * spp, every=spp, cap=periods,
                        separation=PAIR_SEPARATION, bound=bound, lanes=lanes)
        return _lle_of(out["logs"], (out["codes"] == 0) & (out["counts"] == periods), periods * spp * H, band)
    Y2 = np.ascontiguousarray(np.concatenate([Y, Y + d], axis=1))
    cap = periods
    IPR = np.zeros((N, Q_ISIZE), dtype=np.int64)
    IPR[:, [Q_N, Q_K, Q_EVERY, Q_CAP, Q_MODE]] = n, 1, spp, cap, MODE_PAIR
    FPR = np.zeros((N, 1 + 2 * cap))
    FPR[:, 0] = bound
    codes = np.zeros(N, dtype=np.int64)
    _pair_kernel(PAIR.tag, tag, P, roadtag, RP, RENORM.tag, IPR, FPR, RK4.A, RK4.b, RK4.c, RK4.P, Y2, H, t0, periods * spp,
                 np.empty((N, RK4.stages + 5, 2 * n)), codes)
    counts = IPR[:, Q_COUNT]
    return _lle_of(FPR[:, 1:1 + cap], (codes == 0) & (counts == cap), periods * spp * H, band)


def _lle_of(logs: np.ndarray, ok: np.ndarray, span: np.ndarray, band: bool):
    """The summed log growth / ``span`` (the pairs' time [s]) [1/s], NaN where not ``ok``; with ``band`` also
    its standard error (the periods' log growths taken as independent)."""
    lle = np.where(ok, logs.sum(axis=1) / span, np.nan)
    if not band:
        return lle
    k = logs.shape[1]
    se = np.where(ok, logs.std(axis=1) * np.sqrt(k) / span, np.nan)
    return lle, se


def check_member_keys(updates, what: str = "the ensemble's members") -> None:
    """Refuse a ``solver.*`` key in a member's update: an ensemble runs one solver for all its members (the
    configuration's method, steps per period, divergence bound and kernels), so a member's own would be
    ignored."""
    for u in updates:
        for k in u:
            if k.startswith("solver."):
                raise ConfigError(f"{k}: {what} share one solver; set it in the configuration, not per member")


def _check_ensemble_memory(members: int, samples: int, per_sample: int) -> None:
    """Refuse up front an ensemble whose stroboscopic buffers (the recorder's and the result's) would not fit."""
    from ..io import check_memory

    check_memory(members * samples * per_sample * 8.0,
                 f"--periods: {members} members x {samples} stroboscopic samples",
                 "use fewer periods or a smaller --chunk (members per call)")


def _check_steps(n: int) -> None:
    from ..simulation import MAX_STEPS

    if n > MAX_STEPS:
        raise ConfigError(f"--periods: {n:.3g} steps per member (periods x solver.steps_per_period) exceed "
                          f"{MAX_STEPS:.0e}; use fewer periods or steps per period")


def grid_updates(axes: dict[str, np.ndarray]) -> list[dict]:
    """The Cartesian product of ``{key: values}`` as a list of config updates (last key fastest)."""
    keys = list(axes)
    return [dict(zip(keys, map(float, vals))) for vals in itertools.product(*(np.asarray(axes[k]) for k in keys))]


class MemberStatus:
    """Per-member status of a batched result (its ``codes``: 0 for a completed member, else the kernel's stop
    code)."""

    codes: np.ndarray

    @property
    def success(self) -> np.ndarray:
        return self.codes == 0

    def messages(self) -> list[str]:
        return [_message(int(c)) for c in self.codes]


@dataclass
class EnsembleResult(MemberStatus):
    """Per member: status code and message, stroboscopic samples (N, periods + 1, n), and max |.| and RMS
    over the last quarter (N, n states + the outputs, in :attr:`names` order); n = 8 for the half car, 14 for
    the full car (:attr:`model`)."""

    updates: list
    codes: np.ndarray
    strobe: np.ndarray
    max_abs: np.ndarray
    rms: np.ndarray
    names: tuple
    periods: int
    lle: np.ndarray | None = None
    #: (N, n outputs): fraction of the window each output was <= 0 (tire lift-off; 1 - time on a stop)
    nonpositive: np.ndarray | None = None
    #: which kernel ran: "exact" (the scalar reference) or the lanes, their width and instruction set
    kernel: str = "exact"
    #: the car: "halfcar" or "fullcar"
    model: str = "halfcar"

    @property
    def n_states(self) -> int:
        return self.strobe.shape[2]


def ensemble_lanes(config: Config, system_tag, road_tag, RP, t_end: float) -> int | None:
    """The lane count the batched runs of ``config`` use (``solver.ensemble = "lanes"``, the system and its
    road have a lane form, the road's lane form is accurate up to ``t_end`` [s]), or None for the scalar
    reference kernel."""
    if config.solver.ensemble != "lanes" or lanes_of(system_tag) is None:
        return None
    if not road_lanes_valid(road_tag, RP, t_end):
        return None
    return lane_width()


#: The cars an ensemble runs: ``--model`` names.
MODELS = ("halfcar", "fullcar")


@dataclass(frozen=True)
class _Model:
    """What the ensembles need of a car: its class (``from_config``), the passive ``(tag, p, rp)`` system, the
    state and output names, and its parameters that depend on the road (the full car's right-track shift, a
    fraction of the period): ``road_row(p, cfg, road)`` gives a member's ``p`` for its road (``p`` itself when
    none depends on it), ``road_rows(P, config, T)`` sets them in the rows P for the periods T (N,) [s], and
    ``lead(P)`` [s] is how far before the stage time a member reads its road."""

    car: type
    system: object
    states: tuple
    outputs: tuple
    road_row: object = None
    road_rows: object = None
    lead: object = None

    @property
    def n(self) -> int:
        return len(self.states)


def model_of(model: str) -> _Model:
    """The ensembles' view of ``model`` (one of :data:`MODELS`); anything else is bad input."""
    if model == "halfcar":  # nothing of the half car depends on the road
        from ..models.halfcar import PASSIVE, HalfCar

        return _Model(HalfCar, PASSIVE, HalfCar.state_names, HalfCar.output_names, lambda p, cfg, road: p,
                      lambda P, config, T: None, lambda P: 0.0)
    if model == "fullcar":
        from ..models.fullcar import FREE, FullCar

        return _Model(FullCar, FREE, FullCar.state_names, FullCar.output_names, FullCar.road_row,
                      FullCar.road_rows, FullCar.road_lead)
    raise ConfigError(f"--model: expected one of {', '.join(MODELS)}, got {model!r}")


def pack_members(config: Config, updates: list[dict], model: str = "halfcar") -> tuple[list[np.ndarray], list]:
    """The packed parameters ``p`` and roads of ``config.replace(u)`` for every u in ``updates``: what the
    model's ``from_config`` gives, member by member, bit for bit.  A member that changes only ``road.*`` keys
    shares the nominal car's ``p`` (the car's parameters and static equilibrium do not depend on the road:
    :func:`ridechaos.models.halfcar.pack_parameters`; the full car's right-track shift, a fraction of the
    road's period, is packed again), so only its configuration is checked and its road packed: about 50 us a
    member instead of 150 us (docs/performance.md), which matters for maps of 10^6 points.  Returns
    ``(ps, roads)``."""
    from ..roads import make_road

    mdl = model_of(model)
    car = mdl.car
    nominal = None
    ps, roads = [], []
    for u in updates:
        cfg = config.replace(u)
        if all(k.startswith("road.") for k in u):
            nominal = car.from_config(config) if nominal is None else nominal
            road = make_road(cfg)
            ps.append(mdl.road_row(nominal.p, cfg, road))
            roads.append(road)
        else:
            m = car.from_config(cfg)
            ps.append(m.p)
            roads.append(m.road)
    return ps, roads


#: The keys of the sine road: members that change only these are packed by array arithmetic (pack_arrays).
_SINE_KEYS = frozenset({"road.frequency", "road.amplitude", "road.phase"})


def pack_arrays(config: Config, updates: list[dict], model: str = "halfcar") \
        -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The members of an ensemble as arrays: parameters P (N, k), packed roads RP (N, kr), the road kind's tag
    and the forcing periods T (N,) [s]; bit for bit what :func:`pack_members` gives, stacked.

    Members that change only the sine road's frequency, amplitude and phase (a map over road keys: the common
    case) are packed by array arithmetic: each distinct value of each key is checked once by the configuration
    (no check involves two of these keys), the car is packed once, and the road rows (A, 2 pi f, cos alpha,
    sin alpha, ...) are formed as :func:`ridechaos.roads.sine.make` forms them (its sin and cos of each
    distinct phase by libm): about 1 us a member instead of 50 us (docs/performance.md).  Any other member
    goes through :func:`pack_members`.  A road that is not periodic, or of several kinds, is refused.
    ``model``: one of :data:`MODELS`."""
    fast = _pack_sine_members(config, updates, model)
    if fast is not None:
        return fast
    ps, roads = pack_members(config, updates, model)
    rps = [r.data for r in roads]
    if any(r.period is None for r in roads) or any(not isinstance(d, np.ndarray) for d in rps) \
            or len({d.shape for d in rps}) != 1 or len({r.rp[0].dtype for r in roads}) != 1:
        raise ConfigError("road.kind: ensembles need a periodic road of one kind (sine or wavelength)")
    T = np.array([r.period for r in roads])
    return np.ascontiguousarray(np.stack(ps)), np.ascontiguousarray(np.stack(rps)), roads[0].rp[0], T


def _pack_sine_members(config: Config, updates: list[dict], model: str = "halfcar"):
    """:func:`pack_arrays`'s fast path, or None where it does not apply."""
    import math

    from ..roads import make_road

    if config.road.kind != "sine" or not updates:
        return None
    keys = set().union(*updates)
    if not keys <= _SINE_KEYS:
        return None
    checked = {}
    for k in keys:
        for u in updates:
            v = u.get(k)
            if v is None or (k, v) in checked:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                return None
            checked[(k, v)] = config.replace({k: v}).as_dict()[k]  # raises the member's ConfigError
    mdl = model_of(model)
    nominal = mdl.car.from_config(config)
    base = nominal.road.data
    N = len(updates)
    cols = {}
    for k, default in (("road.frequency", config.road.frequency), ("road.amplitude", config.road.amplitude),
                       ("road.phase", config.road.phase)):
        cols[k] = np.array([checked[(k, u[k])] if k in u else default for u in updates], dtype=float)
    f, A, phase = cols["road.frequency"], cols["road.amplitude"], cols["road.phase"]
    RP = np.empty((N, base.shape[0]))
    RP[:] = base
    RP[:, 0] = A
    RP[:, 1] = 2 * math.pi * f
    trig = {a: (math.cos(a), math.sin(a)) for a in set(phase.tolist())}
    RP[:, 2] = [trig[a][0] for a in phase.tolist()]
    RP[:, 3] = [trig[a][1] for a in phase.tolist()]
    P = np.repeat(nominal.p[None, :], N, axis=0)  # writable for any N (a broadcast of one is not)
    T = 1.0 / f  # the sine road's period, as make_road forms it
    mdl.road_rows(P, config, T)
    return P, RP, make_road(config).rp[0], T


def ensemble(config: Config, updates: list[dict], *, periods: int = 100, lle_periods: int = 0,
             model: str = "halfcar") -> EnsembleResult:
    """Integrate ``config.replace(u)`` for every u in ``updates`` (``periods`` forcing periods from rest);
    ``lle_periods`` > 0 then continues each member with its twin for that many periods and estimates its
    largest Lyapunov exponent [1/s] (:attr:`EnsembleResult.lle`).  ``model``: the passive half car (8 states)
    or the passive full car (14 states, :mod:`ridechaos.models.fullcar`)."""
    mdl = model_of(model)
    if config.solver.method != "rk4":
        raise ConfigError("solver.method: ensembles run the fixed-step rk4 kernel")
    if periods < 1:
        raise ConfigError(f"--periods: must be >= 1, got {periods}")
    if not updates:
        raise ConfigError("the ensemble is empty")
    check_member_keys(updates)
    n = mdl.n
    _check_ensemble_memory(len(updates), periods + 1, 2 * (n + n) + 16)
    _check_steps((periods + lle_periods) * config.solver.steps_per_period)
    P, RP, rtag, T = pack_arrays(config, updates, model)
    spp = config.solver.steps_per_period
    H = T / spp
    nsteps = periods * spp
    n_mon = len(mdl.outputs)
    template = Recorder(n_states=n, n_monitor=n_mon, strobe_t0=0.0, strobe_period=1.0, strobe_count=periods + 1,
                        window=(0.0, 1.0), bound=config.solver.divergence_bound)
    duration = nsteps * H
    tag = mdl.system.tag
    reach = (nsteps + lle_periods * spp) * H + mdl.lead(P)  # the farthest road time from 0 [s]
    L = ensemble_lanes(config, tag, rtag, RP, float(np.max(reach)))
    if L is None:
        CODES, Y, strobe, mx, rms, nonpos = _ensemble_exact(tag, P, rtag, RP, H, T, nsteps, periods, n_mon,
                                                            template)
        kernel = "exact"
    else:
        out = run_ensemble(tag, P, rtag, RP, H, nsteps, every=spp, n_strobe=periods + 1,
                           window=(0.75 * duration, duration), bound=config.solver.divergence_bound, lanes=L)
        CODES, Y, strobe = out["codes"], out["y"], out["strobe"]
        span = out["time"][:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            mx = np.where(span > 0, out["max_abs"], np.nan)
            rms = np.where(span > 0, np.sqrt(out["sumsq"] / span), np.nan)
            nonpos = np.where(span > 0, out["nonpositive"] / span, np.nan)
        kernel = lanes_provenance(L)
    lle = None
    if lle_periods > 0:
        lle = _pair_lle(tag, P, rtag, RP, Y, H, nsteps * H, spp, int(lle_periods),
                        config.solver.divergence_bound, lanes=L)
        lle[CODES != 0] = np.nan
    return EnsembleResult(list(updates), CODES, strobe, mx, rms, mdl.states + mdl.outputs, periods, lle, nonpos,
                          kernel, model)


def _ensemble_exact(tag, P, rtag, RP, H, T, nsteps, periods, n_mon, template):
    """The scalar reference: one :func:`~ridechaos.integrate.rk.fixed_kernel` per member of the system ``tag``,
    its recorder read back (bit for bit what ``simulate`` gives on ``solver.trajectory = "exact"``)."""
    N = P.shape[0]
    n = template.n_states
    duration = nsteps * H
    IP, FP = template.stacked(T, 0.75 * duration, duration)  # simulate's default window: the last quarter
    Y = np.zeros((N, n))
    WORK = np.empty((N, RK4.stages + 5, n))
    CODES = np.zeros(N, dtype=np.int64)
    _ensemble_kernel(tag, P, rtag, RP, template.state[0], IP, FP, RK4.A, RK4.b, RK4.c, RK4.P, Y, H, nsteps, WORK,
                     CODES)
    strobe = np.full((N, periods + 1, n), np.nan)
    mx = np.full((N, n + n_mon), np.nan)
    rms = np.full_like(mx, np.nan)
    nonpos = np.full((N, n_mon), np.nan)
    for i in range(N):  # read back (views into each member's buffer)
        template.ip, template.fp = IP[i], FP[i]
        ts, ys = template.strobe()
        strobe[i, :ys.shape[0]] = ys
        st = template.window_stats()
        if st["time"] > 0:
            mx[i], rms[i] = st["max_abs"], st["rms"]
            nonpos[i] = st["nonpositive_time"] / st["time"]
    return CODES, Y, strobe, mx, rms, nonpos
