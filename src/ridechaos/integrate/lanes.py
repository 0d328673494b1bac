"""Ensemble members in SIMD lanes: L members of one system stepped in lockstep by RK4, structure of arrays.

The scalar ensemble kernels (:mod:`ridechaos.analysis.ensemble`) run one member per call of
:func:`ridechaos.integrate.rk.fixed_kernel`; the CPU's vector units stay idle.  Here a *block* of L members
is one array of shape (n, L) per state vector: every arithmetic line of the right-hand side is a loop over
the L lanes, which LLVM turns into vector instructions (AVX2: 4 doubles, AVX-512: 8), and the blocks are
shared among the threads (``prange``).  Each lane has its own step size, parameters, road, start time and step
count; the block runs until its last lane is done, a finished or stopped lane is *frozen* (its state no
longer committed) and flagged, without slowing the others.

What vectorises: no call and no loop in a lane loop, only arithmetic and selects.  ``math.sin`` is a libm call
(numba >= 0.62 links no vector math library), so the lanes use the inline, branch-free
:func:`ridechaos.integrate.vecmath.sincos_reduced` (within 1 ulp).  FMA contraction is allowed
(``fastmath={"contract"}`` only: no other fast-math flag, so NaN and inf are still seen); divisions by
parameters are replaced by precomputed reciprocals (the system's ``pack``).  LLVM vectorised such loops
only from 16 lanes up on this project's machines (docs/performance.md).

A system in lanes is registered next to its scalar form (:func:`register_lanes`) with

* ``forcing(t, sysl, F)``: the explicit time dependence (the road) at the lane times ``t`` (L,) into
  ``F`` (n_forcing, L), evaluated once per distinct stage time (RK4: t + h/2 serves stages 2 and 3, t + h
  serves stage 4 and the next step's stage 1: 2 evaluations a step instead of 4);
* ``rhs(t, y, F, sysl, k)``: dy/dt of every lane, ``y``, ``k`` (n, L);
* ``outputs(t, y, F, sysl, o)``: the derived channels (n_outputs, L);
* ``pack(P) -> Q``: the members' scalar parameter rows (N, k) to lane rows (N, k') (reciprocals appended);

where ``sysl = (system tag, Q (k', L), (road tag, RQ (kr, L)))``.  A road in lanes is registered with
:func:`register_road_lanes`: ``evaluate(t, rl, F)`` writes (z_f, z_r, dz_f/dt, dz_r/dt) into F[0:4].

A delay system (a closed loop with delayed feedback) keeps a *history per lane*, :class:`LaneHistory`: the ring
of its accepted points (t_j, y_j, y'(t_j)) as :mod:`ridechaos.control.history` keeps it for one run, in lane
layout, pushed by the kernel after every step (and the initial point on an empty ring).  It is the fourth
element of ``sysl``; :func:`hist_eval_lanes` reads the delayed state of every lane by the same cubic Hermite
interpolation, in its ``forcing`` (the delayed state is, like the road, a function of the stage time only).

The observers are those of the scalar ensembles, per lane: stroboscopic samples every ``every`` steps,
max |.|, RMS (rectangle rule, as :func:`ridechaos.integrate.observers.record`) and the time <= 0 of the
outputs over a window, the divergence bound and the finiteness check; and for the exponent twins the
rescaling of the pair every ``every`` steps (:func:`ridechaos.analysis.lyapunov._renormalise`).

Accuracy: the lanes round differently from the scalar reference (FMA, reciprocals, the inline sincos), by an
ulp or so per operation; on a regular (non-chaotic) member the difference stays at 1e-12 relative or below
(tests/test_lanes.py), on a chaotic one it grows as chaos does, and only the regime and the exponent band are
comparable.  The scalar kernel stays the reference (``solver.ensemble = "exact"``).  A member's numbers do not
depend on its lane, its block or the thread count: every lane runs the same instructions on its own data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import prange, types
from numba.extending import overload

from .._jit import OVERLOAD_OPTIONS, njit
from .plugins import RoadSpec, SystemSpec, _lookup
from .rk import STATUS_DEGENERATE, STATUS_DIVERGED, STATUS_NONFINITE

__all__ = ["LaneSpec", "LaneHistory", "hist_eval_lanes", "hist_aux_eval_lanes", "history_read", "register_lanes", "register_road_lanes", "lanes_of", "has_road_lanes", "road_lanes_valid", "road_lanes_of", "cpu_info",
           "lane_width", "run_ensemble", "run_pairs", "CONTRACT", "MAX_LANES"]

#: The fast-math flags of the lane code: FMA contraction only.
CONTRACT = {"contract"}
#: Largest lane count accepted.
MAX_LANES = 64
#: Relative distance to a window boundary treated as on it (observers._GRID_EPS).
_GRID_EPS = 1e-9
#: How far (relative, in half steps) a delayed time may lie from its ring's grid and still be read there by the
#: fixed-offset form: a few tens of ulp, the rounding of the times themselves (the register loop's tolerance)
GRID_TOLERANCE = 64 * 2.0**-52

_LANES: dict[str, "LaneSpec"] = {}
_ROAD_LANES: dict[str, object] = {}
_ROAD_VALID: dict[str, object] = {}


@dataclass(frozen=True)
class LaneSpec:
    """A system's lane form (module docstring)."""

    name: str
    n_states: int
    n_forcing: int
    n_outputs: int
    forcing: object
    rhs: object
    outputs: object
    pack: object
    #: reads a delay history (the fourth element of its lane tuple, :class:`LaneHistory`)
    delay: bool = False
    #: channels the history keeps at every point besides the state (a law's own past terms), and the function
    #: ``aux(L, t, y, F, sysl, a)`` that forms them (n_aux, L) at an accepted point (:func:`hist_aux_eval_lanes`)
    n_aux: int = 0
    aux: object = None
    #: whether it reads its history back (False: the ring is only written, as a delay loop whose law reads no
    #: delayed state keeps it, and a driver may give it the shortest ring)
    reads_history: bool = True


