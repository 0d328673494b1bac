"""Basins of attraction on a 2-D slice of initial states: attractors found by recurrence on the stroboscopic map,
basin fractions, basin and boundary entropy, basin stability, the disturbance margin of the small orbit.

The slice.  Every member starts from ``base + u e_x + v e_y`` for (u, v) on the grid of the two axes, each a
state component (``x_b``, ``v_b``, ...) or ``phase``, the road phase [rad] at which the member starts (its
start time phase / 2 pi T, rounded to the step grid).  ``base`` is the static equilibrium at rest (0) or the
state of a given orbit at the member's start phase.

The runs.  All members of the slice are one batched ensemble of the same configuration: ``transient`` forcing
periods (each member's first stretch ends at a multiple of T, so that every member is sampled at the same
phase), then ``record`` periods whose period-end states are its stroboscopic samples, with the window
statistics of the recorded stretch (max |.| and the time <= 0 of the outputs: the validity flags).  The half car
runs in SIMD lanes (:mod:`ridechaos.integrate.lanes`) or, with ``solver.ensemble = "exact"``, on the scalar
kernel; any other registered system (:class:`FlowProblem`) and any vectorised map (:class:`MapProblem`) run
the same analysis.

The attractors (in the manner of Datseris & Wagemakers 2022, batched).  Each state is measured in units of its
scale (the spread of the recorded samples, :func:`sample_scale`).  A member whose recorded samples recur with a
period p <= ``max_period`` (each sample within ``tol`` scales of the one p periods before: strict, so that a
slowly converging spiral does not pass for a period-p orbit; a p-cycle whose points repeat after q | p periods to
within ``cell`` counts as a q-cycle) is on a period-p orbit; members on the same orbit (the same cells of size
``cell`` of its p points, up to a cyclic shift, or points within 1.5 cells) are one attractor.  The others
(chaotic, quasi-periodic, or not yet converged) are claimed by their recurrences: a member whose samples come
within ``cell`` (max-norm) of exactly one attractor's points belongs to it (as the recurrence method labels a
trajectory that enters a known attractor's cells); the rest are the nodes of a recurrence graph, each sample
joined to its nearest samples (``NEIGHBOURS``) within that radius and to the next sample of its member, and a
connected component that reaches exactly one attractor belongs to it, one that reaches none and has at least
``min_members`` members is a new attractor.  What no attractor claims is tried again with a radius twice as
large, ``levels`` times, and new (aperiodic) attractors are made only at the largest of these radii: a chaotic
attractor's few recorded samples per member are far apart in 8 dimensions, and it would split.  What is still
unclaimed, or claimed by two attractors, is *unresolved* (label -2); a run that failed (diverged, non-finite)
is label -1.  Each attractor's regime is the classifier's (:func:`ridechaos.analysis.classify.classify_samples`)
on a representative member's samples, and for the car its validity flags (:mod:`ridechaos.validity`) from that
member's window statistics.

The figures of merit.

* Basin fraction of each attractor, with its binomial standard error sqrt(f (1 - f) / N).
* Basin entropy S_b and boundary entropy S_bb (Daza, Wagemakers, Georgeot, Guery-Odelin & Sanjuan, Sci. Rep. 6
  (2016) 31416): the slice is covered by boxes of ``box`` x ``box`` grid points; in box i with label fractions
  p_ij, S_i = -sum_j p_ij ln p_ij; S_b is the mean over all boxes, S_bb over the boxes with S_i > 0; each with
  the standard error of its mean over the boxes.  S_bb > ln 2 is their sufficient condition for a fractal
  boundary.
* Basin stability (Menck, Heitzig, Marwan & Kurths, Nat. Phys. 9 (2013) 89): the fraction of ``samples``
  initial states drawn uniformly from the slice's rectangle that reach each attractor, with a 95 % Wilson
  interval.
* Global continuation (:func:`continue_basins`): the slice over a parameter's values, each attractor matched
  to the nearest one of the previous value, and the basin fractions of the matched attractors.
* The disturbance margin: per road phase, the smallest perturbation of size h along ``direction`` (a bump
  lifting the front wheel: ``x_f``) of the small periodic orbit's state at that phase that leaves its basin,
  bracketed on a grid of heights and then by bisection.

References
----------
G. Datseris, A. Wagemakers, Effortless estimation of basins of attraction, Chaos 32 (2022) 023104,
doi:10.1063/5.0076568.
A. Daza et al., Basin entropy: a new tool to analyze uncertainty in dynamical systems, Sci. Rep. 6 (2016)
31416, doi:10.1038/srep31416.
P. J. Menck et al., How basin stability complements the linear-stability paradigm, Nat. Phys. 9 (2013) 89,
doi:10.1038/nphys2516.
G. Datseris, K. L. Rossi, A. Wagemakers, Framework for global stability analysis of dynamical systems, Chaos 33
(2023) 073151, doi:10.1063/5.0159675.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import prange

from .._jit import njit
from ..config import Config, ConfigError
from ..integrate.rk import fixed_kernel

__all__ = ["Attractor", "BasinSlice", "CarProblem", "FlowProblem", "MapProblem", "SliceAxis", "basin_entropy",
           "basin_slice", "basin_stability", "continue_basins", "disturbance_margin", "find_attractors"]

#: Label of a member whose run failed (diverged, non-finite), and of one no attractor claims.
FAILED = -1
UNRESOLVED = -2
#: Recurrence graph: nearest neighbours per sample, and the most points of an attractor searched.
NEIGHBOURS = 6
MAX_TREE_POINTS = 20000
#: A component's scale is at least this fraction of its size and of the largest component's (sample_scale).
MOTION_FLOOR = 5e-2
SCALE_FLOOR = 1e-2
#: Members whose samples an aperiodic attractor keeps as its points.
MAX_CLOUD_MEMBERS = 64
#: The disturbance margin's ``reached`` for a phase whose perturbations up to h_max all stay in the basin.
NOT_LEFT = -3


@dataclass(frozen=True)
class SliceAxis:
    """One axis of the slice: ``name`` a state component or ``phase`` [rad], and its values."""

    name: str
    values: np.ndarray


@njit(parallel=True, cache=True)
def _car_kernel(tag, P, rtag, RP, otag, IP, FP, A, b, c, Pm, Y, T0, H, NS, WORK, CODES):
    for i in prange(Y.shape[0]):
        system = (tag, P[i], (rtag, RP[i]))  # each member its own road row: the road caches its last time
        ostate = (otag, IP[i], FP[i])
        code, steps, t_end = fixed_kernel(system, ostate, A, b, c, Pm, Y[i], T0[i], H, NS[i], WORK[i], 0, False)
        CODES[i] = code


@njit(parallel=True, cache=True)
def _system_kernel(system, otag, IP, FP, A, b, c, Pm, Y, T0, H, NS, WORK, CODES):
    for i in prange(Y.shape[0]):
        ostate = (otag, IP[i], FP[i])
        code, steps, t_end = fixed_kernel(system, ostate, A, b, c, Pm, Y[i], T0[i], H, NS[i], WORK[i], 0, False)
        CODES[i] = code


class _Stepper:
    """Shared by the flow problems: ``advance(Y, T0, NS, stats)`` integrates every member NS steps from T0."""

    n_states: int
    period: float
    steps_per_period: int
    output_names: tuple = ()

    def _scalar(self, run, Y, T0, NS, stats, bound, strobe=0):
        from ..integrate import observers as ob
        from ..integrate.observers import Recorder
        from ..integrate.tableau import RK4

        N, n = Y.shape
        nm = len(self.output_names) if stats else 0
        rec = Recorder(n_states=n, n_monitor=nm, window=(-math.inf, math.inf) if stats else None, bound=bound,
                       strobe_period=self.period if strobe else None, strobe_count=strobe + 1 if strobe else 0)
        IP = np.tile(rec.ip, (N, 1))
        FP = np.tile(rec.fp, (N, 1))
        T0 = np.ascontiguousarray(T0, dtype=float)
        if strobe:  # each member's samples from its own start, one period apart
            FP[:, ob.F_STROBE_T0] = T0
            FP[:, ob.F_NEXT] = T0
        WORK = np.empty((N, RK4.stages + 5, n))
        CODES = np.zeros(N, dtype=np.int64)
        Y = np.ascontiguousarray(Y, dtype=float).copy()
        run(IP, FP, RK4, Y, T0, np.ascontiguousarray(NS, dtype=np.int64), WORK, CODES, rec.state[0])
        mx = np.full((N, n + nm), np.nan) if stats else None
        nonpos = np.full((N, nm), np.nan) if stats else None
        S = np.full((N, strobe, n), np.nan) if strobe else None
        if stats or strobe:
            for i in range(N):
                rec.ip, rec.fp = IP[i], FP[i]
                if stats:
                    st = rec.window_stats()
                    if st["time"] > 0:
                        mx[i] = st["max_abs"]
                        nonpos[i] = st["nonpositive_time"] / st["time"]
                if strobe:
                    ys = rec.strobe()[1][1:]
                    S[i, : ys.shape[0]] = ys
        return Y, CODES, mx, nonpos, S

    def record(self, Y, T0, K):
        """K periods from Y at T0 (N,): the states one period apart (N, K, n) (NaN after a failure), the codes,
        and the stretch's max |.| and output-nonpositive fractions."""
        Y, codes, mx, nonpos, S = self._run(Y, T0, np.full(Y.shape[0], K * self.steps_per_period, np.int64),
                                            stats=True, strobe=K)
        return Y, codes, S, mx, nonpos

    def advance(self, Y, T0, NS, stats=False):
        """Every member NS steps from T0: (Y, codes, max |.|, output-nonpositive fractions)."""
        return self._run(Y, T0, NS, stats)[:4]


