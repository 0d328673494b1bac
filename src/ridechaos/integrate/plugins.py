"""Compile-time plug-ins of the stepping kernels: systems and observers chosen by the *type* of a tag.

A *system* is a tuple ``(tag, ...)`` whose first element is a zero-length
NumPy array of a record dtype unique to the system; the rest (packed
parameters, road, controller state, delay history) is the system's own.  The
kernels call :func:`rhs_of` and :func:`outputs_of`, generic functions that
numba resolves from the tag's type to the system's implementation *when the
kernel is compiled*, and inlines.  An *observer* ``(tag, ...)`` works the same
way through :func:`observe_of`.

Why not pass compiled functions as arguments?  A first-class function argument
is a real call per stage (about 30 words of exploded array arguments) that
LLVM cannot inline, which halved the speed of the half car, and numba's disk
cache cannot key on it across processes.  A tag is an ordinary array type:
the specialised kernel is one inlined loop, and it is cached on disk.

Implementations:

``rhs(t, y, system, out)`` writes dy/dt; ``outputs(t, y, system, out)`` writes
the system's derived channels (``n_outputs`` of them); ``jacobian(t, y,
system, jac)`` writes d(dy/dt)/dy; ``tangent(t, y, system, out)`` (optional,
for speed) writes the variational right-hand side for ``y = [x, v_1, ..., v_k]``:
``f(t, x)`` and ``J(t, x) v_i`` in the same layout;
``observe(ostate, system, t0, h, y0, y1, K, P) -> int`` sees every accepted
step (see :mod:`ridechaos.integrate.rk`).  Register them with
:func:`register_system` / :func:`register_observer`, compiled with
``njit(inline="always")`` for speed.
"""

from __future__ import annotations

import hashlib
import inspect
from dataclasses import dataclass

import numpy as np
from numba import types
from numba.extending import overload

from .._jit import OVERLOAD_OPTIONS, SOURCE_HASH

__all__ = ["SystemSpec", "ObserverSpec", "RoadSpec", "register_system", "register_observer", "register_road",
           "register_step_control", "rhs_of", "outputs_of", "jacobian_of", "tangent_of", "observe_of", "road_of",
           "step_factor_of", "is_package_tag"]

_TAG_PREFIX = "rc_"
_SYSTEMS: dict[str, "SystemSpec"] = {}
_OBSERVERS: dict[str, "ObserverSpec"] = {}
_ROADS: dict[str, "RoadSpec"] = {}
_STEP_CONTROLS: dict[str, "StepControlSpec"] = {}


@dataclass(frozen=True)
class SystemSpec:
    name: str
    rhs: object
    outputs: object
    n_outputs: int
    jacobian: object
    tangent: object
    tag: np.ndarray


@dataclass(frozen=True)
class ObserverSpec:
    name: str
    observe: object
    tag: np.ndarray


@dataclass(frozen=True)
class RoadSpec:
    name: str
    evaluate: object
    tag: np.ndarray


@dataclass(frozen=True)
class StepControlSpec:
    name: str
    factor: object
    tag: np.ndarray


def _identity(*fns) -> str:
    """Version of plug-in code: the package source hash for ridechaos's own, else a hash of the sources."""
    if all(getattr(f, "__module__", "").startswith("ridechaos.") for f in fns):
        return "pkg" + SOURCE_HASH
    h = hashlib.sha256()
    for f in fns:
        py = getattr(f, "py_func", f)
        try:
            h.update(inspect.getsource(py).encode())
        except (OSError, TypeError):
            h.update(repr(py.__code__.co_code).encode())
    return "usr" + h.hexdigest()[:16]


def _make_tag(kind: str, name: str, *fns) -> np.ndarray:
    field = f"{_TAG_PREFIX}{kind}_{name}_{_identity(*fns)}"
    return np.zeros(0, dtype=np.dtype([(field, np.uint8)]))


def is_package_tag(tag: np.ndarray) -> bool:
    """True for the tags of ridechaos's own plug-ins (whose kernels may use the disk cache)."""
    return "_pkg" in tag.dtype.names[0]