def register_lanes(system: SystemSpec, n_states: int, n_forcing: int, forcing, rhs, outputs, pack, *,
                   delay: bool = False, n_aux: int = 0, aux=None, reads_history: bool = True) -> LaneSpec:
    """Register the lane form of ``system`` (module docstring); its lane tuples start with ``system.tag``;
    ``delay``: it keeps a :class:`LaneHistory`; ``n_aux``, ``aux``: the channels its history keeps;
    ``reads_history``: it reads the history back (:class:`LaneSpec`)."""
    if (n_aux > 0) != (aux is not None) or (n_aux > 0 and not delay):
        raise ValueError(f"{system.name}: auxiliary channels need their function and a delay history")
    if n_aux > 0 and not reads_history:
        raise ValueError(f"{system.name}: auxiliary channels are kept to be read back")
    spec = LaneSpec(system.name, n_states, n_forcing, system.n_outputs, forcing, rhs, outputs, pack, delay, n_aux,
                    aux, bool(reads_history))
    _LANES[system.tag.dtype.names[0]] = spec
    return spec


def register_road_lanes(road: RoadSpec, evaluate, valid=None) -> None:
    """Register the lane form of a road kind: ``evaluate(t, rl, F)`` with ``rl = (road.tag, RQ (kr, L))``;
    ``valid(RP, t_end) -> bool`` (optional) says whether the lane form is accurate for packed roads RP (N, kr)
    up to the time t_end [s] (the inline sincos has a largest argument)."""
    _ROAD_LANES[road.tag.dtype.names[0]] = evaluate
    _ROAD_VALID[road.tag.dtype.names[0]] = valid


def road_lanes_valid(road_tag: np.ndarray, RP: np.ndarray, t_end: float) -> bool:
    """True if the road kind has a lane form, accurate for these packed roads up to ``t_end`` [s]."""
    name = road_tag.dtype.names[0]
    if name not in _ROAD_LANES:
        return False
    valid = _ROAD_VALID.get(name)
    return True if valid is None else bool(valid(np.asarray(RP), float(t_end)))


def lanes_of(system_tag: np.ndarray) -> LaneSpec | None:
    """The lane form of the system with this tag, or None."""
    return _LANES.get(system_tag.dtype.names[0])


def has_road_lanes(road_tag: np.ndarray) -> bool:
    return road_tag.dtype.names[0] in _ROAD_LANES


def forcing_lanes_of(L, sysl, t, F):
    raise NotImplementedError("compiled code only")


def rhs_lanes_of(L, sysl, t, y, F, k):
    raise NotImplementedError("compiled code only")


def outputs_lanes_of(L, sysl, t, y, F, o):
    raise NotImplementedError("compiled code only")


def aux_lanes_of(L, sysl, t, y, F, a):
    raise NotImplementedError("compiled code only")


def road_lanes_of(L, rl, t, F):
    """The road ``rl`` at the lane times ``t`` into F[0:4] (compiled code only)."""
    raise NotImplementedError("compiled code only")


@overload(forcing_lanes_of, **OVERLOAD_OPTIONS)
def _forcing_lanes_of(L, sysl, t, F):
    fn = _lookup(_LANES, sysl, "lane form of a system").forcing

    def impl(L, sysl, t, F):
        fn(L, t, sysl, F)

    return impl


@overload(rhs_lanes_of, **OVERLOAD_OPTIONS)
def _rhs_lanes_of(L, sysl, t, y, F, k):
    fn = _lookup(_LANES, sysl, "lane form of a system").rhs

    def impl(L, sysl, t, y, F, k):
        fn(L, t, y, F, sysl, k)

    return impl


@overload(outputs_lanes_of, **OVERLOAD_OPTIONS)
def _outputs_lanes_of(L, sysl, t, y, F, o):
    fn = _lookup(_LANES, sysl, "lane form of a system").outputs

    def impl(L, sysl, t, y, F, o):
        fn(L, t, y, F, sysl, o)

    return impl


@overload(aux_lanes_of, **OVERLOAD_OPTIONS)
def _aux_lanes_of(L, sysl, t, y, F, a):
    fn = _lookup(_LANES, sysl, "lane form of a system").aux
    if fn is None:
        def impl(L, sysl, t, y, F, a):
            pass
        return impl

    def impl(L, sysl, t, y, F, a):
        fn(L, t, y, F, sysl, a)

    return impl


@overload(road_lanes_of, **OVERLOAD_OPTIONS)
def _road_lanes_of(L, rl, t, F):
    fn = _lookup(_ROAD_LANES, rl, "lane form of a road")

    def impl(L, rl, t, F):
        fn(L, t, rl, F)

    return impl


def lane_count(ltag):
    """The lane count of a lane tag, a compile-time constant (compiled code only; :func:`lane_tag`)."""
    raise NotImplementedError("compiled code only")


def _tag_name(ltag) -> str | None:
    """The field name of a lane tag's record type (``lanes<L>`` or ``lanes<L>d``), or None for another type."""
    if not (isinstance(ltag, types.Array) and isinstance(ltag.dtype, types.Record)):
        return None
    return next(iter(ltag.dtype.fields))


@overload(lane_count, **OVERLOAD_OPTIONS)
def _lane_count(ltag):
    name = _tag_name(ltag)
    if name is None:
        return None
    L = int(name[len("lanes"):].rstrip("d"))

    def impl(ltag):
        return L

    return impl


def lane_delay(ltag):
    """True if the lane tag is a delay system's (compiled code only; :func:`lane_tag`)."""
    raise NotImplementedError("compiled code only")


@overload(lane_delay, **OVERLOAD_OPTIONS)
def _lane_delay(ltag):
    name = _tag_name(ltag)
    if name is None:
        return None
    delay = name.endswith("d")

    def impl(ltag):
        return delay

    return impl


@lru_cache(maxsize=None)
def lane_tag(L: int, delay: bool = False) -> np.ndarray:
    """The tag that makes L a constant of the compiled kernel: its lane loops have a known trip count and
    vectorise (the kernel is compiled once per lane count); ``delay``: the kernel keeps a history (a constant
    too, so that a system without delay compiles none of it)."""
    return np.zeros(0, dtype=np.dtype([(f"lanes{int(L)}{'d' if delay else ''}", np.uint8)]))


# --- the kernels ---------------------------------------------------------------------------------
# L is a compile-time constant in every lane loop (lane_count of the kernel's lane tag, the helpers inlined),
# and the block's working arrays are allocated in the kernel with L columns: LLVM then knows the trip counts
# and the row strides, and vectorises.


