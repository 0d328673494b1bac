"""One trajectory with its state in registers: the fast single-trajectory RK4 kernel.

The reference kernel (:func:`ridechaos.integrate.rk.fixed_kernel`) keeps the state and the stages in arrays
and calls the system's ``rhs(t, y, system, out)``, which writes an array: LLVM must assume that each store may
alias any other array the loop reads (the parameters, the state), so it reloads and stores every value of every
stage.  Here a system's *register form* takes and returns its state as a tuple of floats (values, not memory),
which LLVM keeps in registers from stage to stage, as an optimised C loop does; the measured gap between the
two was where the state lives, not the arithmetic (docs/performance.md, the single-trajectory probe).

A register form is registered next to the scalar form (:func:`register_registers`) with

* ``prepare(system) -> q``: what the right-hand side reads, computed once per kernel call (e.g. the packed
  parameters and the reciprocal masses: a division costs several multiplications);
* ``forcing(q, t) -> F``: the explicit time dependence (the road) at ``t``, evaluated once per distinct stage
  time (RK4: t + h/2 serves stages 2 and 3, t + h serves stage 4 and the next step's stage 1);
* ``rhs(q, y, F, variant) -> dy``: dy/dt, ``y`` and ``dy`` tuples of ``n_states`` floats; ``variant`` an
  integer constant of the compiled kernel, from ``variant(system) -> int`` (Python, optional): a branch on a
  run's switch (e.g. the stops enabled) taken in every stage costs a few per cent, a constant folds away.

An observer may tell which steps need the stages (:func:`register_dense_steps`: ``dense(ostate, t0, h) ->
bool``, e.g. the recorder only at its sampling times); the kernel then writes the stages to memory in those
steps only (in the others it costs 10 % of the step).  Without it, every step writes them.  f at the step's
end (the last row) is written in every step (a delay history keeps it).

A road kind may register a register form of its ``evaluate`` (:func:`register_road_registers`, e.g. the sine
road with the inline sincos and no cache); other kinds are evaluated by their scalar form.

The observer is the reference kernel's (:func:`~ridechaos.integrate.plugins.observe_of`): after each step the
kernel writes the two states and the stages into its work arrays, so every observer (trajectory, stroboscopic
samples by dense output, window statistics, divergence bound) works unchanged and sees the same quantities.

Accuracy: FMA contraction is allowed (``fastmath={"contract"}`` only: NaN and inf still seen), the pitch's
sine and cosine come from :func:`ridechaos.integrate.vecmath.sincos_near` (within 1 ulp), the RK4 update is summed
as y + h/6 (k1 + k4) + h/3 (k2 + k3).  A run rounds differently from the reference by an ulp or so per
operation: a regular run agrees to 1e-12 relative or better (tests/test_registers.py), a chaotic run parts
from it as chaos parts any two runs.  It is the default of the half car's single runs; the reference is
``solver.trajectory = "exact"`` and keeps the bit-for-bit agreements (the C reference loop, the FMU, the
golden outputs, the ensembles on ``solver.ensemble = "exact"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np
from numba import types
from numba.extending import overload

from .._jit import OVERLOAD_OPTIONS, njit
from .plugins import _ROADS, ObserverSpec, RoadSpec, SystemSpec, _lookup, is_package_tag, observe_of
from .rk import STATE_CHANGED, STATUS_NONFINITE, STATUS_OK, RunStatus, _message, integrate_fixed

__all__ = ["RegisterSpec", "register_registers", "register_road_registers", "register_dense_steps",
           "register_given_outputs", "variant_tag",
           "registers_of", "road_registers_of", "integrate_registers", "register_kernel", "CONTRACT"]

#: The fast-math flags of the register code: FMA contraction only.
CONTRACT = {"contract"}

_REGS: dict[str, "RegisterSpec"] = {}
_ROAD_REGS: dict[str, object] = {}
_DENSE: dict[str, object] = {}
_GIVEN: dict[str, tuple] = {}


@dataclass(frozen=True)
class RegisterSpec:
    """A system's register form (module docstring)."""

    name: str
    n_states: int
    prepare: object
    forcing: object
    rhs: object
    variant: object = None
    accepts: object = None
    outputs: object = None