class FlowProblem(_Stepper):
    """Any registered T-periodic system: ``system`` its tuple (shared by all members: it must keep no state
    in its arrays), ``n_states``, the forcing ``period`` [s] and ``steps_per_period`` RK4 steps."""

    def __init__(self, system, n_states: int, period: float, steps_per_period: int, bound: float = 1e6):
        self.system, self.n_states, self.period = system, int(n_states), float(period)
        self.steps_per_period, self.bound = int(steps_per_period), float(bound)
        self.state_names = tuple(f"y{i}" for i in range(self.n_states))
        self.kernel = "scalar"

    def _run(self, Y, T0, NS, stats=False, strobe=0):
        h = self.period / self.steps_per_period

        def run(IP, FP, tab, Y, T0, NS, WORK, CODES, otag):
            _system_kernel(self.system, otag, IP, FP, tab.A, tab.b, tab.c, tab.P, Y, T0, h, NS, WORK, CODES)

        return self._scalar(run, Y, T0, NS, stats, self.bound, strobe)

    def validity(self, max_abs, liftoff):
        return []


class CarProblem(_Stepper):
    """The half car of a configuration: SIMD lanes unless ``solver.ensemble = "exact"`` (or the road has no
    lane form), the scalar kernel otherwise."""

    def __init__(self, config: Config):
        from ..models.halfcar import OUTPUT_NAMES, STATE_NAMES, HalfCar
        from .ensemble import pack_arrays

        if config.solver.method != "rk4":
            raise ConfigError("solver.method: basins run the fixed-step rk4 kernel")
        self.config = config
        model = HalfCar.from_config(config)
        if model.road.period is None:
            raise ConfigError(f"road.kind: basins need a periodic road, got {config.road.kind!r}")
        self.P, self.RP, self.rtag, T = pack_arrays(config, [{}])
        self.period = float(T[0])
        self.steps_per_period = config.solver.steps_per_period
        self.n_states = 8
        self.state_names = STATE_NAMES
        self.output_names = OUTPUT_NAMES
        self.bound = config.solver.divergence_bound
        self.lanes = None
        self._limits = None

    def _lanes(self, t_end):
        from ..models.halfcar import PASSIVE
        from .ensemble import ensemble_lanes

        return ensemble_lanes(self.config, PASSIVE.tag, self.rtag, self.RP, t_end)

    @property
    def kernel(self) -> str:
        from ..integrate.lanes import provenance

        L = self._lanes(1e4 * self.period)
        return "exact" if L is None else provenance(L)

    def _run(self, Y, T0, NS, stats=False, strobe=0):
        from ..integrate.lanes import run_ensemble
        from ..models.halfcar import PASSIVE

        N = Y.shape[0]
        h = self.period / self.steps_per_period
        t_end = float(np.max(T0 + NS * h)) if N else 0.0
        L = self._lanes(t_end)
        P = np.broadcast_to(self.P[0], (N, self.P.shape[1]))
        RP = np.broadcast_to(self.RP[0], (N, self.RP.shape[1]))
        if L is not None:
            end = T0 + NS * h
            out = run_ensemble(PASSIVE.tag, P, self.rtag, RP, np.full(N, h), NS,
                               every=self.steps_per_period if strobe else 0, n_strobe=strobe + 1 if strobe else 0,
                               window=(T0 - h, end + h) if stats else (math.inf, math.inf), bound=self.bound,
                               y0=Y, t0=T0, lanes=L)
            S = out["strobe"][:, 1:] if strobe else None
            if not stats:
                return out["y"], out["codes"], None, None, S
            span = out["time"][:, None]
            with np.errstate(invalid="ignore", divide="ignore"):
                mx = np.where(span > 0, out["max_abs"], np.nan)
                nonpos = np.where(span > 0, out["nonpositive"] / span, np.nan)
            return out["y"], out["codes"], mx, nonpos, S
        P, RP = np.ascontiguousarray(P), np.ascontiguousarray(RP)

        def run(IP, FP, tab, Y, T0, NS, WORK, CODES, otag):
            _car_kernel(PASSIVE.tag, P, self.rtag, RP, otag, IP, FP, tab.A, tab.b, tab.c, tab.P, Y, T0, h, NS, WORK,
                        CODES)

        return self._scalar(run, Y, T0, NS, stats, self.bound, strobe)

    def validity(self, max_abs, liftoff):
        """The validity flags (names) of a motion with window statistics ``max_abs`` (states then outputs)."""
        from .. import validity

        if self._limits is None:
            self._limits = validity.Limits.from_config(self.config)
        names = self.state_names + self.output_names
        flags = validity.check(self._limits, dict(zip(names, max_abs)), {"front": liftoff[0], "rear": liftoff[1]})
        return validity.names(flags)

    def liftoff(self, nonpos):
        i, j = self.output_names.index("tire_force_f"), self.output_names.index("tire_force_r")
        return nonpos[:, [i, j]]