@njit(inline="always", fastmath=CONTRACT)
def _times(L, T0, H, step, t, tm, t1):
    """Stage times of step ``step`` as the scalar kernel forms them: t0 + i h, t + h/2, t0 + (i + 1) h.  The
    kernels pass the lane count as the run-time value ``Lr`` to this and the other per-lane bookkeeping loops
    (:func:`_zero`, :func:`_verdict`, the active flags, the window test) for the reason :func:`_rk4_lanes`
    gives: with the constant, LLVM unrolls them into scalar code (32 lanes x a few operations per step on
    AVX-512)."""
    for l in range(L):
        t[l] = T0[l] + step * H[l]
        tm[l] = t[l] + 0.5 * H[l]
        t1[l] = T0[l] + (step + 1) * H[l]


@njit(inline="always", fastmath=CONTRACT)
def _rk4_lanes(L, Lr, sysl, tm, t1, H, b, y, k1, k2, k3, k4, yt, fm, f1, act, nbound, total, big):
    """One RK4 step of every lane from y (k1 = f(t, y) given).  The stage sums and the update are those of
    :func:`ridechaos.integrate.rk.fixed_kernel` (weights h a_ij, h b_j, in its order).  The new state is
    committed to y in the active lanes (``act`` != 0; a lane that stops on this step keeps its stopping state,
    as the scalar kernel does; a frozen lane keeps its state), and per lane its components' sum is added to
    ``total`` and the largest |.| of its first ``nbound`` components to ``big`` (the caller's checks).

    The element-wise loops run to ``Lr``, the lane count as a value the compiler cannot see (it equals L): with
    the constant L, LLVM unrolled them fully before its loop vectorizer ran, and its straight-line vectorizer
    cannot prove that the arrays do not overlap, so they stayed scalar (a third of W3's time, sampled with
    perf); with an unknown count the loop vectorizer takes them, behind run-time overlap checks, which the
    kernel's own arrays pass.  The update is split so that each loop needs few checks (LLVM gives up beyond 8
    pairs): the committed state (the new one in an active lane, the old one otherwise) into yt, the checks'
    sums from it, then the copy to y; a conditional store of the new state would become a masked store
    (``_store_max``)."""
    n = y.shape[0]
    for m in range(n):
        for l in range(Lr):
            yt[m, l] = y[m, l] + (H[l] * 0.5) * k1[m, l]
    rhs_lanes_of(L, sysl, tm, yt, fm, k2)
    for m in range(n):
        for l in range(Lr):
            yt[m, l] = y[m, l] + (H[l] * 0.5) * k2[m, l]
    rhs_lanes_of(L, sysl, tm, yt, fm, k3)
    for m in range(n):
        for l in range(Lr):
            yt[m, l] = y[m, l] + H[l] * k3[m, l]
    rhs_lanes_of(L, sysl, t1, yt, f1, k4)
    b0, b1, b2, b3 = b[0], b[1], b[2], b[3]
    for m in range(n):  # the committed state into yt (free now)
        for l in range(Lr):
            v = y[m, l] + (H[l] * b0) * k1[m, l]
            v += (H[l] * b1) * k2[m, l]
            v += (H[l] * b2) * k3[m, l]
            v += (H[l] * b3) * k4[m, l]
            yt[m, l] = v if act[l] != 0.0 else y[m, l]
    for m in range(n):  # the checks' sums (an inactive lane's are not read), in the components' order
        if m < nbound:
            for l in range(Lr):
                v = yt[m, l]
                total[l] += v
                big[l] = _store_max(big[l], abs(v))
        else:
            for l in range(Lr):
                total[l] += yt[m, l]
    for m in range(n):
        for l in range(Lr):
            y[m, l] = yt[m, l]


@njit(inline="always", fastmath=CONTRACT)
def _store_max(b, a):
    """max(b, a) for a, b >= 0 or NaN (as max: a NaN a is ignored), to be stored where b was loaded: + 0.0 (exact
    here) keeps LLVM from turning the store into a masked one (the case b kept would store the loaded value;
    vmaskmovpd stores are microcoded on AMD Zen: 9 % of W3's time, sampled)."""
    return max(b, a) + 0.0


@njit(inline="always", fastmath=CONTRACT)
def _zero(L, total, big):
    for l in range(L):
        total[l] = 0.0
        big[l] = 0.0


@njit(inline="always", fastmath=CONTRACT)
def _verdict(L, total, big, bound, act, code, ok):
    """Per lane, after a step: a non-finite new state (its sum, as the scalar kernel tests it) or one beyond the
    divergence bound stops an active lane with its code.  ``ok``: the lanes that stepped and go on."""
    for l in range(L):
        live = act[l] != 0.0
        fin = math.isfinite(total[l])
        c = code[l]
        c = STATUS_NONFINITE if (live and not fin) else c
        c = STATUS_DIVERGED if (live and fin and big[l] > bound) else c
        code[l] = c
        ok[l] = 1.0 if (live and c == 0) else 0.0


@njit(inline="always")
def _load(L, src, blk, dst):
    """dst (rows, L) = the block's slice of src (nblocks, rows, L)."""
    for j in range(dst.shape[0]):
        for l in range(L):
            dst[j, l] = src[blk, j, l]


@njit(inline="always")
def _push(L, hist, t, y, d):
    """Append the point (t, y, d = y'(t)) of every lane to the block's history ring (hist_push's layout)."""
    HT, HY, HD, cnt = hist[0], hist[1], hist[2], hist[3]
    c = cnt[0]
    i = c & (HT.shape[0] - 1)  # the ring's length is a power of two
    Lr = HT.shape[1]  # == L, as a run-time count: the loops vectorise (a literal L unrolls them to scalar copies)
    for l in range(Lr):
        HT[i, l] = t[l]
    for m in range(HY.shape[1]):
        for l in range(Lr):
            HY[i, m, l] = y[m, l]
        for l in range(Lr):
            HD[i, m, l] = d[m, l]
    if c == 0:
        T0h = hist[4]
        for l in range(L):
            T0h[l] = t[l]
    cnt[0] = c + 1


@njit(inline="always")
def _copy_ring(L, t, y, d, t2, y2, d2):
    """The ring (t, y, d) into (t2, y2, d2)."""
    for i in range(t.shape[0]):
        for l in range(L):
            t2[i, l] = t[i, l]
        for m in range(y.shape[1]):
            for l in range(L):
                y2[i, m, l] = y[i, m, l]
                d2[i, m, l] = d[i, m, l]