def register_registers(system: SystemSpec, n_states: int, prepare, forcing, rhs, *, variant=None,
                       accepts=None, outputs=None) -> RegisterSpec:
    """Register the register form of ``system`` (module docstring), compiled with
    ``njit(inline="always", fastmath=CONTRACT)``; ``variant(system) -> int`` (Python) picks its compiled
    variant for a packed system, ``accepts(system, y) -> bool`` (Python) says whether the form covers it (e.g.
    a closed loop without actuator lag; else the reference kernel runs); ``outputs(q, y, F, variant) -> tuple``
    the system's outputs on values (those of its scalar ``outputs``), for the observers that take them
    (:func:`register_given_outputs`)."""
    spec = RegisterSpec(system.name, int(n_states), prepare, forcing, rhs, variant, accepts, outputs)
    _REGS[system.tag.dtype.names[0]] = spec
    return spec


def register_dense_steps(observer: ObserverSpec, dense) -> None:
    """Register ``dense(ostate, t0, h) -> bool`` of an observer: True if its step from ``t0`` by ``h`` [s] reads
    the stages (dense output); compiled ``njit(inline="always")``."""
    _DENSE[observer.tag.dtype.names[0]] = dense


def register_given_outputs(observer: ObserverSpec, wants, give) -> None:
    """Register how an observer takes the system's outputs from the register kernel: ``wants(ostate, t0, h) ->
    bool`` (its step from ``t0`` by ``h`` [s] reads the outputs at the step's end) and ``give(ostate, values)``
    (the outputs as a tuple, before the step is observed; the observer then uses them instead of evaluating the
    scalar ``outputs``); both compiled ``njit(inline="always")``.  The kernel evaluates them on values only
    where the system's register form has ``outputs``."""
    _GIVEN[observer.tag.dtype.names[0]] = (wants, give)


@lru_cache(maxsize=None)
def variant_tag(k: int) -> np.ndarray:
    """The tag that makes the variant ``k`` a constant of the compiled kernel (one kernel per variant)."""
    return np.zeros(0, dtype=np.dtype([(f"regvariant{int(k)}", np.uint8)]))


def register_road_registers(road: RoadSpec, evaluate) -> None:
    """Register a road kind's register form ``evaluate(t, rp) -> (z_f, z_r, dz_f/dt, dz_r/dt)``: a pure
    function of t (no cache written), as the scalar ``evaluate`` otherwise."""
    _ROAD_REGS[road.tag.dtype.names[0]] = evaluate


def registers_of(system_tag: np.ndarray) -> RegisterSpec | None:
    """The register form of the system with this tag, or None."""
    return _REGS.get(system_tag.dtype.names[0])


# --- dispatch (compiled code only) ---------------------------------------------------------------------

def prepare_of(system):
    raise NotImplementedError("compiled code only")


def forcing_of(system, q, t):
    raise NotImplementedError("compiled code only")


def rhs_registers_of(system, q, y, F, vtag):
    raise NotImplementedError("compiled code only")


def dense_of(ostate, t0, h):
    """True if the observer's step reads the stages (compiled code only)."""
    raise NotImplementedError("compiled code only")


def give_outputs_of(system, q, y, F, vtag, ostate, t0, h):
    """The outputs at the step's end on values, to an observer that takes them (compiled code only)."""
    raise NotImplementedError("compiled code only")


def _tag_field(tag) -> str | None:
    if isinstance(tag, types.Array) and isinstance(tag.dtype, types.Record):
        return next(iter(tag.dtype.fields))
    return None


def road_registers_of(t, rp):
    """The road ``rp`` at ``t`` [s] by its register form, else its scalar form (compiled code only)."""
    raise NotImplementedError("compiled code only")


def load_state(system, a):
    """The state array ``a`` as a tuple of the system's n_states floats (compiled code only)."""
    raise NotImplementedError("compiled code only")