def register_system(name: str, rhs, outputs=None, n_outputs: int = 0, jacobian=None, tangent=None) -> SystemSpec:
    """Register a system; its tuples must start with the returned spec's ``tag``.

    ``jacobian(t, y, system, jac)`` (optional) writes d(dy/dt)/dy into ``jac`` (n, n);
    the variational (tangent) systems of :mod:`ridechaos.analysis.lyapunov` need it.
    ``tangent(t, y, system, out)`` (optional) is a faster, structure-aware form of
    the variational right-hand side (see :func:`tangent_of`); without it the
    dense product ``J v`` is used.
    """
    if outputs is None:
        outputs = _no_outputs
    if jacobian is None:
        jacobian = _no_jacobian
    if tangent is None:
        tangent = _no_tangent
    own = (f for f in (rhs, outputs, jacobian, tangent) if f not in (_no_outputs, _no_jacobian, _no_tangent))
    spec = SystemSpec(name, rhs, outputs, n_outputs, jacobian, tangent, _make_tag("sys", name, *own))
    _SYSTEMS[spec.tag.dtype.names[0]] = spec
    return spec


def register_observer(name: str, observe) -> ObserverSpec:
    """Register an observer; its state tuples must start with the returned spec's ``tag``."""
    spec = ObserverSpec(name, observe, _make_tag("obs", name, observe))
    _OBSERVERS[spec.tag.dtype.names[0]] = spec
    return spec


def register_road(name: str, evaluate) -> RoadSpec:
    """Register a road kind: ``evaluate(t, rp) -> (z_f, z_r, dz_f/dt, dz_r/dt)`` [m, m/s] for packed roads
    ``rp = (spec.tag, ...)`` (the rest is the kind's own data)."""
    spec = RoadSpec(name, evaluate, _make_tag("road", name, evaluate))
    _ROADS[spec.tag.dtype.names[0]] = spec
    return spec


def register_step_control(name: str, factor) -> StepControlSpec:
    """Register a step-size controller of the adaptive kernel: ``factor(ctrl, err, expo, accepted,
    just_rejected) -> float``, the factor the step is multiplied by after a step with scaled error ``err``
    (accepted when err <= 1; ``expo`` = -1 / (q + 1), q the order of the embedded error estimate;
    ``just_rejected``: the step before was rejected).  Its state tuples are ``(spec.tag, ...)``; what it
    keeps between steps lives in their arrays."""
    spec = StepControlSpec(name, factor, _make_tag("step", name, factor))
    _STEP_CONTROLS[spec.tag.dtype.names[0]] = spec
    return spec


def _lookup(registry, tuple_type, what):
    if not isinstance(tuple_type, types.BaseTuple) or len(tuple_type) == 0:
        return None
    tag = tuple_type[0]
    if not (isinstance(tag, types.Array) and isinstance(tag.dtype, types.Record)):
        return None
    name = next(iter(tag.dtype.fields))
    spec = registry.get(name)
    if spec is None:
        raise TypeError(f"no {what} registered for tag {name!r}")
    return spec


def _no_outputs(t, y, system, out):
    """A system without derived outputs."""


def _no_jacobian(t, y, system, jac):
    """A system without an analytic Jacobian."""


def _no_tangent(t, y, system, out):
    """A system without its own variational right-hand side (the dense ``J v`` is used)."""


def rhs_of(system, t, y, out):
    """dy/dt of ``system`` at (t, y) into ``out`` (compiled code only)."""
    raise NotImplementedError("rhs_of is available in compiled code only")


def outputs_of(system, t, y, out):
    """Derived outputs of ``system`` at (t, y) into ``out`` (compiled code only)."""
    raise NotImplementedError("outputs_of is available in compiled code only")


def jacobian_of(system, t, y, jac):
    """Analytic Jacobian of ``system`` at (t, y) into ``jac`` (n, n) (compiled code only)."""
    raise NotImplementedError("jacobian_of is available in compiled code only")


def tangent_of(system, t, y, out, jac):
    """Variational right-hand side of ``system`` for ``y = [x (n), v_1 (n), ..., v_k (n)]`` (compiled code only).

    Writes ``out[:n] = f(t, x)`` and ``out[n i : n (i + 1)] = J(t, x) v_i``; ``jac``
    (n, n) is scratch for the dense product of systems without a ``tangent``.
    """
    raise NotImplementedError("tangent_of is available in compiled code only")