@njit(inline="always", fastmath=CONTRACT)
def _hermite_weights(th, dt):
    """The cubic Hermite weights of y_j, y'_j, y_j+1, y'_j+1 at theta on a step of dt [s] (history._hermite)."""
    u = 1.0 - th
    return (1.0 + 2.0 * th) * u * u, th * u * u * dt, th * th * (3.0 - 2.0 * th), th * th * (th - 1.0) * dt


@njit(inline="always", fastmath=CONTRACT)
def _grid_read_lanes(L, hist, t, tau, F, row0, nd):
    """The fixed-offset read of :func:`hist_eval_lanes`: True (and F filled) when every lane's delayed time
    s = t - tau lies, within :data:`GRID_TOLERANCE` of its own rounding, on the same half step k / 2 of its
    uniform ring counted from its first point (so every lane reads the same stored step) and that step is
    kept: at a whole step the stored point y_j, at a half step the cubic Hermite interpolant at theta = 1/2,

        y(t_j + h/2) = (y_j + y_j+1) / 2 + h/8 (y'_j - y'_j+1),

    loads and a pure expression without a division (the register loop's read, lane by lane).  False: the
    general read decides (a delay off the grid, lanes on different steps, before the first point, outside the
    kept points)."""
    HT, HY, HD, cnt, T0h, invh = hist[0], hist[1], hist[2], hist[3], hist[4], hist[5]
    nbuf = HT.shape[0]
    mask = nbuf - 1
    c = cnt[0]
    k0 = math.floor(2.0 * (t[0] - tau[0] - T0h[0]) * invh[0] + 0.5)
    off = 0
    for l in range(L):
        s = t[l] - tau[l]
        x2 = 2.0 * (s - T0h[l]) * invh[l]
        off |= 1 if (abs(x2 - k0) > 2.0 * GRID_TOLERANCE * (1.0 + abs(x2)) or s < T0h[l]) else 0
    if off != 0 or k0 < 0.0 or c == 0:
        return False
    k = int(k0)
    j = k >> 1
    if j < c - nbuf:  # the step's first point is no longer kept
        return False
    if k & 1 == 0:
        if j >= c:
            return False
        i = j & mask
        for l in range(L):
            for m in range(nd):
                F[row0 + m, l] = HY[i, m, l]
        return True
    if j + 1 >= c:
        return False
    i0 = j & mask
    i1 = (j + 1) & mask
    for l in range(L):
        h8 = 0.125 * (HT[i1, l] - HT[i0, l])
        for m in range(nd):
            F[row0 + m, l] = (HY[i0, m, l] + HY[i1, m, l]) * 0.5 + h8 * (HD[i0, m, l] - HD[i1, m, l])
    return True


@njit(inline="always", fastmath=CONTRACT)
def hist_eval_lanes(L, hist, t, tau, F, row0, nd):
    """The delayed states y_m(t - tau), m < nd, of every lane into F[row0 + m]: the cubic Hermite interpolant on
    the stored step holding t - tau, the constant history before the first point, the first point while it is
    the only one (:func:`ridechaos.control.history.hist_eval` lane by lane, steps of uniform length).
    ``t``, ``tau`` (L,) [s]; ``nd`` a compile-time constant (the states loop is unrolled inside the lane loop,
    which then vectorises).  The lanes of a block step in lockstep, so with tau a whole number of steps (the
    usual tau = T) they all read the same stored step: the ring is then read with one index, a vector load per
    state, and otherwise lane by lane.  On the ring's grid (tau a whole number of steps within rounding, the
    lanes stepping on it) the read is :func:`_grid_read_lanes`: no step search, no division."""
    if _grid_read_lanes(L, hist, t, tau, F, row0, nd):
        return
    HT, HY, HD, cnt, T0h, invh, hc, jf = hist[0], hist[1], hist[2], hist[3], hist[4], hist[5], hist[6], hist[7]
    nbuf = HT.shape[0]
    mask = nbuf - 1
    c = cnt[0]
    first = float(max(0, c - nbuf))
    last = float(max(c - 2, max(0, c - nbuf)))
    # + 1e-6: a stage on the time grid (t - tau a whole number of steps, up to rounding) reads the step it starts
    # (theta ~ 0) in every lane, not the one before it (theta ~ 1) in some: the interpolant is C1, so both give
    # the same value to rounding, and the whole block reads one step
    j0 = min(max(math.floor((t[0] - tau[0] - T0h[0]) * invh[0] + 1e-6), first), last)
    odd = 1 if c < 2 else 0
    for l in range(L):  # the step index in floating point (AVX2 converts no vector to 64-bit integers)
        s = t[l] - tau[l]
        j = min(max(math.floor((s - T0h[l]) * invh[l] + 1e-6), first), last)
        jf[l] = j
        odd |= 1 if (j != j0 or s < T0h[l]) else 0
    if odd == 0:  # one stored step for the whole block
        i0 = int(j0) & mask
        i1 = (int(j0) + 1) & mask
        for l in range(L):
            dt = HT[i1, l] - HT[i0, l]
            a0, a1, a2, a3 = _hermite_weights((t[l] - tau[l] - HT[i0, l]) / dt, dt)
            for m in range(nd):
                F[row0 + m, l] = a0 * HY[i0, m, l] + a1 * HD[i0, m, l] + a2 * HY[i1, m, l] + a3 * HD[i1, m, l]
        return
    for l in range(L):  # lane by lane: the first points, the constant history, or lanes on different steps
        s = t[l] - tau[l]
        j = int(jf[l])
        i0 = j & mask
        i1 = (j + 1) & mask
        dt = HT[i1, l] - HT[i0, l]
        a0, a1, a2, a3 = _hermite_weights((s - HT[i0, l]) / dt if c >= 2 else 0.0, dt)
        before = c == 0 or s < T0h[l]
        for m in range(nd):
            v = a0 * HY[i0, m, l] + a1 * HD[i0, m, l] + a2 * HY[i1, m, l] + a3 * HD[i1, m, l]
            F[row0 + m, l] = hc[m, l] if before else (HY[0, m, l] if c == 1 else v)