@overload(prepare_of, **OVERLOAD_OPTIONS)
def _prepare_of(system):
    fn = _lookup(_REGS, system, "register form of a system").prepare

    def impl(system):
        return fn(system)

    return impl


@overload(forcing_of, **OVERLOAD_OPTIONS)
def _forcing_of(system, q, t):
    fn = _lookup(_REGS, system, "register form of a system").forcing

    def impl(system, q, t):
        return fn(q, t)

    return impl


@overload(rhs_registers_of, **OVERLOAD_OPTIONS)
def _rhs_registers_of(system, q, y, F, vtag):
    fn = _lookup(_REGS, system, "register form of a system").rhs
    name = _tag_field(vtag)
    if name is None:
        return None
    variant = int(name[len("regvariant"):])

    def impl(system, q, y, F, vtag):
        return fn(q, y, F, variant)

    return impl


@overload(dense_of, **OVERLOAD_OPTIONS)
def _dense_of(ostate, t0, h):
    name = _tag_field(ostate[0]) if isinstance(ostate, types.BaseTuple) and len(ostate) else None
    fn = _DENSE.get(name)
    if fn is None:
        return lambda ostate, t0, h: True

    def impl(ostate, t0, h):
        return fn(ostate, t0, h)

    return impl


@overload(give_outputs_of, **OVERLOAD_OPTIONS)
def _give_outputs_of(system, q, y, F, vtag, ostate, t0, h):
    outputs = _lookup(_REGS, system, "register form of a system").outputs
    name = _tag_field(ostate[0]) if isinstance(ostate, types.BaseTuple) and len(ostate) else None
    hooks = _GIVEN.get(name)
    vname = _tag_field(vtag)
    if outputs is None or hooks is None or vname is None:
        return lambda system, q, y, F, vtag, ostate, t0, h: None
    wants, give = hooks
    variant = int(vname[len("regvariant"):])

    def impl(system, q, y, F, vtag, ostate, t0, h):
        if wants(ostate, t0, h):
            give(ostate, outputs(q, y, F, variant))

    return impl


@overload(road_registers_of, **OVERLOAD_OPTIONS)
def _road_registers_of(t, rp):
    name = _tag_field(rp[0]) if isinstance(rp, types.BaseTuple) and len(rp) else None
    if name is None:
        return None
    fn = _ROAD_REGS.get(name)
    if fn is None:
        spec = _ROADS.get(name)
        if spec is None:
            raise TypeError(f"no road registered for tag {name!r}")
        fn = spec.evaluate

    def impl(t, rp):
        return fn(t, rp)

    return impl


# --- tuple arithmetic, generated for each state length ---------------------------------------------------

@lru_cache(maxsize=None)
def _ops(n: int) -> dict:
    """Straight-line tuple operations on n floats (numba cannot loop over a tuple's values to build one)."""
    idx = range(n)
    one = "," if n == 1 else ""
    src = "\n".join([
        "def load(a):",
        f"    return ({', '.join(f'a[{i}]' for i in idx)}{one})",
        "def store(y, a):",
        *[f"    a[{i}] = y[{i}]" for i in idx],
        "def axpy(y, w, k):",
        f"    return ({', '.join(f'y[{i}] + w * k[{i}]' for i in idx)}{one})",
        "def rk4(y, h6, h3, k1, k2, k3, k4):",
        "    return ({}{})".format(", ".join(f"y[{i}] + (h6 * (k1[{i}] + k4[{i}]) + h3 * (k2[{i}] + k3[{i}]))"
                                        for i in idx), one),
        "def total(y):",
        f"    return {' + '.join(f'y[{i}]' for i in idx)}",
    ])
    ns: dict = {}
    exec(compile(src, f"<ridechaos tuple ops n={n}>", "exec"), ns)  # noqa: S102 (generated from n alone)
    jit = numba.njit(forceinline=True, _nrt=False, fastmath=CONTRACT, error_model="numpy", cache=False)
    return {k: jit(ns[k]) for k in ("load", "store", "axpy", "rk4", "total")}