class MapProblem:
    """A map x -> f(X, p) vectorised over members (X (N, n) -> (N, n)); one iteration is one 'period'."""

    def __init__(self, f, n_states: int, bound: float = 1e6):
        self.f, self.n_states, self.bound = f, int(n_states), float(bound)
        self.period, self.steps_per_period = 1.0, 1
        self.state_names = tuple(f"y{i}" for i in range(self.n_states))
        self.kernel = "numpy"
        self.output_names = ()

    def advance(self, Y, T0, NS, stats=False):
        Y = np.array(Y, dtype=float)
        codes = np.zeros(Y.shape[0], dtype=np.int64)
        for k in range(int(np.max(NS)) if NS.size else 0):
            act = (NS > k) & (codes == 0)
            with np.errstate(all="ignore"):
                Y[act] = self.f(Y[act])
            bad = act & ~(np.all(np.isfinite(Y), axis=1) & np.all(np.abs(Y) <= self.bound, axis=1))
            codes[bad] = 10
        mx = np.abs(Y) if stats else None
        return Y, codes, mx, (np.zeros((Y.shape[0], 0)) if stats else None)

    def record(self, Y, T0, K):
        S = np.full((Y.shape[0], K, self.n_states), np.nan)
        codes = np.zeros(Y.shape[0], dtype=np.int64)
        mx = np.zeros_like(np.asarray(Y, dtype=float))
        for k in range(K):
            Y, c, m, _ = self.advance(Y, T0, np.where(codes == 0, 1, 0).astype(np.int64), stats=True)
            codes = np.where(codes == 0, c, codes)
            ok = codes == 0
            S[ok, k] = Y[ok]
            mx = np.fmax(mx, m)
        return Y, codes, S, mx, np.zeros((Y.shape[0], 0))

    def validity(self, max_abs, liftoff):
        return []


def start_states(problem, xaxis: SliceAxis, yaxis: SliceAxis, base=None, base_orbit=None):
    """The members' initial states Y (N, n) and start step indices S0 (N,) of the slice (row-major, y outer):
    ``base`` (n,) a fixed state (default 0), or ``base_orbit(phase_steps) -> (N, n)`` the states of an orbit
    at those start steps."""
    yy, xx = np.meshgrid(yaxis.values, xaxis.values, indexing="ij")
    return states_at(problem, xaxis.name, xx.ravel(), yaxis.name, yy.ravel(), base, base_orbit)


def states_at(problem, xname: str, U, yname: str, V, base=None, base_orbit=None):
    """Initial states and start steps of members at the axis values U, V (N,) of the axes named ``xname``,
    ``yname`` (a state, or ``phase`` [rad]: the start time phase / 2 pi T rounded to the step grid)."""
    N = U.size
    spp = problem.steps_per_period
    S0 = np.zeros(N, dtype=np.int64)
    for name, vals in ((xname, U), (yname, V)):
        if name == "phase":
            S0 = np.rint(np.mod(vals, 2 * math.pi) / (2 * math.pi) * spp).astype(np.int64) % spp
    if base_orbit is not None:
        Y = np.array(base_orbit(S0), dtype=float)
    else:
        Y = np.zeros((N, problem.n_states)) if base is None else np.tile(np.asarray(base, dtype=float), (N, 1))
    names = list(problem.state_names)
    for name, vals in ((xname, U), (yname, V)):
        if name != "phase":
            Y[:, names.index(name)] += vals
    return Y, S0