@njit(inline="always", fastmath=CONTRACT)
def hist_aux_eval_lanes(L, hist, t, tau, F, row0, na):
    """The history's auxiliary channels m < na at t - tau of every lane into F[row0 + m]: linear between the
    stored points, 0 before the first point and while fewer than two are stored
    (:func:`ridechaos.control.history.hist_aux_eval` lane by lane: the same step index and weight; the
    interpolation a_0 + theta (a_1 - a_0) may be one FMA here, so the same values to an ulp)."""
    HT, cnt, T0h, invh, HA = hist[0], hist[3], hist[4], hist[5], hist[8]
    nbuf = HT.shape[0]
    mask = nbuf - 1
    c = cnt[0]
    if c < 2:
        for m in range(na):
            for l in range(L):
                F[row0 + m, l] = 0.0
        return
    first = max(0, c - nbuf)
    last = c - 1
    for l in range(L):
        s = t[l] - tau[l]
        before = s < T0h[l]
        j = min(max(int(max(s - T0h[l], 0.0) * invh[l]), first), last - 1)
        i0 = j & mask
        i1 = (j + 1) & mask
        th = (s - HT[i0, l]) / (HT[i1, l] - HT[i0, l])
        for m in range(na):
            a0 = HA[i0, m, l]
            F[row0 + m, l] = 0.0 if before else a0 + th * (HA[i1, m, l] - a0)


@njit(parallel=True, fastmath=CONTRACT)
def _ensemble_lanes(ltag, stag, QB, rtag, RQB, b, Y, HB, T0B, NB, every, n_strobe, win_lo, W0B, W1B, bound, nbound,
                    n_forcing, HT, HY, HD, HCNT, HT0, HINV, HC, HA, STROBE, SMAX, SSQ, NONPOS, WTIME, CODES):
    L = lane_count(ltag)
    Lr = Y.shape[2]  # = L, a value the compiler cannot see (_rk4_lanes)
    nblocks = Y.shape[0]
    n = Y.shape[1]
    nm = SMAX.shape[1] - n
    delay = lane_delay(ltag)
    for blk in prange(nblocks):
        Q = np.empty((QB.shape[1], L))
        R = np.empty((RQB.shape[1], L))
        _load(L, QB, blk, Q)
        _load(L, RQB, blk, R)
        # the block's history, copied into the kernel's own arrays (which LLVM knows alias nothing, so that the
        # ring's reads vectorise) and back at the end, and the read's scratch (each lane's step index)
        nbuf = HT.shape[1]
        na = HA.shape[2]
        hist = (np.empty((nbuf, L)), np.empty((nbuf, n, L)), np.empty((nbuf, n, L)), HCNT[blk].copy(),
                HT0[blk].copy(), HINV[blk].copy(), HC[blk].copy(), np.empty(L), HA[blk].copy())
        if delay:
            _copy_ring(L, HT[blk], HY[blk], HD[blk], hist[0], hist[1], hist[2])
        aux = np.empty((na, L))
        sysl = (stag, Q, (rtag, R), hist)
        y = np.empty((n, L))
        _load(L, Y, blk, y)
        k1, k2, k3, k4, yt = (np.empty((n, L)), np.empty((n, L)), np.empty((n, L)), np.empty((n, L)),
                              np.empty((n, L)))
        fm, f1 = np.empty((n_forcing, L)), np.empty((n_forcing, L))
        o = np.empty((nm, L))
        y0 = np.empty((n, L))
        smax, ssq, nonpos = np.zeros((n + nm, L)), np.zeros((n + nm, L)), np.zeros((nm, L))
        H, T0, W0, W1 = HB[blk].copy(), T0B[blk].copy(), W0B[blk].copy(), W1B[blk].copy()
        t, tm, t1, act, ok, w, wtime = (np.empty(L), np.empty(L), np.empty(L), np.empty(L), np.empty(L),
                                        np.empty(L), np.zeros(L))
        code = np.zeros(L, dtype=np.int64)
        ns = NB[blk]
        last = 0
        for l in range(L):
            t[l] = T0[l]
            act[l] = 1.0 if ns[l] > 0 else 0.0
            last = max(last, ns[l])
        forcing_lanes_of(L, sysl, t, f1)
        rhs_lanes_of(L, sysl, t, y, f1, k1)
        if delay and hist[3][0] == 0:  # the initial point (history_start)
            _push(L, hist, t, y, k1)
        for step in range(last):
            _times(Lr, T0, H, step, t, tm, t1)
            forcing_lanes_of(L, sysl, tm, fm)
            forcing_lanes_of(L, sysl, t1, f1)
            if step == 0 and n_strobe > 0:  # the initial state, kept below if the first step succeeds
                for m in range(n):
                    for l in range(L):
                        y0[m, l] = y[m, l]
            _zero(Lr, tm, w)
            _rk4_lanes(L, Lr, sysl, tm, t1, H, b, y, k1, k2, k3, k4, yt, fm, f1, act, nbound, tm, w)
            _verdict(Lr, tm, w, bound, act, code, ok)
            if step == 0 and n_strobe > 0:  # the first sample, as the scalar recorder takes it: after a good step
                for m in range(n):
                    for l in range(L):
                        STROBE[blk, 0, m, l] = y0[m, l] if ok[l] != 0.0 else STROBE[blk, 0, m, l]
            for l in range(Lr):
                act[l] = ok[l]
            rhs_lanes_of(L, sysl, t1, y, f1, k1)
            if delay:  # the accepted point and its derivative (the next step's first stage), as DELAY pushes it
                if na > 0:  # its auxiliary channels into the point's slot (the delay observer's outputs)
                    aux_lanes_of(L, sysl, t1, y, f1, aux)
                    ia = hist[3][0] & (nbuf - 1)
                    for m in range(na):
                        for l in range(Lr):
                            hist[8][ia, m, l] = aux[m, l]
                _push(L, hist, t1, y, k1)
            if every > 0 and (step + 1) % every == 0 and (step + 1) // every < n_strobe:
                s = (step + 1) // every
                for m in range(n):
                    for l in range(L):
                        STROBE[blk, s, m, l] = y[m, l] if ok[l] != 0.0 else STROBE[blk, s, m, l]
            if step + 1 >= win_lo:
                for l in range(Lr):
                    inwin = ok[l] != 0.0 and W0[l] + _GRID_EPS * H[l] < t1[l] and t1[l] <= W1[l] + _GRID_EPS * H[l]
                    w[l] = H[l] if inwin else 0.0
                    wtime[l] += w[l]
                for m in range(n):
                    for l in range(Lr):
                        a = abs(y[m, l])
                        smax[m, l] = _store_max(smax[m, l], a if w[l] > 0.0 else 0.0)
                        ssq[m, l] += (w[l] * y[m, l]) * y[m, l] if w[l] > 0.0 else 0.0
                if nm > 0:
                    outputs_lanes_of(L, sysl, t1, y, f1, o)
                    for m in range(nm):
                        for l in range(Lr):
                            v = o[m, l]
                            a = abs(v)
                            smax[n + m, l] = _store_max(smax[n + m, l], a if w[l] > 0.0 else 0.0)
                            ssq[n + m, l] += (w[l] * v) * v if w[l] > 0.0 else 0.0
                            nonpos[m, l] += w[l] if (w[l] > 0.0 and v <= 0.0) else 0.0
            for l in range(Lr):
                act[l] = act[l] if step + 1 < ns[l] else 0.0
        if delay:
            _copy_ring(L, hist[0], hist[1], hist[2], HT[blk], HY[blk], HD[blk])
            HA[blk] = hist[8]
            HCNT[blk, 0] = hist[3][0]
            for l in range(L):
                HT0[blk, l] = hist[4][l]
        for l in range(L):
            CODES[blk, l] = code[l]
            WTIME[blk, l] = wtime[l]
            for m in range(n):
                Y[blk, m, l] = y[m, l]
            for m in range(n + nm):
                SMAX[blk, m, l] = smax[m, l]
                SSQ[blk, m, l] = ssq[m, l]
            for m in range(nm):
                NONPOS[blk, m, l] = nonpos[m, l]