def _count(y) -> int | None:
    return y.count if isinstance(y, types.UniTuple) and isinstance(y.dtype, types.Float) else None


@overload(load_state, **OVERLOAD_OPTIONS)
def _load_state(system, a):
    fn = _ops(_lookup(_REGS, system, "register form of a system").n_states)["load"]

    def impl(system, a):
        return fn(a)

    return impl


def tup_store(y, a):
    raise NotImplementedError("compiled code only")


def tup_axpy(y, w, k):
    raise NotImplementedError("compiled code only")


def tup_rk4(y, h6, h3, k1, k2, k3, k4):
    raise NotImplementedError("compiled code only")


def tup_total(y):
    raise NotImplementedError("compiled code only")


@overload(tup_store, **OVERLOAD_OPTIONS)
def _tup_store(y, a):
    if _count(y) is None:
        return None
    fn = _ops(_count(y))["store"]
    return lambda y, a: fn(y, a)


@overload(tup_axpy, **OVERLOAD_OPTIONS)
def _tup_axpy(y, w, k):
    if _count(y) is None:
        return None
    fn = _ops(_count(y))["axpy"]
    return lambda y, w, k: fn(y, w, k)


@overload(tup_rk4, **OVERLOAD_OPTIONS)
def _tup_rk4(y, h6, h3, k1, k2, k3, k4):
    if _count(y) is None:
        return None
    fn = _ops(_count(y))["rk4"]
    return lambda y, h6, h3, k1, k2, k3, k4: fn(y, h6, h3, k1, k2, k3, k4)


@overload(tup_total, **OVERLOAD_OPTIONS)
def _tup_total(y):
    if _count(y) is None:
        return None
    fn = _ops(_count(y))["total"]
    return lambda y: fn(y)


# --- the kernel ----------------------------------------------------------------------------------------

@njit(_nrt=False, fastmath=CONTRACT, nogil=True)
def register_kernel(system, ostate, vtag, P, y, t0, h, nsteps, work, step0=0, k0_given=False):
    """Classical RK4 (the 3/8-free tableau: c = 0, 1/2, 1/2, 1) with the state in registers: steps ``step0``
    to ``step0 + nsteps`` of ``h`` [s] from ``t0`` [s]; the interface of
    :func:`~ridechaos.integrate.rk.fixed_kernel` with the classical RK4 tableau (``P`` its dense output).

    Returns ``(code, steps_taken, t_end)``; ``y`` is the state at ``t0 + step0 h`` on entry and the final state
    on return; ``vtag`` the register form's variant (:func:`variant_tag`); ``work`` (s + 5 = 9, n) scratch:
    rows 0-4 the stages and f at the step's end as the observer reads them (written in the steps whose
    observer reads them, :func:`register_dense_steps`), row 7 the state at the step's start; row 0 holds f at the
    final state on a completed return, and with ``k0_given`` it is taken as f at the initial state (the previous
    piece's) rather than evaluated.  Times are ``t0 + i h``; with ``k0_given`` a run continued from ``step0``
    equals one taken in a single call bit for bit (evaluated again, f could round otherwise: FMA contraction
    may fuse differently in the kernel's two inlined copies of the right-hand side).
    """
    K = work[:5]
    y0a = work[7]
    q = prepare_of(system)
    Y = load_state(system, y)
    half = 0.5 * h
    h6 = h / 6.0
    h3 = h / 3.0
    if k0_given:
        k1 = load_state(system, K[0])
    else:
        k1 = rhs_registers_of(system, q, Y, forcing_of(system, q, t0 + step0 * h), vtag)
    for step in range(step0, step0 + nsteps):
        t = t0 + step * h
        t1 = t0 + (step + 1) * h
        Fm = forcing_of(system, q, t + half)
        F1 = forcing_of(system, q, t1)
        k2 = rhs_registers_of(system, q, tup_axpy(Y, half, k1), Fm, vtag)
        k3 = rhs_registers_of(system, q, tup_axpy(Y, half, k2), Fm, vtag)
        k4 = rhs_registers_of(system, q, tup_axpy(Y, h, k3), F1, vtag)
        Yn = tup_rk4(Y, h6, h3, k1, k2, k3, k4)
        if not math.isfinite(tup_total(Yn)):
            tup_store(Yn, y)
            tup_store(k1, K[0])  # f at the failed step's start, as the reference leaves it
            return STATUS_NONFINITE, step + 1 - step0, t1
        k5 = rhs_registers_of(system, q, Yn, F1, vtag)
        give_outputs_of(system, q, Yn, F1, vtag, ostate, t, h)
        tup_store(Y, y0a)
        tup_store(Yn, y)
        tup_store(k5, K[4])  # f at the step's end: a delay history keeps it every step
        if dense_of(ostate, t, h):
            tup_store(k1, K[0])
            tup_store(k2, K[1])
            tup_store(k3, K[2])
            tup_store(k4, K[3])
        code = observe_of(ostate, system, t, h, y0a, y, K, P)
        if code == STATE_CHANGED:
            Yn = load_state(system, y)
            k5 = rhs_registers_of(system, q, Yn, F1, vtag)
        elif code != 0:
            tup_store(k1, K[0])
            return code, step + 1 - step0, t1
        Y = Yn
        k1 = k5
    tup_store(Y, y)
    tup_store(k1, K[0])
    return STATUS_OK, nsteps, t0 + (step0 + nsteps) * h