def integrate_members(problem, Y0, S0, transient: int, record: int):
    """Each member from Y0 at step S0 (of the forcing period): the transient up to the end of period
    ``transient`` (or, for S0 > 0, one period more), then ``record`` periods.  Returns the samples (N, record,
    n) (all NaN for a member whose run failed), the run codes (N,), and the recorded stretch's max |.|
    (N, n + outputs) and output-nonpositive fractions (N, outputs) (NaN where the run failed first)."""
    spp = problem.steps_per_period
    h = problem.period / spp
    N, n = Y0.shape
    T0 = S0 * h
    first = (transient + (S0 > 0)) * spp - S0
    Y, codes, _, _ = problem.advance(np.asarray(Y0, dtype=float), T0, first.astype(np.int64))
    codes = np.array(codes, dtype=np.int64)
    N_ok = codes == 0
    S = np.full((N, record, n), np.nan)
    nm = len(getattr(problem, "output_names", ()))
    mx = np.full((N, n + nm), np.nan)
    nonpos = np.full((N, nm), np.nan)
    if N_ok.any():  # the recorded stretch: one call, a sample every period (all members at phase 0 now)
        Yk, ck, Sk, m, q = problem.record(Y[N_ok], (T0 + first * h)[N_ok], record)
        codes[N_ok] = ck
        S[N_ok] = Sk
        mx[N_ok], nonpos[N_ok] = m, q
    S[codes != 0] = np.nan
    return S, codes, mx, nonpos


@dataclass
class Attractor:
    """One attractor of the slice: ``label``, its ``period`` (0: aperiodic; the classifier's where the
    recurrence saw none), ``members`` (grid points in its basin), the representative member's ``index`` and
    recorded ``samples`` (record, n), its ``regime`` (the classifier's label, or non-physical) and validity
    ``flags``, and its amplitude ``max_abs`` (n,)."""

    label: int
    period: int
    members: int
    index: int
    samples: np.ndarray
    regime: str = ""
    flags: list = field(default_factory=list)
    max_abs: np.ndarray | None = None
    #: the period the recurrence found (0: joined by recurrences), and the points that claim new members: the
    #: orbit's points, or the recorded samples of up to MAX_CLOUD_MEMBERS members
    recurrence_period: int = 0
    points: np.ndarray | None = None

    def as_dict(self, names) -> dict:
        return {"label": self.label, "period": self.period, "members": self.members, "regime": self.regime,
                "flags": list(self.flags),
                "max_abs": dict(zip(names, map(float, self.max_abs))) if self.max_abs is not None else {}}


def _cells(U, cell):
    """Integer cell coordinates of normalised samples (..., n)."""
    return np.floor(U / cell).astype(np.int64)


def _hash(C):
    """One int64 per cell (..., n) -> (...)."""
    h = np.zeros(C.shape[:-1], dtype=np.uint64)
    for m in range(C.shape[-1]):
        h = (h * np.uint64(1000003)) ^ (C[..., m].astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15))
    return h.view(np.int64)


def sample_scale(S, codes) -> np.ndarray:
    """Each component's scale: the 1-99 % spread of the recorded samples of the runs that completed, at least
    MOTION_FLOOR of the component's size (its 99 % quantile of |.|: a slice whose members all end on one orbit
    has hardly any spread) and SCALE_FLOOR of the largest scale (a component that hardly varies has converged
    everywhere: its residual differences say nothing of which attractor a member is on)."""
    n = S.shape[-1]
    ok = (codes == 0) & np.all(np.isfinite(S), axis=(1, 2))
    if not ok.any():
        return np.ones(n)
    flat = S[ok].reshape(-1, n)
    lo, hi = np.percentile(flat, [1, 99], axis=0)
    spread = hi - lo
    size = np.percentile(np.abs(flat), 99, axis=0)  # the motion's own size: where all members end on one orbit
    spread = np.maximum(spread, MOTION_FLOOR * size)
    return np.maximum(spread, max(SCALE_FLOOR * float(np.max(spread)), 1e-12))