@njit(fastmath=CONTRACT)
def _history_read(ltag, T, TAU, HT, HY, HD, HCNT, HT0, HINV, HC, HA, OUT):
    L = lane_count(ltag)
    for blk in range(T.shape[0]):
        hist = (HT[blk].copy(), HY[blk].copy(), HD[blk].copy(), HCNT[blk].copy(), HT0[blk].copy(), HINV[blk].copy(),
                HC[blk].copy(), np.empty(L), HA[blk].copy())
        F = np.empty((8, L))
        hist_eval_lanes(L, hist, T[blk].copy(), TAU[blk].copy(), F, 0, 8)
        for m in range(8):
            for l in range(L):
                OUT[blk, m, l] = F[m, l]


def history_read(history: "LaneHistory", t, tau, N: int) -> np.ndarray:
    """The first 8 states (the car's) of N members' lane history at t - tau, t, tau (N,) [s], by the read the
    lane kernels make (:func:`hist_eval_lanes`, block by block): what a law reads at its stage time t, to the
    bit (a switch-on's offsets)."""
    L = history.t.shape[2]
    nb = history.t.shape[0]
    OUT = np.zeros((nb, 8, L))
    _history_read(lane_tag(L, True), _to_blocks(np.broadcast_to(np.asarray(t, dtype=float), (N,)), L),
                  _to_blocks(np.broadcast_to(np.asarray(tau, dtype=float), (N,)), L), history.t, history.y,
                  history.dy, history.count, history.t0, history.invh, history.hconst, history.aux, OUT)
    return _from_blocks(OUT, N)


@njit(parallel=True, fastmath=CONTRACT)
def _pairs_lanes(ltag, stag, QB, rtag, RQB, b, Y, Y2, HB, T0B, NB, every, cap, sep, bound, n_forcing, LOGS, COUNT,
                 CODES):
    L = lane_count(ltag)
    Lr = Y.shape[2]  # = L, a value the compiler cannot see (_rk4_lanes)
    nblocks = Y.shape[0]
    n = Y.shape[1]
    for blk in prange(nblocks):
        Q = np.empty((QB.shape[1], L))
        R = np.empty((RQB.shape[1], L))
        _load(L, QB, blk, Q)
        _load(L, RQB, blk, R)
        sysl = (stag, Q, (rtag, R))
        y = np.empty((n, L))
        z = np.empty((n, L))
        _load(L, Y, blk, y)
        _load(L, Y2, blk, z)
        k1, k2, k3, k4, yt = (np.empty((n, L)), np.empty((n, L)), np.empty((n, L)), np.empty((n, L)),
                              np.empty((n, L)))
        j1, j2, j3, j4, zt = (np.empty((n, L)), np.empty((n, L)), np.empty((n, L)), np.empty((n, L)),
                              np.empty((n, L)))
        fm, f1 = np.empty((n_forcing, L)), np.empty((n_forcing, L))
        H, T0 = HB[blk].copy(), T0B[blk].copy()
        t, tm, t1, act, ok = np.empty(L), np.empty(L), np.empty(L), np.empty(L), np.empty(L)
        code = np.zeros(L, dtype=np.int64)
        count = np.zeros(L, dtype=np.int64)
        ns = NB[blk]
        last = 0
        for l in range(L):
            t[l] = T0[l]
            act[l] = 1.0 if ns[l] > 0 else 0.0
            last = max(last, ns[l])
        forcing_lanes_of(L, sysl, t, f1)
        rhs_lanes_of(L, sysl, t, y, f1, k1)
        rhs_lanes_of(L, sysl, t, z, f1, j1)
        for step in range(last):
            _times(Lr, T0, H, step, t, tm, t1)
            forcing_lanes_of(L, sysl, tm, fm)
            forcing_lanes_of(L, sysl, t1, f1)
            _zero(Lr, tm, t)
            _rk4_lanes(L, Lr, sysl, tm, t1, H, b, y, k1, k2, k3, k4, yt, fm, f1, act, n, tm, t)
            _rk4_lanes(L, Lr, sysl, tm, t1, H, b, z, j1, j2, j3, j4, zt, fm, f1, act, 0, tm, t)  # the bound: y only
            _verdict(Lr, tm, t, bound, act, code, ok)
            for l in range(Lr):
                act[l] = ok[l]
            if (step + 1) % every == 0:
                for l in range(L):  # the pair's rescaling (lyapunov._renormalise, MODE_PAIR)
                    if act[l] != 0.0 and count[l] < cap:
                        d = 0.0
                        for m in range(n):
                            d += (z[m, l] - y[m, l]) ** 2
                        d = math.sqrt(d)
                        if d == 0.0:
                            code[l] = STATUS_DEGENERATE
                            act[l] = 0.0
                        else:
                            LOGS[blk, count[l], l] = math.log(d / sep)
                            s = sep / d
                            for m in range(n):
                                z[m, l] = y[m, l] + s * (z[m, l] - y[m, l])
                            count[l] += 1
            rhs_lanes_of(L, sysl, t1, y, f1, k1)
            rhs_lanes_of(L, sysl, t1, z, f1, j1)
            for l in range(Lr):
                act[l] = act[l] if step + 1 < ns[l] else 0.0
        for l in range(L):
            CODES[blk, l] = code[l]
            COUNT[blk, l] = count[l]