def observe_of(ostate, system, t0, h, y0, y1, K, P):
    """Feed one accepted step to the observer ``ostate``; returns 0 or a stop code (compiled code only)."""
    raise NotImplementedError("observe_of is available in compiled code only")


def road_of(t, rp):
    """The road ``rp`` at time ``t`` [s]: ``(z_f, z_r, dz_f/dt, dz_r/dt)`` [m, m/s] (compiled code only)."""
    raise NotImplementedError("road_of is available in compiled code only; use Road.evaluate")


@overload(road_of, **OVERLOAD_OPTIONS)
def _road_of(t, rp):
    spec = _lookup(_ROADS, rp, "road")
    if spec is None:
        return None
    fn = spec.evaluate

    def impl(t, rp):
        return fn(t, rp)

    return impl


def step_factor_of(ctrl, err, expo, accepted, just_rejected):
    """The step-size factor of the controller ``ctrl`` (compiled code only; :func:`register_step_control`)."""
    raise NotImplementedError("step_factor_of is available in compiled code only")


@overload(step_factor_of, **OVERLOAD_OPTIONS)
def _step_factor_of(ctrl, err, expo, accepted, just_rejected):
    spec = _lookup(_STEP_CONTROLS, ctrl, "step-size controller")
    if spec is None:
        return None
    fn = spec.factor

    def impl(ctrl, err, expo, accepted, just_rejected):
        return fn(ctrl, err, expo, accepted, just_rejected)

    return impl


@overload(rhs_of, **OVERLOAD_OPTIONS)
def _rhs_of(system, t, y, out):
    spec = _lookup(_SYSTEMS, system, "system")
    if spec is None:
        return None
    fn = spec.rhs

    def impl(system, t, y, out):
        fn(t, y, system, out)

    return impl


@overload(outputs_of, **OVERLOAD_OPTIONS)
def _outputs_of(system, t, y, out):
    spec = _lookup(_SYSTEMS, system, "system")
    if spec is None:
        return None
    fn = spec.outputs
    if fn is _no_outputs:
        def impl(system, t, y, out):
            pass
        return impl

    def impl(system, t, y, out):
        fn(t, y, system, out)

    return impl


@overload(jacobian_of, **OVERLOAD_OPTIONS)
def _jacobian_of(system, t, y, jac):
    spec = _lookup(_SYSTEMS, system, "system")
    if spec is None:
        return None
    fn = spec.jacobian
    if fn is _no_jacobian:
        raise TypeError(f"system {spec.name!r} has no analytic Jacobian")

    def impl(system, t, y, jac):
        fn(t, y, system, jac)

    return impl


@overload(tangent_of, **OVERLOAD_OPTIONS)
def _tangent_of(system, t, y, out, jac):
    spec = _lookup(_SYSTEMS, system, "system")
    if spec is None:
        return None
    if spec.tangent is not _no_tangent:
        fn = spec.tangent

        def impl(system, t, y, out, jac):
            fn(t, y, system, out)

        return impl
    if spec.jacobian is _no_jacobian:
        raise TypeError(f"system {spec.name!r} has no analytic Jacobian")
    rhs = spec.rhs
    jacobian = spec.jacobian

    def impl(system, t, y, out, jac):
        n = jac.shape[0]
        k = (y.shape[0] - n) // n
        rhs(t, y[:n], system, out[:n])
        jacobian(t, y[:n], system, jac)
        for v in range(k):
            o = n + v * n
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += jac[i, j] * y[o + j]
                out[o + i] = acc

    return impl


@overload(observe_of, **OVERLOAD_OPTIONS)
def _observe_of(ostate, system, t0, h, y0, y1, K, P):
    spec = _lookup(_OBSERVERS, ostate, "observer")
    if spec is None:
        return None
    fn = spec.observe

    def impl(ostate, system, t0, h, y0, y1, K, P):
        return fn(ostate, system, t0, h, y0, y1, K, P)

    return impl