def find_attractors(S, codes, *, scale=None, cell: float = 0.02, tol: float = 1e-5, max_period: int = 8,
                    min_members: int = 3, levels: int = 4, known=None):
    """Label every member by its attractor (module docstring).  ``S`` (N, K, n) recorded samples, ``codes``
    (N,) run codes, ``scale`` (n,) each component's scale (default :func:`sample_scale`).  ``known``: attractors
    found before, as (period, points (m, n)) (their orbit's points, or samples of their cloud), which keep
    their labels 0, 1, ... and claim the members that reach them.  Returns ``labels`` (N,) and the attractors
    as (period, member indices, points (m, n)) in label order."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    N, K, n = S.shape
    ok = (codes == 0) & np.all(np.isfinite(S), axis=(1, 2))
    labels = np.full(N, FAILED, dtype=np.int64)
    scale = sample_scale(S, codes) if scale is None else np.asarray(scale, dtype=float)
    U = S / scale
    # attractors: [period, members (list), normalised points]
    attractors = [[int(p), [], np.asarray(pts, dtype=float).reshape(-1, n) / scale] for p, pts in (known or [])]
    if not ok.any():
        return labels, [(p, np.array(m, dtype=np.int64), pts * scale) for p, m, pts in attractors]
    period = np.zeros(N, dtype=np.int64)
    for p in range(max_period, 0, -1):  # the smallest period wins
        if K <= p:
            continue
        d = np.max(np.abs(U[:, p:] - U[:, :-p]), axis=(1, 2))
        period[ok & (d < tol)] = p
    # a p-cycle whose points repeat with a divisor q of p to within a cell is a q-cycle still converging (a
    # spiral whose rotation nearly closes after p periods)
    for p in range(2, max_period + 1):
        for q in range(1, p):
            sel = np.where(period == p)[0]
            if p % q == 0 and sel.size:
                d = np.max(np.abs(U[sel, K - p + q:] - U[sel, K - p:K - q]), axis=(1, 2))
                period[sel[d < cell]] = q
    # periodic members: one attractor per orbit (the cells of its p points as a set; then by distance)
    keys = {}
    for p in range(1, max_period + 1):
        sel = np.where(ok & (period == p))[0]
        if not sel.size:
            continue
        H = np.sort(_hash(_cells(U[sel, K - p:], cell)), axis=1)  # (M, p): the orbit's cells, any shift
        _, first, inv = np.unique(H, axis=0, return_index=True, return_inverse=True)
        inv = inv.ravel()
        order = np.argsort(inv, kind="stable")
        bounds = np.searchsorted(inv[order], np.arange(first.size + 1))
        for g in np.argsort(first, kind="stable"):  # groups in member order
            keys[(p, int(g))] = sel[order[bounds[g]:bounds[g + 1]]].tolist()
    n_known = len(attractors)
    for (p, _), idx in keys.items():
        pts = U[idx[0], K - p:]
        for a in attractors:
            if a[0] == p and a[2].shape[0] == p and min(
                    np.max(np.abs(np.roll(a[2], s, axis=0) - pts)) for s in range(p)) < 1.5 * cell:
                a[1].extend(idx)
                break
        else:
            # a known attractor (a cloud of samples, or an orbit seen with another period) claims the orbit it
            # contains
            near = [lab for lab in range(n_known) if attractors[lab][2].shape[0]
                    and np.all(cKDTree(attractors[lab][2]).query(pts, p=np.inf)[0] < 1.5 * cell)]
            if len(near) == 1:
                attractors[near[0]][1].extend(idx)
            else:
                attractors.append([int(p), list(idx), pts])
    for lab, a in enumerate(attractors):
        labels[a[1]] = lab
    # the others: joined by their recurrences, at the finest resolution that claims them
    left = np.where(ok & (period == 0))[0]
    for lev in range(levels):
        if not left.size:
            break
        r = cell * 2.0**lev
        # first each member by itself: its samples come within r of exactly one attractor's points
        R = left.size
        pts = U[left].reshape(R * K, n)
        claims = np.zeros((R, len(attractors)), dtype=bool)
        for lab, a in enumerate(attractors):
            apts = a[2] if a[2].shape[0] else U[a[1]].reshape(-1, n)
            apts = apts[:: max(1, apts.shape[0] // MAX_TREE_POINTS)]
            d, _ = cKDTree(apts).query(pts, k=1, p=np.inf, distance_upper_bound=r, workers=-1)
            claims[:, lab] = np.isfinite(d).reshape(R, K).any(axis=1)
        n_own = claims.sum(axis=1)
        for lab in range(len(attractors)):
            sel = (n_own == 1) & claims[:, lab]
            if sel.any():
                labels[left[sel]] = lab
                attractors[lab][1].extend(left[sel].tolist())
        rest = n_own != 1
        claimed_now = [left[(n_own == 1) & claims[:, lab]] for lab in range(len(attractors))]
        left, claims = left[rest], claims[rest]
        if not left.size:
            break
        # the members just claimed carry their attractor's label: a remaining member that comes within r of
        # their samples reaches that attractor too
        for lab, mem in enumerate(claimed_now):
            if mem.size:
                mpts = U[mem].reshape(-1, n)
                mpts = mpts[:: max(1, mpts.shape[0] // MAX_TREE_POINTS)]
                d, _ = cKDTree(mpts).query(U[left].reshape(-1, n), k=1, p=np.inf, distance_upper_bound=r,
                                           workers=-1)
                claims[:, lab] |= np.isfinite(d).reshape(left.size, K).any(axis=1)
        # then the others by the recurrence graph: each sample to its nearest samples within r, and to the
        # next of its member; a component that reaches one attractor belongs to it
        R = left.size
        pts = U[left].reshape(R * K, n)
        kk = min(NEIGHBOURS + 1, R * K)
        d, j = cKDTree(pts).query(pts, k=kk, p=np.inf, distance_upper_bound=r, workers=-1)
        src = np.repeat(np.arange(R * K), kk)
        hit = np.isfinite(d.ravel())
        a_, b_ = src[hit], j.ravel()[hit]
        chain = np.arange(R * K).reshape(R, K)
        a_ = np.concatenate([a_, chain[:, :-1].ravel()])
        b_ = np.concatenate([b_, chain[:, 1:].ravel()])
        G = coo_matrix((np.ones(a_.size, dtype=np.int8), (a_, b_)), shape=(R * K, R * K))
        _, comp = connected_components(G, directed=False)
        _, mcomp = np.unique(comp.reshape(R, K)[:, 0], return_inverse=True)
        mcomp = mcomp.ravel()
        ncomp = int(mcomp.max()) + 1
        reach = np.zeros((ncomp, len(attractors)), dtype=bool)  # component x attractor
        for lab in range(len(attractors)):
            reach[mcomp[claims[:, lab]], lab] = True
        n_reach = reach.sum(axis=1)
        owner = np.argmax(reach, axis=1) if reach.shape[1] else np.zeros(ncomp, dtype=np.int64)
        size = np.bincount(mcomp, minlength=ncomp)
        keep = np.ones(R, dtype=bool)
        one = n_reach[mcomp] == 1
        for lab in np.unique(owner[mcomp[one]]):
            sel = one & (owner[mcomp] == lab)
            labels[left[sel]] = int(lab)
            attractors[int(lab)][1].extend(left[sel].tolist())
        keep[one] = False
        if lev == levels - 1:
            new = (n_reach[mcomp] == 0) & (size[mcomp] >= min_members)
            for cidx in np.unique(mcomp[new]):
                sel = mcomp == cidx
                labels[left[sel]] = len(attractors)
                attractors.append([0, left[sel].tolist(), U[left[sel]].reshape(-1, n)])
            keep[new] = False
        left = left[keep]
    labels[left] = UNRESOLVED
    return labels, [(p, np.where(labels == lab)[0], pts * scale) for lab, (p, _, pts) in enumerate(attractors)]


def describe_attractors(problem, S, labels, groups, mx, nonpos, scale=None):
    """:class:`Attractor` records with regime and flags (a representative member each); the classifier compares
    samples with the motion's amplitude, at least 1e-3 of the slice's ``scale`` (an equilibrium's components
    are all but 0: their residual differences are not a motion)."""
    from .classify import classify_samples

    res = []
    n = problem.n_states
    for lab, (p, members, pts) in enumerate(groups):
        if not members.size:
            continue
        if p > 0:
            rep = int(members[0])
        else:  # the member that visits the most distinct states
            spread = [np.unique(np.round(S[i] / (np.nanmax(np.abs(S[i]), axis=0) + 1e-300), 3), axis=0).shape[0]
                      for i in members[:64]]
            rep = int(members[int(np.argmax(spread))])
        amp = mx[rep, :n] if mx is not None else np.nanmax(np.abs(S[rep]), axis=0)
        if scale is not None:
            amp = np.maximum(amp, 1e-3 * np.asarray(scale))
        try:
            regime = classify_samples(S[rep], scale=amp).label
        except ConfigError:
            regime = "unresolved"
        period = p
        if p == 0 and regime.startswith("periodic-"):  # still converging within tol, periodic to the classifier's
            period = int(regime.split("-")[1])
        flags = []
        if mx is not None and hasattr(problem, "liftoff"):
            flags = problem.validity(mx[rep], problem.liftoff(nonpos[rep:rep + 1])[0])
        cloud = pts if p > 0 else S[members[:MAX_CLOUD_MEMBERS]].reshape(-1, n)
        res.append(Attractor(lab, int(period), int(members.size), rep, S[rep].copy(),
                             "non-physical" if flags else regime, flags,
                             mx[rep, :n].copy() if mx is not None else np.nanmax(np.abs(S[rep]), axis=0),
                             int(p), np.array(cloud, dtype=float)))
    return res


def basin_entropy(grid_labels: np.ndarray, box: int = 5) -> dict:
    """Basin entropy S_b and boundary entropy S_bb (module docstring) of a 2-D label grid, with the standard
    errors of their means over the boxes, the box counts and whether S_bb > ln 2."""
    ny, nx = grid_labels.shape
    if box < 2 or box > min(ny, nx):
        raise ConfigError(f"--box: must be in 2..{min(ny, nx)} (the slice's smaller side), got {box}")
    by, bx = ny // box, nx // box
    L = grid_labels[: by * box, : bx * box].reshape(by, box, bx, box).transpose(0, 2, 1, 3).reshape(by * bx, -1)
    ent = np.zeros(L.shape[0])
    for j in np.unique(L):
        p = np.mean(L == j, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ent -= np.where(p > 0, p * np.log(p), 0.0)
    bnd = ent[ent > 1e-12]
    se = (lambda a: float(np.std(a, ddof=1) / math.sqrt(a.size)) if a.size > 1 else math.nan)
    Sbb = float(np.mean(bnd)) if bnd.size else 0.0
    return {"box": box, "boxes": int(ent.size), "boundary_boxes": int(bnd.size),
            "basin_entropy": float(np.mean(ent)), "basin_entropy_se": se(ent),
            "boundary_entropy": Sbb, "boundary_entropy_se": se(bnd),
            "fractal_boundary": bool(Sbb > math.log(2))}


def _wilson(k: int, n: int, z: float = 1.96):
    if n == 0:
        return math.nan, math.nan
    f = k / n
    d = 1 + z * z / n
    c = (f + z * z / (2 * n)) / d
    w = z * math.sqrt(f * (1 - f) / n + z * z / (4 * n * n)) / d
    return c - w, c + w


@dataclass
class BasinSlice:
    """A computed slice: the axes, the label grid (ny, nx), the attractors, the fractions, the entropies, and
    optionally basin stability and the disturbance margin."""

    xaxis: SliceAxis
    yaxis: SliceAxis
    labels: np.ndarray
    attractors: list
    entropy: dict
    kernel: str = ""
    stability: dict | None = None
    margin: dict | None = None
    state_names: tuple = ()
    info: dict = field(default_factory=dict)
    #: the scale (n,) of each state the attractors were found at (:func:`sample_scale`)
    scale: np.ndarray | None = None

    def fractions(self) -> dict:
        N = self.labels.size
        out = {}
        for a in self.attractors:
            f = a.members / N
            out[str(a.label)] = {"fraction": f, "se": math.sqrt(f * (1 - f) / N), "regime": a.regime}
        for lab, name in ((FAILED, "failed"), (UNRESOLVED, "unresolved")):
            k = int(np.sum(self.labels == lab))
            if k:
                f = k / N
                out[name] = {"fraction": f, "se": math.sqrt(f * (1 - f) / N), "regime": name}
        return out

    def summary(self) -> dict:
        s = {"x": {"name": self.xaxis.name, "range": [float(self.xaxis.values[0]), float(self.xaxis.values[-1])],
                   "points": int(self.xaxis.values.size)},
             "y": {"name": self.yaxis.name, "range": [float(self.yaxis.values[0]), float(self.yaxis.values[-1])],
                   "points": int(self.yaxis.values.size)},
             "attractors": [a.as_dict(self.state_names) for a in self.attractors], "fractions": self.fractions(),
             "entropy": self.entropy, "kernel": self.kernel, **self.info}
        if self.stability is not None:
            s["basin_stability"] = self.stability
        if self.margin is not None:
            s["disturbance_margin"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                       for k, v in self.margin.items()}
        return s

    def to_dataset(self):
        import xarray as xr

        K = max((a.samples.shape[0] for a in self.attractors), default=0)
        n = len(self.state_names)
        samp = np.full((len(self.attractors), K, n), np.nan)
        for i, a in enumerate(self.attractors):
            samp[i, : a.samples.shape[0]] = a.samples
        ds = xr.Dataset(
            {"label": (("y", "x"), self.labels.astype(np.int16),
                       {"long_name": "attractor label (-1 failed run, -2 unresolved)"}),
             "attractor_regime": ("attractor", np.array([a.regime for a in self.attractors], dtype=str)),
             "attractor_period": ("attractor", np.array([a.period for a in self.attractors], dtype=np.int16)),
             "attractor_members": ("attractor", np.array([a.members for a in self.attractors], dtype=np.int64)),
             "attractor_samples": (("attractor", "sample", "state"), samp)},
            coords={"x": ("x", self.xaxis.values, {"name": self.xaxis.name}),
                    "y": ("y", self.yaxis.values, {"name": self.yaxis.name}),
                    "state": ("state", list(self.state_names))},
            attrs={"x_name": self.xaxis.name, "y_name": self.yaxis.name, "kernel": self.kernel,
                   "basin_entropy": self.entropy["basin_entropy"],
                   "boundary_entropy": self.entropy["boundary_entropy"]})
        return ds


def analyse(problem, xaxis, yaxis, S, codes, mx, nonpos, *, cell=0.02, tol=1e-5, max_period=8, box=5,
            min_members=3) -> BasinSlice:
    """Attractors, labels, fractions and entropies of a slice whose members' samples S (ny nx, K, n) are given."""
    scale = sample_scale(S, codes)
    labels, groups = find_attractors(S, codes, scale=scale, cell=cell, tol=tol, max_period=max_period,
                                     min_members=min_members)
    atts = describe_attractors(problem, S, labels, groups, mx, nonpos, scale)
    grid = labels.reshape(yaxis.values.size, xaxis.values.size)
    box = min(box, grid.shape[0], grid.shape[1])
    ent = basin_entropy(grid, box) if box >= 2 else {"box": box, "basin_entropy": math.nan,
                                                      "boundary_entropy": math.nan}
    return BasinSlice(xaxis, yaxis, grid, atts, ent, getattr(problem, "kernel", ""),
                      state_names=tuple(problem.state_names), scale=scale)