# --- dispatch and drivers -------------------------------------------------------------------------


@lru_cache(maxsize=1)
def cpu_info() -> dict[str, str]:
    """The instruction set the kernels are compiled for: numba's target (the host, or ``NUMBA_CPU_NAME`` /
    ``NUMBA_CPU_FEATURES``), as ``{"cpu": name, "isa": "avx512" | "avx2" | "generic", "fma": "yes" | "no"}``."""
    import llvmlite.binding as llvm
    from numba.core import config

    name = config.CPU_NAME or llvm.get_host_cpu_name()
    if config.CPU_FEATURES is not None:
        feats = {f[1:] for f in config.CPU_FEATURES.split(",") if f.startswith("+")}
    elif config.CPU_NAME in ("generic", "x86-64"):
        feats = set()
    else:
        feats = {k for k, v in llvm.get_host_cpu_features().items() if v}
    isa = "avx512" if "avx512f" in feats else ("avx2" if "avx2" in feats else "generic")
    return {"cpu": name, "isa": isa, "fma": "yes" if "fma" in feats else "no"}


#: Lanes per block by instruction set: four vector registers' worth of doubles (LLVM vectorised the lane
#: loops from 16 lanes up on AVX2; docs/performance.md).
LANES_BY_ISA = {"avx512": 32, "avx2": 16, "generic": 8}


def lane_width(lanes: int | None = None) -> int:
    """Lanes per block: ``lanes`` if given (tests force the narrower widths), else the environment's
    ``RIDECHAOS_LANES``, else :data:`LANES_BY_ISA` of :func:`cpu_info`."""
    import os

    if lanes is None:
        env = os.environ.get("RIDECHAOS_LANES", "").strip()
        lanes = int(env) if env else LANES_BY_ISA[cpu_info()["isa"]]
    if not 1 <= int(lanes) <= MAX_LANES:
        raise ValueError(f"lanes: must be in 1..{MAX_LANES}, got {lanes}")
    return int(lanes)


def provenance(lanes: int) -> str:
    """One line for an output's provenance: the kernel, lanes and instruction set."""
    c = cpu_info()
    return f"lanes={lanes} isa={c['isa']} fma={c['fma']} cpu={c['cpu']}"


