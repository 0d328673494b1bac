"""Controlled ensembles: N closed loops (each controller designed on its member's configuration) in one
compiled call per stretch, parallel over cores.

The members' packed parameters, roads, controller parameters and delay histories are stacked; the
uncontrolled stretch and the controlled stretch are one ``numba.prange`` call each over the members
(:func:`ridechaos.integrate.rk.fixed_kernel` per member, its own delay observer and recorder), only the
switch-on runs in Python.  A member equals :func:`ridechaos.control.closedloop.simulate_controlled` bit for
bit (tests/test_ensemble.py).  The uncontrolled ensembles are :mod:`ridechaos.analysis.ensemble`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import prange

from .._jit import njit
from ..analysis.ensemble import MemberStatus, _check_ensemble_memory, _check_steps, check_member_keys
from ..config import Config, ConfigError
from ..integrate.observers import Recorder
from ..integrate.rk import fixed_kernel
from ..integrate.tableau import RK4
from .common import LoopSystem
from .history import History

__all__ = ["ControlledEnsembleResult", "controlled_ensemble"]


@njit(parallel=True, cache=True)
def _loop_ensemble_kernel(tag, P, rtag, RP, CP, TB, YB, DB, META, HC, AUX, AUXO, W, NP, dtag, OBS, otag, IP, FP, A, b, c,
                          Pm, Y, T0, H, NSTEPS, WORK, CODES):
    for i in prange(P.shape[0]):
        if NSTEPS[i] == 0:  # a member that stopped earlier (the per-period loop)
            continue
        hist = History(TB[i], YB[i], DB[i], META[i], HC[i], AUX[i], AUXO[i])
        system = LoopSystem(tag, P[i], (rtag, RP[i]), CP[i], hist, W[i], NP[i])
        ostate = (dtag, hist, (otag, IP[i], FP[i]), OBS[i])
        code, steps, t_end = fixed_kernel(system, ostate, A, b, c, Pm, Y[i], T0[i], H[i], NSTEPS[i], WORK[i], 0,
                                          False)
        CODES[i] = code


@dataclass
class ControlledEnsembleResult(MemberStatus):
    """Per member of a controlled ensemble: status code, stroboscopic samples (N, on + periods + 1, 8)
    from t = 0, max |.| and RMS over the last quarter of the controlled stretch (8 car states then the
    closed-loop outputs, :attr:`names` order), the switch-on times [s] and whether the stroboscopic samples
    converged to one point (:attr:`converged`, the criterion of :func:`ridechaos.metrics.control_metrics`)."""

    updates: list
    controller: str
    codes: np.ndarray
    strobe: np.ndarray
    max_abs: np.ndarray
    rms: np.ndarray
    names: tuple
    on_periods: int
    periods: int
    converged: np.ndarray
    nonpositive: np.ndarray | None = None
    #: which kernel ran: "exact" (the scalar reference) or the lanes, their width and instruction set
    kernel: str = "exact"
    #: per member, the plant's own updates (:func:`controlled_ensemble`'s ``plants``), or None
    plants: list | None = None
    #: a controller that sets its input once per period (OGY): (N, periods) 1 where it was active, 0 where not,
    #: -1 for the periods after the member stopped; else None
    active: np.ndarray | None = None


def controlled_ensemble(config: Config, controller: str, updates: list[dict], *, on_periods: int = 100,
                        periods: int = 100, plants: list[dict] | None = None,
                        undesigned: str = "raise", workers: int | None = None) -> ControlledEnsembleResult:
    """The closed loop of ``controller`` for every ``config.replace(u)``: ``on_periods`` forcing periods
    uncontrolled, the switch-on, ``periods`` controlled, as :func:`ridechaos.control.closedloop.simulate_controlled`
    runs them (each member's controller designed on its own configuration).  Both stretches are one
    parallel call over the members; only the switch-on (a few vector operations per member) runs in
    Python.  The scalar kernel (``solver.ensemble = "exact"``) gives a member the stroboscopic samples
    simulate_controlled gives, bit for bit (tests/test_ensemble.py); a controller with a lane form runs in SIMD
    lanes by default (:func:`_controlled_lanes`: within 1e-12 of those on a member the control stabilises,
    2.3e-12 measured for the fixed-gain sliding law's sign switching; tests/test_lanes.py).
    ``plants``: per member, updates of the plant alone: the controller is designed on ``config.replace(u)`` and
    drives the car of ``config.replace(u | plants[i])``, as ``simulate_controlled(..., plant=...)`` runs it (a
    robustness Monte Carlo, or the +8 % mass case, as one ensemble; the members are then assembled one by
    one).  A controller that sets its input once per period (OGY's held forces, its ``per_period`` hook) runs
    its controlled stretch period by period: a kernel call per period over the live members, the decisions
    between them (each member's design on its nominal configuration), as simulate_controlled runs it (bit for
    bit on the scalar kernel; in lanes, with a lane law reading the held input from cp, the same decisions
    where the samples agree: :func:`_per_period_lanes`); ``active`` holds the decisions.
    ``undesigned``: what a member whose controller cannot be designed on its configuration gets (its design
    raised :class:`~ridechaos.errors.DesignError`, e.g. no period-1 target orbit for sliding or OGY, or
    the car's own run failed in the orbit search, :class:`~ridechaos.analysis.orbits.RunFailed`):
    "raise" (the error, before any run) or "flag" (the member is not run; its code
    :data:`~ridechaos.integrate.rk.STATUS_NO_DESIGN`, its samples and statistics NaN; the others run as
    without it: a map's point).  ``workers``: threads building the members' loops and designs (default
    numba's thread count; the results do not depend on it)."""
    if config.solver.method != "rk4":
        raise ConfigError("solver.method: ensembles run the fixed-step rk4 kernel")
    controller = config.control.kind if controller is None else controller
    if on_periods < 1 or periods < 4:
        raise ConfigError(f"--periods: need >= 1 uncontrolled and >= 4 controlled periods, got {on_periods}, "
                          f"{periods}")
    if not updates:
        raise ConfigError("the ensemble is empty")
    check_member_keys(updates)
    check_member_keys(plants or (), "the plants")
    _check_ensemble_memory(len(updates), on_periods + periods + 1, 2 * 20 + 8)
    _check_steps((on_periods + periods) * config.solver.steps_per_period)
    if plants is not None and len(plants) != len(updates):
        raise ConfigError(f"plants: one per member, got {len(plants)} for {len(updates)} members")
    if undesigned not in ("raise", "flag"):
        raise ValueError(f"undesigned: 'raise' or 'flag', got {undesigned!r}")
    fast = _road_members(config, controller, updates) if plants is None else None
    if fast is not None:
        return _run_members(config, controller, updates, None, fast[0], fast, on_periods, periods)
    loops, designs = _member_loops(config, controller, updates, plants, undesigned == "raise", workers)
    keep = np.array([lp is not None for lp in loops])
    if keep.all():
        return _run_members(config, controller, updates, plants, loops, None, on_periods, periods, designs)
    out = _undesigned_result(config, controller, updates, plants, on_periods, periods)
    if keep.any():
        sub = _run_members(config, controller, [u for u, k in zip(updates, keep) if k],
                           None if plants is None else [q for q, k in zip(plants, keep) if k],
                           [lp for lp in loops if lp is not None], None, on_periods, periods,
                           None if designs is None else [d for d, k in zip(designs, keep) if k])
        for f in ("codes", "strobe", "max_abs", "rms", "converged", "nonpositive", "active"):
            a = getattr(out, f)
            if a is not None:
                a[keep] = getattr(sub, f)
        out.kernel = sub.kernel
    return out


def _member_loops(config: Config, controller: str, updates: list[dict], plants, strict: bool,
                  workers: int | None = None):
    """Each member's closed loop, designed on its configuration (``plants``: driving the plant of
    :func:`controlled_ensemble`), and its ``design`` hook's design for the per-period decisions where it has
    one, the members on ``workers`` threads (:func:`~ridechaos.control.common.in_threads`: a target orbit's
    search and OGY's linearisation integrate without the GIL).  A member without a design gets None for both:
    its design raised :class:`~ridechaos.errors.DesignError` (no target orbit), or
    :class:`~ridechaos.analysis.orbits.RunFailed` (the car's own run failed in the search); ``strict``: the
    error is raised.  (loops, designs or None for a controller without per-period decisions)."""
    from . import plugin
    from .closedloop import closed_loop
    from .common import in_threads
    from ..analysis.orbits import RunFailed
    from ..errors import DesignError

    ctl = plugin.get(controller)
    design = ctl.design if ctl.per_period is not None else None

    def build(i):
        cfg = config.replace(updates[i])
        try:
            plant = None if plants is None else config.replace({**updates[i], **plants[i]})
            return closed_loop(cfg, controller, plant=plant), (design(cfg) if design is not None else None)
        except (DesignError, RunFailed):
            if strict:
                raise
            return None, None

    built = in_threads(build, list(range(len(updates))), workers)
    return [b[0] for b in built], (None if design is None else [b[1] for b in built])


def _undesigned_result(config: Config, controller: str, updates, plants, on_periods: int,
                       periods: int) -> ControlledEnsembleResult:
    """A controlled ensemble's result whose every member is :data:`~ridechaos.integrate.rk.STATUS_NO_DESIGN`:
    NaN samples and statistics, not converged, no period run (the members that have one overwrite theirs, and
    the kernel, in :func:`controlled_ensemble`)."""
    from . import plugin
    from .common import CL_OUTPUT_NAMES
    from ..integrate.rk import STATUS_NO_DESIGN
    from ..models.halfcar import STATE_NAMES

    N, n_mon = len(updates), len(CL_OUTPUT_NAMES)
    per_period = plugin.get(controller).per_period is not None
    return ControlledEnsembleResult(
        list(updates), controller, np.full(N, STATUS_NO_DESIGN, dtype=np.int64),
        np.full((N, on_periods + periods + 1, 8), np.nan), np.full((N, 8 + n_mon), np.nan),
        np.full((N, 8 + n_mon), np.nan), STATE_NAMES + CL_OUTPUT_NAMES, on_periods, periods,
        np.zeros(N, dtype=bool), np.full((N, n_mon), np.nan), kernel="none (no member has a design)",
        plants=None if plants is None else list(plants),
        active=np.full((N, periods), -1, dtype=np.int8) if per_period else None)


def _run_members(config: Config, controller: str, updates, plants, loops, fast, on_periods: int,
                 periods: int, designs=None) -> ControlledEnsembleResult:
    """:func:`controlled_ensemble` on the members' built ``loops`` (``fast``: :func:`_road_members`'s packed
    arrays, or None to stack the loops'); ``designs``: the members' per-period designs, or None to make them."""
    from . import plugin
    from .common import CL_OUTPUT_NAMES, N_CL_OUTPUTS
    from .history import DELAY, history_start
    from ..models.halfcar import STATE_NAMES

    per_period = plugin.get(controller).per_period
    Hs = None
    if fast is not None:
        loops, P, CP, W, NP, RP, rtag, Hstep, T, Hs = fast
    else:
        if any(lp.model.road.period is None or not isinstance(lp.model.road.data, np.ndarray) for lp in loops):
            raise ConfigError("road.kind: controlled ensembles need a periodic road (sine or wavelength)")
        shapes = {(lp.n, lp.cp.shape, lp.model.road.data.shape, lp.model.road.rp[0].dtype,
                   tuple(a.shape for a in lp.H)) for lp in loops}
        if len(shapes) != 1:
            raise ConfigError("the members' loops differ in size (the delay or road kind varies); "
                              "keep control.tau and road.kind fixed across the map")
        P, CP, W, NP = [np.ascontiguousarray(np.stack([getattr(lp.system, f) for lp in loops]))
                        for f in ("p", "cp", "w", "pn")]
        rtag = loops[0].model.road.rp[0]
        RP = np.ascontiguousarray(np.stack([lp.model.road.data for lp in loops]))
        Hstep = np.array([lp.h for lp in loops])
        T = np.array([lp.T for lp in loops])
    N, n = len(loops), loops[0].n
    spp = config.solver.steps_per_period
    if any(round(t / h) != spp for t, h in zip(T, Hstep)):
        raise ConfigError("solver.steps_per_period: every member must take the same steps per period")
    L = _loop_lanes(config, loops, n, RP, rtag, float(np.max((on_periods + periods) * spp * Hstep)))
    if L is not None:
        res = _controlled_lanes(config, controller, list(updates), loops, P, CP, RP, rtag, Hstep, spp, on_periods,
                                periods, L, designs)
        res.plants = None if plants is None else list(plants)
        return res
    if Hs is None:
        Hs = [np.ascontiguousarray(np.stack([getattr(lp.H, f) for lp in loops])) for f in History._fields]
    Y = np.zeros((N, n))
    for i, lp in enumerate(loops):  # the loops now read and write the stacked arrays
        lp.H = History(*(a[i] for a in Hs))
        lp.cp = CP[i]
        lp.system = LoopSystem(lp.system.tag, P[i], (rtag, RP[i]), CP[i], lp.H, W[i], NP[i])
        history_start(lp.H, 0.0, Y[i], lp.derivative(0.0, Y[i]))
    n_on, n_ctrl = on_periods * spp, periods * spp
    n_mon = len(CL_OUTPUT_NAMES)
    template = Recorder(n_states=n, n_monitor=n_mon, strobe_t0=0.0, strobe_period=1.0,
                        strobe_count=on_periods + periods + 1, window=(0.0, 1.0), bound=config.solver.divergence_bound,
                        bound_states=8)
    IP, FP = template.stacked(T, (n_on + 0.75 * n_ctrl) * Hstep, (n_on + n_ctrl) * Hstep)
    OBS = np.zeros((N, max(N_CL_OUTPUTS, 1)))
    WORK = np.empty((N, RK4.stages + 5, n))
    codes = np.zeros(N, dtype=np.int64)
    tag = loops[0].system.tag

    def run(t0, nsteps):
        c = np.zeros(N, dtype=np.int64)
        _loop_ensemble_kernel(tag, P, rtag, RP, CP, *Hs, W, NP, DELAY.tag, OBS, template.state[0], IP, FP, RK4.A, RK4.b,
                              RK4.c, RK4.P, Y, t0, Hstep, np.asarray(nsteps, dtype=np.int64), WORK, c)
        return c

    codes[:] = run(np.zeros(N), np.full(N, n_on))
    t_on = n_on * Hstep  # each member's switch-on on its own step grid
    for i, lp in enumerate(loops):
        if codes[i] == 0:
            lp.switch_on(float(t_on[i]), Y[i])
    active = None
    if per_period is None:
        c2 = run(t_on, np.where(codes == 0, n_ctrl, 0))  # a member that failed before stays as it stopped
    else:  # the input set from the stroboscopic state and held over each period, as simulate_controlled does
        c2, active = _period_by_period(config, plugin.get(controller), updates, designs, codes, periods, t_on,
                                       spp * Hstep, lambda i: loops[i].cp, lambda i: Y[i],
                                       lambda k, live, t: run(t, np.where(live, spp, 0)))
    codes = np.where(codes == 0, c2, codes)
    strobe = np.full((N, on_periods + periods + 1, 8), np.nan)
    mx = np.full((N, 8 + n_mon), np.nan)
    rms = np.full_like(mx, np.nan)
    conv = np.zeros(N, dtype=bool)
    nonpos = np.full((N, n_mon), np.nan)
    tol = config.control.settle_tolerance
    from ..metrics import strobe_converged

    for i in range(N):
        template.ip, template.fp = IP[i], FP[i]
        ts, ys = template.strobe()
        strobe[i, :ys.shape[0]] = ys[:, :8]
        st = template.window_stats()
        if st["time"] > 0:
            keep = list(range(8)) + list(range(n, n + n_mon))
            mx[i], rms[i] = st["max_abs"][keep], st["rms"][keep]
            nonpos[i] = st["nonpositive_time"][:n_mon] / st["time"]
        conv[i] = codes[i] == 0 and strobe_converged(ys[on_periods:, :8], tol)[0]
    return ControlledEnsembleResult(list(updates), controller, codes, strobe, mx, rms, STATE_NAMES + CL_OUTPUT_NAMES,
                                    on_periods, periods, conv, nonpos, plants=None if plants is None else list(plants),
                                    active=active)


def _road_members(config: Config, controller: str, updates: list[dict]):
    """The members' loops packed by array arithmetic, or None where that does not apply: members that change only
    the sine road's keys (a controlled map over frequency and amplitude) of a controller whose parameters read no
    road (its declared ``road_free``).  The car and the controller are then designed once, on ``config``; per
    member only the road rows (:func:`ridechaos.analysis.ensemble.pack_arrays`), the period, step and delay, and
    an empty history differ.  (loops, P, CP, W, NP, RP, road tag, steps, periods, the histories' fields stacked),
    each member's arrays those that ``closed_loop(config.replace(u), controller)`` builds, value for value
    (tests/test_ensemble.py)."""
    from . import plugin
    from .closedloop import ClosedLoop, closed_loop
    from .common import C_TAU, LoopSystem
    from .history import M_H, M_INVH, make_history, ring_size
    from ..analysis.ensemble import _pack_sine_members
    from ..io import check_memory
    from ..simulation import step_size

    controller = config.control.kind if controller is None else controller
    if not plugin.get(controller).decl.road_free:
        return None
    packed = _pack_sine_members(config, updates)
    if packed is None:
        return None
    base = closed_loop(config, controller)
    if base.model.road.period is None:
        return None
    P, RP, rtag, T = packed
    if RP.shape[1] != base.model.road.data.shape[0]:
        return None
    c = config.control
    N = len(updates)
    Hstep = np.array([step_size(config, float(t)) for t in T])
    tau = np.full(N, c.tau) if c.tau > 0 else T.copy()
    if np.any(tau < Hstep):
        return None  # the per-member path says which member's delay is shorter than its step
    CP = np.repeat(base.cp[None, :], N, axis=0)
    CP[:, C_TAU] = tau
    W = np.zeros((N, base.system.w.shape[0]))
    NP = np.repeat(base.system.pn[None, :], N, axis=0)
    n_aux = base.H.aux.shape[1]
    steps = tau / Hstep  # the ring grows with the delay in steps
    lo, hi = int(np.argmin(steps)), int(np.argmax(steps))
    if ring_size(float(tau[lo]), float(Hstep[lo])) != ring_size(float(tau[hi]), float(Hstep[hi])):
        raise ConfigError("the members' loops differ in size (the delay or road kind varies); "
                          "keep control.tau and road.kind fixed across the map")
    # the members' empty rings stacked, as make_history builds each (its meta with the member's step)
    one = make_history(base.n, float(tau[lo]), float(Hstep[lo]), base.H.hconst, n_aux=n_aux)
    check_memory(8.0 * N * sum(a.size for a in one), f"the delay histories of {N} members",
                 "run fewer members at once (a smaller map chunk) or a shorter delay")
    Hs = [np.zeros((N,) + a.shape) for a in one]
    Hs[3][:] = one.meta
    Hs[3][:, M_H] = Hstep
    Hs[3][:, M_INVH] = 1.0 / Hstep
    Hs[4][:] = base.H.hconst
    loops = []
    for i in range(N):
        H = History(*(a[i] for a in Hs))
        system = LoopSystem(base.system.tag, P[i], (rtag, RP[i]), CP[i], H, W[i], NP[i])
        loops.append(ClosedLoop(base.controller, system, H, CP[i], base.n, float(Hstep[i]), float(T[i]),
                                float(tau[i]), None, base.nominal, base.history_constant))
    return loops, P, CP, W, NP, RP, rtag, Hstep, T, Hs


def _loop_lanes(config: Config, loops, n: int, RP, rtag, t_end: float) -> int | None:
    """The lane count for these loops, or None for the scalar kernel: ``solver.ensemble = "lanes"``, the
    controller has a lane form whose state size the loop has (so no actuator lag's two states), its module's
    optional ``lane_accepts(config)`` is true, the history before the switch-on is the uncontrolled run, and the
    road's lane form is accurate up to ``t_end`` [s]."""
    from . import plugin
    from ..integrate.lanes import lane_width, road_lanes_valid

    ctl = plugin.get(loops[0].controller)
    if config.solver.ensemble != "lanes" or ctl.lanes is None or n != ctl.lanes.n_states:
        return None
    accepts = getattr(ctl.module, "lane_accepts", None)  # a controller whose lane form is not (yet) the faster one
    if accepts is not None and not accepts(config):
        return None
    if any(lp.history_constant is not None for lp in loops) or not road_lanes_valid(rtag, RP, t_end):
        return None
    return lane_width()


def _controlled_lanes(config, controller, updates, loops, P, CP, RP, rtag, Hstep, spp, on_periods, periods, L,
                      designs=None):
    """:func:`controlled_ensemble` in SIMD lanes (:mod:`ridechaos.control.lane_loop`,
    :mod:`ridechaos.control.sliding_lanes`): the two stretches are two lane-kernel calls sharing each member's
    delay history (:class:`ridechaos.integrate.lanes.LaneHistory`); between them the switch-on: the
    controller's ``switch_on`` hook on the delayed state the lanes read at t_on, and ``cp[C_ACTIVE]``."""
    from . import plugin
    from .common import C_ACTIVE, C_TAU, CL_OUTPUT_NAMES
    from .history import M_NBUF
    from ..integrate.lanes import LaneHistory, history_read, provenance, run_ensemble
    from ..metrics import strobe_converged_many
    from ..models.halfcar import STATE_NAMES

    N = P.shape[0]
    ctl = plugin.get(loops[0].controller)
    n = ctl.lanes.n_states
    nbuf = int(max(lp.H.meta[M_NBUF] for lp in loops))
    if not ctl.lanes.reads_history and "switch_on" not in ctl.decl.hooks:
        nbuf = 4  # the lanes read nothing back (the kernel copies its ring in and out at every call)
    hist = LaneHistory.empty(Hstep, n, nbuf, L, np.stack([lp.H.hconst for lp in loops]), n_aux=ctl.lanes.n_aux)
    NP = np.stack([lp.system.pn for lp in loops])
    X = np.concatenate([P, CP, NP], axis=1)  # the lane forms' pack takes [p, cp, pn]
    n_on, n_ctrl = on_periods * spp, periods * spp
    bound = config.solver.divergence_bound
    off = np.inf, np.inf
    tag = loops[0].system.tag
    one = run_ensemble(tag, X, rtag, RP, Hstep, n_on, every=spp, n_strobe=on_periods + 1, window=off, bound=bound,
                       nbound=8, lanes=L, history=hist)
    codes = one["codes"]
    t_on = n_on * Hstep
    c0 = P.shape[1]
    if "switch_on" in ctl.decl.hooks:  # the law's hook, on the delayed state its lanes read at t_on
        yd = history_read(hist, t_on, X[:, c0 + C_TAU], N)
        for i in range(N):
            if codes[i] == 0:
                ctl.switch_on(X[i, c0:c0 + CP.shape[1]], one["y"][i], yd[i])
    X[:, c0 + C_ACTIVE] = 1.0  # the switch-on at t_on = n_on h on each member's grid
    window = (t_on + 0.75 * n_ctrl * Hstep, t_on + n_ctrl * Hstep)
    active = None
    if ctl.per_period is None:
        two = run_ensemble(tag, X, rtag, RP, Hstep, np.where(codes == 0, n_ctrl, 0), every=spp,
                           n_strobe=periods + 1, window=window, bound=bound, y0=one["y"], t0=t_on, nbound=8, lanes=L,
                           history=hist)
    else:
        two, active = _per_period_lanes(config, ctl, updates, designs, X, c0, CP.shape[1], codes, one["y"], rtag, RP,
                                        Hstep, spp, periods, t_on, window, bound, L, hist, tag)
    codes = np.where(codes == 0, two["codes"], codes)
    strobe = np.concatenate([one["strobe"], two["strobe"][:, 1:]], axis=1)[:, :, :8]
    span = two["time"][:, None]
    keep = list(range(8)) + list(range(n, n + len(CL_OUTPUT_NAMES)))  # the car's states and the outputs
    with np.errstate(invalid="ignore", divide="ignore"):
        mx = np.where(span > 0, two["max_abs"][:, keep], np.nan)
        rms = np.where(span > 0, np.sqrt(two["sumsq"][:, keep] / span), np.nan)
        nonpos = np.where(span > 0, two["nonpositive"] / span, np.nan)
    tol = config.control.settle_tolerance
    conv = (codes == 0) & strobe_converged_many(strobe[:, on_periods:], tol)
    return ControlledEnsembleResult(updates, controller, codes, strobe, mx, rms, STATE_NAMES + CL_OUTPUT_NAMES,
                                    on_periods, periods, conv, nonpos, provenance(L), active=active)


def _period_by_period(config, ctl, updates, designs, codes, periods: int, t_on, T, cp_of, state_of, run_period):
    """The controlled stretch of a controller that sets its input once per period (its ``per_period`` hook, OGY),
    as simulate_controlled runs it: before each period, each live member's decision on its stroboscopic state
    ``state_of(i)`` written into its parameters ``cp_of(i)`` (the design on its nominal configuration), then
    ``run_period(k, live, t) -> codes`` runs period k from the times t [s] (the live members only).  ``T`` [s]
    the members' periods (spp steps each, the start times by repeated addition, as the kernels' grids).
    ``designs``: the members' designs (None: made here, cached per configuration).  Returns the stretch's codes
    and ``active`` (N, periods): 1 active, 0 waiting, -1 not run (stopped)."""
    N = len(updates)
    if designs is None:
        designs = [ctl.design(config.replace(u)) for u in updates]
    active = np.full((N, periods), -1, dtype=np.int8)
    c2 = np.zeros(N, dtype=np.int64)
    t = np.array(t_on, dtype=float)
    for k in range(periods):
        live = (codes == 0) & (c2 == 0)
        if not live.any():
            break
        for i in np.nonzero(live)[0]:
            active[i, k] = ctl.per_period(cp_of(i), designs[i], state_of(i))
        c2 = np.where(live, run_period(k, live, t), c2)
        t = t + T
    return c2, active


def _per_period_lanes(config, ctl, updates, designs, X, c0, ncp, codes, y0, rtag, RP, Hstep, spp, periods, t_on,
                      window, bound, L, hist, tag):
    """:func:`_period_by_period` in lanes: a lane-kernel call per period over the live members, the decisions
    written into their lane rows of cp between the calls (the lanes re-pack them at each call).  Returns the
    stretch's observers as one :func:`~ridechaos.integrate.lanes.run_ensemble` call gives them (the window
    statistics summed over the calls, the maxima of their maxima: those of one call over the stretch to
    rounding, each call starting at its period's time) and ``active``."""
    from ..integrate.lanes import lanes_of, run_ensemble

    N = X.shape[0]
    spec = lanes_of(tag)
    m = spec.n_states + spec.n_outputs
    out = {"max_abs": np.zeros((N, m)), "sumsq": np.zeros((N, m)), "nonpositive": np.zeros((N, spec.n_outputs)),
           "time": np.zeros(N)}
    y = np.array(y0, dtype=float)
    strobe = np.full((N, periods + 1, y.shape[1]), np.nan)
    strobe[:, 0] = np.where((codes == 0)[:, None], y, np.nan)

    def run_period(k, live, t):
        nonlocal y
        r = run_ensemble(tag, X, rtag, RP, Hstep, np.where(live, spp, 0), every=spp, n_strobe=2, window=window,
                         bound=bound, y0=y, t0=t, nbound=8, lanes=L, history=hist)
        y = r["y"]
        strobe[live, k + 1] = r["strobe"][live, 1]
        out["max_abs"] = np.maximum(out["max_abs"], r["max_abs"])
        for key in ("sumsq", "nonpositive", "time"):
            out[key] += r[key]
        return r["codes"]

    c2, active = _period_by_period(config, ctl, updates, designs, codes, periods, t_on, spp * Hstep,
                                   lambda i: X[i, c0:c0 + ncp], lambda i: y[i], run_period)
    return out | {"codes": c2, "y": y, "strobe": strobe}, active