def basin_slice(problem, xaxis: SliceAxis, yaxis: SliceAxis, *, base=None, base_orbit=None, transient: int = 200,
                record: int = 32, cell: float = 0.02, tol: float = 1e-5, max_period: int = 8, box: int = 5,
                min_members: int = 3) -> BasinSlice:
    """The basins of ``problem`` on the slice (in one process; ``ridechaos basins`` runs big slices chunked into a
    resumable store, :mod:`ridechaos.studies.basins`)."""
    _check_runs(transient, record)
    Y0, S0 = start_states(problem, xaxis, yaxis, base, base_orbit)
    S, codes, mx, nonpos = integrate_members(problem, Y0, S0, transient, record)
    sl = analyse(problem, xaxis, yaxis, S, codes, mx, nonpos, cell=cell, tol=tol, max_period=max_period, box=box,
                 min_members=min_members)
    sl.info = {"transient_periods": transient, "record_periods": record, "cell": cell}
    return sl


def _check_runs(transient, record):
    if transient < 0:
        raise ConfigError(f"--transient: must be >= 0, got {transient}")
    if record < 16:
        raise ConfigError(f"--record: the classifier needs >= 16 recorded periods, got {record}")


def _label_new(sl: BasinSlice, problem, S_new, codes_new, cell, tol, max_period, min_members):
    """Labels of new members against the slice's attractors (at the slice's scale): each attractor's points
    claim the members that reach them; a member that reaches none of them is UNRESOLVED (not one of the
    slice's attractors), a failed run FAILED."""
    known = [(a.recurrence_period, a.points) for a in sl.attractors]
    labels, _ = find_attractors(S_new, codes_new, scale=sl.scale, cell=cell, tol=tol, max_period=max_period,
                                min_members=min_members, known=known)
    ids = np.array([a.label for a in sl.attractors], dtype=np.int64)
    return np.where(labels < 0, labels, np.where(labels < len(known), ids[np.minimum(labels, len(known) - 1)]
                                                 if len(known) else UNRESOLVED, UNRESOLVED))