def _to_blocks(x: np.ndarray, L: int, fill=None) -> np.ndarray:
    """Rows (N, ...) to lane blocks (ceil(N / L), ..., L), C-contiguous and writable; padded with the last row
    (or ``fill``).  Always writable: numba types a read-only array apart, so a broadcast passed through (N a
    multiple of L, no padding to copy it) would compile every kernel a second time (22 s for the ensemble)."""
    x = np.asarray(x)
    N = x.shape[0]
    nb = -(-N // L)
    pad = nb * L - N
    if pad:
        extra = np.repeat(x[-1:], pad, axis=0) if fill is None else np.full((pad,) + x.shape[1:], fill, x.dtype)
        x = np.concatenate([x, extra])
    x = np.ascontiguousarray(np.moveaxis(x.reshape((nb, L) + x.shape[1:]), 1, -1))
    return x if x.flags.writeable else x.copy()


def _from_blocks(xb: np.ndarray, N: int) -> np.ndarray:
    """Lane blocks (nb, ..., L) back to rows (N, ...)."""
    x = np.moveaxis(xb, -1, 1)
    return np.ascontiguousarray(x.reshape((-1,) + x.shape[2:])[:N])


@dataclass
class LaneHistory:
    """The delay histories of N members in lane blocks of L, kept between kernel calls (module docstring):
    the ring of times ``t`` (nb, nbuf, L) [s], states ``y`` and derivatives ``dy`` (nb, nbuf, n, L), the
    points stored per block ``count`` (nb, 1), each lane's first time ``t0`` (nb, L) [s] and reciprocal step
    ``invh`` (nb, L) [1/s], and the constant history before the first point ``hconst`` (nb, n, L)."""

    t: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    count: np.ndarray
    t0: np.ndarray
    invh: np.ndarray
    hconst: np.ndarray
    aux: np.ndarray

    @classmethod
    def empty(cls, H: np.ndarray, n: int, nbuf: int, lanes: int, hconst: np.ndarray | None = None,
              n_aux: int = 0) -> "LaneHistory":
        """An empty history for members with steps H (N,) [s], n states, a ring of ``nbuf`` points (a power of
        two, :func:`ridechaos.control.history.make_history`) and the constant history ``hconst`` (N, n;
        default 0); ``nbuf = 0``: none (a system without delay); ``n_aux`` auxiliary channels per point
        (``aux`` (nb, nbuf, n_aux, L), 0 until written, as the scalar history's)."""
        if nbuf and nbuf & (nbuf - 1):
            raise ValueError(f"the history ring must hold a power of two points, not {nbuf}")
        H = np.asarray(H, dtype=float)
        N = H.shape[0]
        nb = -(-N // lanes)
        hc = np.zeros((N, n)) if hconst is None else np.asarray(hconst, dtype=float)
        return cls(np.zeros((nb, nbuf, lanes)), np.zeros((nb, nbuf, n, lanes)), np.zeros((nb, nbuf, n, lanes)),
                   np.zeros((nb, 1), dtype=np.int64), np.zeros((nb, lanes)), _to_blocks(1.0 / H, lanes),
                   _to_blocks(hc, lanes), np.zeros((nb, nbuf, int(n_aux), lanes)))


def _spec_for(system_tag, road_tag) -> LaneSpec:
    spec = lanes_of(system_tag)
    if spec is None or not has_road_lanes(road_tag):
        raise ValueError("this system or road has no lane form")
    return spec


def run_ensemble(system_tag, P, road_tag, RP, H, nsteps, *, every: int, n_strobe: int, window, bound: float,
                 y0=None, t0=None, nbound: int | None = None, lanes: int | None = None,
                 history: LaneHistory | None = None) -> dict:
    """Integrate N members in lanes: system parameters P (N, k), packed roads RP (N, kr), steps H (N,) [s],
    ``nsteps`` (int or (N,)) RK4 steps from ``y0`` (N, n; default rest) at ``t0`` (N,; default 0).

    Observers: ``n_strobe`` stroboscopic samples, the state at t0 and after every ``every`` steps; window
    statistics over steps ending in ``window = (W0, W1)`` [s] (arrays or floats); divergence at
    |y_m| > ``bound`` for the first ``nbound`` states.  A delay system needs its ``history``
    (:class:`LaneHistory`, for this lane count), which the run extends.  Returns a dict of arrays per member: ``codes`` (0 or a
    stop code), ``y`` (the final or stopping state), ``strobe`` (N, n_strobe, n; NaN where not reached),
    ``max_abs``, ``sumsq`` (N, n + n_outputs), ``nonpositive`` (N, n_outputs) [s], ``time`` (N,) [s], and
    ``lanes``.
    """
    from .tableau import RK4

    spec = _spec_for(system_tag, road_tag)
    L = lane_width(lanes)
    P = np.asarray(P, dtype=float)
    N = P.shape[0]
    n, nm = spec.n_states, spec.n_outputs
    if spec.delay != (history is not None):
        raise ValueError(f"{spec.name}: a delay system runs with its history, a system without delay without one")
    if history is None:
        history = LaneHistory.empty(np.ones(N), n, 0, L)
    if (history.t.shape[2] != L or history.t.shape[0] != -(-N // L) or history.y.shape[2] != n
            or history.aux.shape[2] != spec.n_aux):
        raise ValueError("the lane history was made for another lane count, member count, state size or "
                         "auxiliary channels")
    QB = _to_blocks(spec.pack(P), L)
    RQB = _to_blocks(RP, L)
    nb = QB.shape[0]
    H = np.broadcast_to(np.asarray(H, dtype=float), (N,))
    T0 = np.zeros(N) if t0 is None else np.broadcast_to(np.asarray(t0, dtype=float), (N,))
    NS = np.broadcast_to(np.asarray(nsteps, dtype=np.int64), (N,))
    W0 = np.broadcast_to(np.asarray(window[0], dtype=float), (N,))
    W1 = np.broadcast_to(np.asarray(window[1], dtype=float), (N,))
    Y = _to_blocks(np.zeros((N, n)) if y0 is None else np.asarray(y0, dtype=float), L)
    first = np.floor(np.min((W0 - T0) / H)) if N else 0.0
    win_lo = int(max(1.0, first - 1.0)) if math.isfinite(first) else np.iinfo(np.int64).max
    STROBE = np.full((nb, max(n_strobe, 0), n, L), np.nan)
    SMAX = np.zeros((nb, n + nm, L))
    SSQ = np.zeros((nb, n + nm, L))
    NONPOS = np.zeros((nb, nm, L))
    WTIME = np.zeros((nb, L))
    CODES = np.zeros((nb, L), dtype=np.int64)
    _ensemble_lanes(lane_tag(L, spec.delay), system_tag, QB, road_tag, RQB, RK4.b, Y, _to_blocks(H, L), _to_blocks(T0, L),
                    _to_blocks(NS, L, fill=0), int(every), int(n_strobe), win_lo, _to_blocks(W0, L),
                    _to_blocks(W1, L), float(bound), n if nbound is None else int(nbound), spec.n_forcing, history.t,
                    history.y, history.dy, history.count, history.t0, history.invh, history.hconst, history.aux, STROBE, SMAX, SSQ,
                    NONPOS, WTIME, CODES)
    strobe = np.moveaxis(STROBE, -1, 1).reshape(nb * L, max(n_strobe, 0), n)[:N]
    return {"codes": _from_blocks(CODES, N), "y": _from_blocks(Y, N), "strobe": strobe,
            "max_abs": _from_blocks(SMAX, N), "sumsq": _from_blocks(SSQ, N),
            "nonpositive": _from_blocks(NONPOS, N), "time": _from_blocks(WTIME, N), "lanes": L}


def run_pairs(system_tag, P, road_tag, RP, Y, Y2, H, T0, nsteps: int, *, every: int, cap: int, separation: float,
              bound: float, lanes: int | None = None) -> dict:
    """The exponent twins in lanes: each member's reference state Y (N, n) and twin Y2 (N, n) stepped together
    from T0 (N,) for ``nsteps``; every ``every`` steps the twin is rescaled to ``separation`` from the
    reference and log(d / separation) kept (at most ``cap`` of them).  Returns ``codes``, ``logs`` (N, cap)
    and ``counts`` (N,)."""
    from .tableau import RK4

    spec = _spec_for(system_tag, road_tag)
    if spec.delay:
        raise ValueError(f"{spec.name}: the exponent twins of a delay system do not run in lanes")
    L = lane_width(lanes)
    P = np.asarray(P, dtype=float)
    N = P.shape[0]
    QB = _to_blocks(spec.pack(P), L)
    nb = QB.shape[0]
    LOGS = np.full((nb, cap, L), np.nan)
    COUNT = np.zeros((nb, L), dtype=np.int64)
    CODES = np.zeros((nb, L), dtype=np.int64)
    H = np.broadcast_to(np.asarray(H, dtype=float), (N,))
    NS = np.broadcast_to(np.asarray(nsteps, dtype=np.int64), (N,))
    _pairs_lanes(lane_tag(L), system_tag, QB, road_tag, _to_blocks(RP, L), RK4.b, _to_blocks(Y, L),
                 _to_blocks(Y2, L), _to_blocks(H, L), _to_blocks(np.broadcast_to(np.asarray(T0, dtype=float), (N,)), L),
                 _to_blocks(NS, L, fill=0), int(every), int(cap), float(separation), float(bound), spec.n_forcing,
                 LOGS, COUNT, CODES)
    return {"codes": _from_blocks(CODES, N), "logs": _from_blocks(LOGS, N), "counts": _from_blocks(COUNT, N),
            "lanes": L}