_register_kernel_uncached = njit(register_kernel.py_func, cache=False, _nrt=False, fastmath=CONTRACT)


def _is_rk4(tableau) -> bool:
    return (not tableau.adaptive and tableau.stages == 4 and np.array_equal(tableau.c, [0.0, 0.5, 0.5, 1.0])
            and np.array_equal(tableau.b, [1 / 6, 1 / 3, 1 / 3, 1 / 6])
            and np.count_nonzero(tableau.A) == 3 and tableau.A[1, 0] == 0.5 and tableau.A[2, 1] == 0.5
            and tableau.A[3, 2] == 1.0)


def _package_only(obj) -> bool:
    """True if every plug-in tag inside the system tuple (its road's too) is the package's own: a user's
    register form is not part of a tag's hash, so a kernel that inlines one must not come from the disk cache."""
    if isinstance(obj, tuple):
        return all(_package_only(x) for x in obj)
    if isinstance(obj, np.ndarray) and obj.size == 0 and obj.dtype.names:
        return is_package_tag(obj)
    return True


def integrate_registers(system, ostate, tableau, y, t0, h, nsteps, step0=0, *, k0=None, k0_given=False) -> RunStatus:
    """:func:`~ridechaos.integrate.rk.integrate_fixed` by :func:`register_kernel` where the system has a register
    form and the tableau is the classical RK4, otherwise by the reference kernel.  The same arguments and
    result (``k0``: f at the final state out, and with ``k0_given`` f at the initial state in)."""
    spec = registers_of(system[0])
    if spec is None or not _is_rk4(tableau) or (spec.accepts is not None and not spec.accepts(system, y)):
        return integrate_fixed(system, ostate, tableau, y, t0, h, nsteps, step0, k0=k0, k0_given=k0_given)
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"step size must be positive and finite, got {h!r}")
    kern = register_kernel if _package_only(system) and is_package_tag(ostate[0]) else _register_kernel_uncached
    work = np.empty((tableau.stages + 5, y.shape[0]))
    given = k0 is not None and bool(k0_given)
    if given:
        work[0] = k0
    vtag = variant_tag(0 if spec.variant is None else int(spec.variant(system)))
    code, steps, t_end = kern(system, ostate, vtag, tableau.P, y, float(t0), float(h), int(nsteps), work, int(step0),
                              given)
    if k0 is not None:
        k0[:] = work[0]
    return RunStatus(int(code), int(steps), float(t_end), 0, _message(int(code)))