def basin_stability(sl: BasinSlice, problem, *, samples: int = 1000, seed: int = 0, base=None, base_orbit=None,
                    transient: int = 200, record: int = 32, cell: float = 0.02, tol: float = 1e-5,
                    max_period: int = 8) -> dict:
    """Basin stability of each attractor of ``sl`` (module docstring): ``samples`` uniform random starts in the
    slice's rectangle (seeded), each fraction with its 95 % Wilson interval."""
    if samples < 1:
        raise ConfigError(f"--stability-samples: must be >= 1, got {samples}")
    rng = np.random.default_rng(seed)
    u = rng.uniform(sl.xaxis.values.min(), sl.xaxis.values.max(), samples)
    v = rng.uniform(sl.yaxis.values.min(), sl.yaxis.values.max(), samples)
    Y0, S0 = states_at(problem, sl.xaxis.name, u, sl.yaxis.name, v, base, base_orbit)
    S, codes, _, _ = integrate_members(problem, Y0, S0, transient, record)
    lab = _label_new(sl, problem, S, codes, cell, tol, max_period, 1)
    out = {"samples": samples, "seed": seed, "attractors": {}}
    for a in sl.attractors:
        k = int(np.sum(lab == a.label))
        lo, hi = _wilson(k, samples)
        out["attractors"][str(a.label)] = {"basin_stability": k / samples, "ci95": [lo, hi], "regime": a.regime}
    for code, name in ((FAILED, "failed"), (UNRESOLVED, "unresolved")):
        k = int(np.sum(lab == code))
        if k:
            out["attractors"][name] = {"basin_stability": k / samples, "ci95": list(_wilson(k, samples))}
    return out


def small_orbit(sl: BasinSlice):
    """The periodic attractor of the slice with the smallest amplitude (max |.| of the first state), or None."""
    per = [a for a in sl.attractors if a.period > 0]
    return min(per, key=lambda a: float(a.max_abs[0])) if per else None


def orbit_states(problem, x0: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """States of the orbit through x0 (at phase 0) at the start steps ``steps`` (N,) of its period."""
    uniq, inv = np.unique(steps, return_inverse=True)
    Y, codes, _, _ = problem.advance(np.tile(x0, (uniq.size, 1)), np.zeros(uniq.size), uniq.astype(np.int64))
    if np.any(codes != 0):
        raise ConfigError("the small orbit could not be followed over its period")
    return Y[inv]


def disturbance_margin(sl: BasinSlice, problem, *, direction: str, phases: int = 8, h_max: float = 0.1,
                       heights: int = 16, refine: int = 3, transient: int = 200, record: int = 32,
                       cell: float = 0.02, tol: float = 1e-5, max_period: int = 8) -> dict:
    """The smallest perturbation h in (0, h_max] along ``direction`` of the small orbit's state at each of
    ``phases`` road phases that leaves its basin (module docstring): bracketed on ``heights`` equal steps, then
    ``refine`` bisection rounds.  Returns phases [rad], margins (NaN: none up to h_max), their brackets and the
    label the smallest escaping perturbation reached (NOT_LEFT where none escaped).  Leaving means a failed run
    or another attractor of the slice; unresolved members (counted per phase in ``unresolved_heights``, on the
    first grid of heights) do not count as leaving."""
    names = list(problem.state_names)
    if direction not in names:
        raise ConfigError(f"--direction: expected one of {', '.join(names)}, got {direction!r}")
    if not (h_max > 0 and math.isfinite(h_max)):
        raise ConfigError(f"--margin-max: must be > 0, got {h_max!r}")
    if phases < 1 or heights < 2:
        raise ConfigError("--margin-phases >= 1 and --margin-heights >= 2 are needed")
    small = small_orbit(sl)
    if small is None:
        raise ConfigError("the slice has no periodic attractor whose margin could be measured")
    spp = problem.steps_per_period
    steps = (np.arange(phases) * spp) // phases
    base = orbit_states(problem, small.samples[-1], steps)
    m = names.index(direction)

    def escapes(H, S0, B):
        Y0 = B.copy()
        Y0[:, m] += H
        S, codes, _, _ = integrate_members(problem, Y0, S0, transient, record)
        lab = _label_new(sl, problem, S, codes, cell, tol, max_period, 1)
        # leaving: a failed run or another attractor of the slice; an unresolved member (not converged, or not
        # one of the slice's attractors) is not counted as leaving, but reported
        return (lab == FAILED) | ((lab >= 0) & (lab != small.label)), lab

    hs = np.linspace(0.0, h_max, heights + 1)[1:]
    P_, H_ = np.meshgrid(np.arange(phases), hs, indexing="ij")
    esc, lab = escapes(H_.ravel(), steps[P_.ravel()], base[P_.ravel()])
    esc = esc.reshape(phases, heights)
    lab = lab.reshape(phases, heights)
    lo = np.zeros(phases)
    hi = np.full(phases, np.nan)
    reached = np.full(phases, NOT_LEFT, dtype=np.int64)
    for i in range(phases):
        j = np.argmax(esc[i]) if esc[i].any() else -1
        if j < 0:
            lo[i] = h_max  # stays in the basin up to h_max
        else:
            hi[i] = hs[j]
            lo[i] = hs[j - 1] if j > 0 else 0.0
            reached[i] = lab[i, j]
    live = np.where(np.isfinite(hi))[0]
    for _ in range(refine):
        if not live.size:
            break
        mid = 0.5 * (lo[live] + hi[live])
        e, lb = escapes(mid, steps[live], base[live])
        hi[live] = np.where(e, mid, hi[live])
        lo[live] = np.where(e, lo[live], mid)
        reached[live] = np.where(e, lb, reached[live])
    return {"direction": direction, "phase": 2 * math.pi * steps / spp, "margin": hi, "bracket_low": lo,
            "reached": reached, "small_orbit": small.label, "h_max": h_max,
            "unresolved_heights": (lab == UNRESOLVED).sum(axis=1)}


def _attractor_distance(a_pts, b_pts, scale) -> float:
    """Symmetric distance between two attractors' point sets (normalised by ``scale``, max-norm): the larger of
    the two medians of nearest-point distances."""
    from scipy.spatial import cKDTree

    A, B = a_pts / scale, b_pts / scale
    return max(float(np.median(cKDTree(B).query(A, p=np.inf)[0])), float(np.median(cKDTree(A).query(B, p=np.inf)[0])))


def continue_basins(make_problem, key: str, values, xaxis: SliceAxis, yaxis: SliceAxis, *, base=None,
                    transient: int = 200, record: int = 32, cell: float = 0.02, tol: float = 1e-5,
                    max_period: int = 8, box: int = 5, match: float = 1.0, progress=None) -> dict:
    """Global continuation of the basins (Datseris, Rossi & Wagemakers, Chaos 33 (2023) 073151): the slice at each
    value of the parameter (``make_problem(value)``), each attractor matched to the previous value's nearest one of
    the same kind, periodic or not (:func:`_attractor_distance` below ``match``, in units of the states' scales:
    an orbit moves as the parameter does; greedy, nearest pairs first),
    unmatched ones given new ids.  Returns the values, per matched attractor its basin fraction and regime at
    each value (0 and "" where it does not exist), and the fractions of failed and unresolved points."""
    values = [float(v) for v in values]
    tracks: dict[int, dict] = {}
    prev = None  # (slice, {label: id})
    failed, unresolved = [], []
    for k, v in enumerate(values):
        problem = make_problem(v)
        sl = basin_slice(problem, xaxis, yaxis, base=base, transient=transient, record=record, cell=cell, tol=tol,
                         max_period=max_period, box=box)
        fr = sl.fractions()
        ids = {}
        if prev is not None and sl.attractors and prev[0].attractors:
            scale = np.maximum(sl.scale, prev[0].scale)
            pairs = sorted((_attractor_distance(a.points, b.points, scale), a.label, prev[1][b.label])
                           for a in sl.attractors for b in prev[0].attractors
                           if (a.period > 0) == (b.period > 0))  # a periodic attractor continues a periodic one
            used = set()
            for d, lab, gid in pairs:
                if d < match and lab not in ids and gid not in used:
                    ids[lab] = gid
                    used.add(gid)
        for a in sl.attractors:
            if a.label not in ids:
                ids[a.label] = len(tracks)
                tracks[ids[a.label]] = {"id": ids[a.label], "fraction": [0.0] * len(values),
                                        "regime": [""] * len(values)}
            t = tracks[ids[a.label]]
            t["fraction"][k] = fr[str(a.label)]["fraction"]
            t["regime"][k] = a.regime
        failed.append(fr.get("failed", {}).get("fraction", 0.0))
        unresolved.append(fr.get("unresolved", {}).get("fraction", 0.0))
        if sl.attractors:  # a value without attractors does not break the tracks
            prev = (sl, ids)
        if progress is not None:
            progress(k + 1, len(values))
    return {"param": key, "values": values, "attractors": list(tracks.values()), "failed": failed,
            "unresolved": unresolved, "points_per_slice": int(xaxis.values.size * yaxis.values.size),
            "match": match}
