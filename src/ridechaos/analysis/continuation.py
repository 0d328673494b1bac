"""Pseudo-arclength continuation of periodic orbits through folds, with stability and bifurcations.

Unknowns z = (x, p): a point of the orbit (the state at phase 0 for a forced
flow) and the parameter.  A branch of period-k orbits solves
G(x, p) = P_p^k(x) - x = 0, where P_p is the stroboscopic map of a
T-periodically forced flow (``FlowMap``) or any map x -> f(x, p)
(``DiscreteMap``).  From a point z with unit tangent tau (the null vector of
[G_x | G_p], oriented along the previous one), the predictor is z + ds tau and
the corrector Newton's method on

    G(z) = 0,    tau . (z - z_pred) = 0,

with G_x = M - I from the monodromy M (variational equations for flows, the
chain rule for maps) and G_p by central differences.  The step ds grows after
easy corrections and halves after failed ones.  Along the branch the test
functions

* fold (limit point, saddle-node): phi = tau_p, the p-component of the tangent;
* period doubling: phi = det(M + I) (a real multiplier crosses -1);
* Neimark-Sacker: phi = |mu| - 1 of the complex pair nearest the unit circle;

change sign between two points; each zero is then refined by the secant
(Illinois) method in arclength s on the corrected curve z(s) between them,
to |Delta s| < 1e-10 (relative), so a bifurcation is located to the
corrector's accuracy, not to the step size.

References
----------
E. L. Allgower, K. Georg, Introduction to Numerical Continuation Methods, SIAM (2003), ch. 2 and 9,
doi:10.1137/1.9780898719154.
Yu. A. Kuznetsov, Elements of Applied Bifurcation Theory, 3rd ed., Springer (2004), ch. 10.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..config import Config, ConfigError
from .orbits import RunFailed, flow_map, newton_fixed_point

__all__ = ["Bifurcation", "Branch", "DiscreteMap", "FlowMap", "continue_periodic", "continue_orbits",
           "switch_period_doubling"]

#: Corrector iteration limit; steps grow after at most ``EASY_ITERATIONS`` iterations.
MAX_CORRECTOR = 8
EASY_ITERATIONS = 3
GROW = 1.3
#: Forcing periods a trajectory is given to settle onto a period-2k orbit after a doubling.
SETTLE_PERIODS = 300
#: Secant iterations refining a bifurcation, and their relative tolerance in arclength.
MAX_REFINE = 40
REFINE_RTOL = 1e-10


class FlowMap:
    """The stroboscopic map of a T(p)-periodic flow: ``build(p) -> (system, T)``, RK4 with ``steps_per_period``."""

    def __init__(self, build: Callable[[float], tuple], steps_per_period: int):
        self.build = build
        self.steps_per_period = int(steps_per_period)

    def iterate(self, x, p, k, jac=False):
        """(P^k(x), dP^k/dx or None), or None when the flow fails or p is not a valid value."""
        try:
            system, T = self.build(p)
        except ConfigError:
            return None
        xe, M, st = flow_map(system, np.asarray(x, dtype=float), t0=0.0, h=T / self.steps_per_period,
                             n_steps=k * self.steps_per_period, monodromy=jac)
        if not st.success or not np.all(np.isfinite(xe)) or (jac and not np.all(np.isfinite(M))):
            return None
        return xe, M

    def amplitude(self, x, p, k, index):
        """max |x[index]| over the k periods of the orbit through x."""
        from ..integrate.observers import Recorder
        from ..integrate.rk import integrate_fixed
        from ..integrate.tableau import RK4

        system, T = self.build(p)
        rec = Recorder(n_states=x.size, window=(0.0, k * T))
        y = np.array(x, dtype=float)
        integrate_fixed(system, rec.state, RK4, y, 0.0, T / self.steps_per_period, k * self.steps_per_period)
        return float(max(rec.window_stats()["max_abs"][index], abs(x[index])))


class DiscreteMap:
    """A map x -> f(x, p) with Jacobian ``dfdx(x, p)`` ((n, n) array), for continuation of its period-k points."""

    def __init__(self, f: Callable, dfdx: Callable):
        self.f = f
        self.dfdx = dfdx

    def iterate(self, x, p, k, jac=False):
        x = np.array(x, dtype=float)
        M = np.eye(x.size) if jac else None
        for _ in range(k):
            if jac:
                M = np.atleast_2d(self.dfdx(x, p)) @ M
            x = np.atleast_1d(np.asarray(self.f(x, p), dtype=float))
        if not np.all(np.isfinite(x)):
            return None
        return x, M

    def amplitude(self, x, p, k, index):
        best = abs(x[index])
        for _ in range(k):
            x = np.atleast_1d(self.f(x, p))
            best = max(best, abs(x[index]))
        return float(best)


def _as_map(build, steps_per_period):
    if isinstance(build, (FlowMap, DiscreteMap)):
        return build
    if steps_per_period is None:
        raise ConfigError("steps_per_period: needed to continue the orbits of a flow")
    return FlowMap(build, steps_per_period)


@dataclass(frozen=True)
class Bifurcation:
    kind: str  # "fold", "period-doubling", "neimark-sacker"
    p: float
    index: int  # branch point just before it
    x: np.ndarray | None = None  # orbit state at the refined point
    refined: bool = False  # located by the secant refinement (else linear interpolation)

    def as_dict(self, param: str) -> dict:
        key = "frequency_hz" if param == "road.frequency" else "value"
        return {"kind": self.kind, key: self.p, "param": param, "index": self.index, "refined": self.refined}


@dataclass(frozen=True)
class Branch:
    """A continued branch of period-k orbits.

    Attributes
    ----------
    param : str
    p : (m,) array, parameter along the branch
    x : (m, n) array, orbit states at phase 0
    multipliers : (m, n) complex array, largest modulus first
    stable : (m,) bool array
    amplitude : (m,) array, max |x[amplitude_index]| over the orbit (NaN if not computed)
    bifurcations : list of Bifurcation
    success, message
    """

    param: str
    k: int
    p: np.ndarray
    x: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    amplitude: np.ndarray
    bifurcations: list = field(default_factory=list)
    success: bool = True
    message: str = "completed"

    def summary(self) -> dict:
        return {"param": self.param, "k": self.k, "points": int(self.p.size),
                "bifurcations": [b.as_dict(self.param) for b in self.bifurcations],
                "p_range": [float(self.p.min()), float(self.p.max())] if self.p.size else [],
                "success": self.success, "message": self.message}

    def to_dataset(self):
        import xarray as xr

        return xr.Dataset(
            {"param_value": ("point", self.p, {"long_name": self.param}),
             "x0": (("point", "state"), self.x),
             "multiplier_abs": (("point", "index"), np.abs(self.multipliers)),
             "stable": ("point", self.stable.astype(np.int8)),
             "amplitude": ("point", self.amplitude),
             "bifurcation_p": ("bifurcation", np.array([b.p for b in self.bifurcations])),
             "bifurcation_kind": ("bifurcation", np.array([b.kind for b in self.bifurcations], dtype=str)),
             "bifurcation_index": ("bifurcation", np.array([b.index for b in self.bifurcations], dtype=np.int32)),
             "bifurcation_x0": (("bifurcation", "state"),
                                np.array([b.x if b.x is not None else self.x[b.index] for b in self.bifurcations])
                                .reshape(len(self.bifurcations), self.x.shape[1]))},
            attrs={"param": self.param, "k": self.k, "success": int(self.success), "message": self.message})


class _Problem:
    """G(x, p) = P^k(x) - x with its derivatives, for one period map and k."""

    def __init__(self, pmap, k, p_scale):
        self.pmap = pmap
        self.k = k
        self.dp = 1e-6 * max(1.0, abs(p_scale))

    def evaluate(self, x, p, jac=True):
        r = self.pmap.iterate(x, p, self.k, jac)
        if r is None:
            return None
        xe, M = r
        G = xe - x
        if not jac:
            return G, None, None
        rp = self.pmap.iterate(x, p + self.dp, self.k)
        rm = self.pmap.iterate(x, p - self.dp, self.k)
        if rp is None or rm is None:
            return None
        return G, M, (rp[0] - rm[0]) / (2 * self.dp)

    def correct(self, z_pred, tau, tol):
        """Newton on G = 0, tau.(z - z_pred) = 0; (z, M, Gp, iterations) or None."""
        n = z_pred.size - 1
        zc = z_pred.copy()
        for it in range(MAX_CORRECTOR):
            ev = self.evaluate(zc[:n], zc[n])
            if ev is None:
                return None
            G, M, Gp = ev
            if np.max(np.abs(G)) <= tol:
                return zc, M, Gp, it
            A = np.zeros((n + 1, n + 1))
            A[:n, :n] = M - np.eye(n)
            A[:n, n] = Gp
            A[n] = tau
            try:
                zc = zc + np.linalg.solve(A, -np.append(G, tau @ (zc - z_pred)))
            except np.linalg.LinAlgError:
                return None
        return None

    def newton(self, x, p, tol):
        """A period-k point at fixed p (damped Newton); x or None."""
        x, _, _, _, message = newton_fixed_point(lambda z, jac: self.pmap.iterate(z, p, self.k, jac), x, tol=tol)
        return None if message else x


def continue_periodic(build, x0: np.ndarray, p0: float, *, steps_per_period: int | None = None,
                      p_min: float, p_max: float, k: int = 1, ds: float = 0.01, ds_min: float = 1e-5,
                      ds_max: float = 0.1, max_points: int = 500, tol: float = 1e-10, direction: float = 1.0,
                      amplitude_index: int | None = 0, refine: bool = True) -> Branch:
    """Continue the period-k orbit through (x0, p0).

    ``build`` is a ``FlowMap``, a ``DiscreteMap``, or ``build(p) -> (system, period)`` for any registered
    T-periodic system (then ``steps_per_period`` is needed).  Bifurcations are refined unless
    ``refine=False``.
    """
    pmap = _as_map(build, steps_per_period)
    prob = _Problem(pmap, k, p0)
    x0 = np.atleast_1d(np.asarray(x0, dtype=float))
    n = x0.size
    xs0 = prob.newton(x0, p0, tol)
    if xs0 is None:
        return Branch("", k, np.empty(0), np.empty((0, n)), np.empty((0, n), complex), np.empty(0, bool),
                      np.empty(0), [], False, "no orbit at the start: Newton did not converge")
    z = np.append(xs0, p0)
    _, M, Gp = prob.evaluate(z[:n], z[n])
    tau = np.zeros(n + 1)
    tau[n] = direction
    tau = _tangent(M - np.eye(n), Gp, tau)
    ps, xs, mus, taus, Ms, dss = [z[n]], [z[:n].copy()], [_eig(M)], [tau], [M], []
    message = "completed"
    while len(ps) < max_points:
        c = prob.correct(z + ds * tau, tau, tol)
        if c is None:
            ds *= 0.5
            if ds < ds_min:
                message = f"step size below ds_min = {ds_min:g} at p = {z[n]:.6g}"
                break
            continue
        zc, M, Gp, it = c
        dss.append(ds)
        tau = _tangent(M - np.eye(n), Gp, tau)
        z = zc
        ps.append(z[n])
        xs.append(z[:n].copy())
        mus.append(_eig(M))
        taus.append(tau)
        Ms.append(M)
        if it <= EASY_ITERATIONS:
            ds = min(ds * GROW, ds_max)
        if not (p_min <= z[n] <= p_max):
            break
    p = np.array(ps)
    x = np.array(xs)
    mu = np.array(mus)
    stable = np.all(np.abs(mu) < 1, axis=1)
    amp = np.full(p.size, np.nan)
    if amplitude_index is not None:
        for i in range(p.size):
            amp[i] = pmap.amplitude(x[i], p[i], k, amplitude_index)
    bifs = _detect(p, np.array(taus), mu, Ms)
    if refine:
        bifs = [_refine(prob, b, np.append(x[b.index], p[b.index]), taus[b.index], dss[b.index], taus[b.index],
                        tol) for b in bifs]
    return Branch("", k, p, x, mu, stable, amp, bifs, True, message)


def _tangent(Gx, Gp, prev):
    n = Gx.shape[0]
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = Gx
    A[:n, n] = Gp
    A[n] = prev
    b = np.zeros(n + 1)
    b[n] = 1.0
    t = np.linalg.solve(A, b)
    t /= np.linalg.norm(t)
    return t if t @ prev > 0 else -t


def _eig(M):
    mu = np.linalg.eigvals(M)
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def _crossing(a, b, fa, fb):
    return a + (b - a) * fa / (fa - fb) if fa != fb else 0.5 * (a + b)


def _pd_test(M):
    return float(np.linalg.det(M + np.eye(M.shape[0])))


def _ns_test(mu):
    pairs = [z for z in mu if z.imag > 1e-9]
    return abs(min(pairs, key=lambda z: abs(abs(z) - 1))) - 1 if pairs else None


def _detect(p, taus, mu, Ms):
    out = []
    for i in range(p.size - 1):
        if taus[i, -1] * taus[i + 1, -1] < 0:
            out.append(Bifurcation("fold", float(_crossing(p[i], p[i + 1], taus[i, -1], taus[i + 1, -1])), i))
        # det(M + I) = prod(mu + 1): complex pairs contribute |mu + 1|^2 > 0, so it changes sign
        # exactly when a real multiplier crosses -1
        da, db = _pd_test(Ms[i]), _pd_test(Ms[i + 1])
        if da * db < 0:
            out.append(Bifurcation("period-doubling", float(_crossing(p[i], p[i + 1], da, db)), i))
        ca, cb = _ns_test(mu[i]), _ns_test(mu[i + 1])
        if ca is not None and cb is not None and ca * cb < 0:
            out.append(Bifurcation("neimark-sacker", float(_crossing(p[i], p[i + 1], ca, cb)), i))
    return out


def _refine(prob, bif, z0, tau0, ds, tau_ref, tol):
    """Secant (Illinois) in arclength s in (0, ds) on the corrected curve z(s) from z0 along tau0."""
    n = z0.size - 1

    def phi(s):
        c = prob.correct(z0 + s * tau0, tau0, tol)
        if c is None:
            return None
        z, M, Gp, _ = c
        if bif.kind == "fold":
            v = _tangent(M - np.eye(n), Gp, tau_ref)[n]
        elif bif.kind == "period-doubling":
            v = _pd_test(M)
        else:
            v = _ns_test(_eig(M))
            if v is None:
                return None
        return v, z

    z = secant_zero(phi, ds, REFINE_RTOL)
    return bif if z is None else Bifurcation(bif.kind, float(z[n]), bif.index, z[:n].copy(), True)


def secant_zero(phi, ds: float, rtol: float, max_iter: int = MAX_REFINE):
    """Secant (Illinois) for a zero of a test function in arclength s in (0, ds): ``phi(s) -> (value, z)`` (or
    None where the corrector fails) must change sign between 0 and ds; returns the z of the last iterate (to
    |Delta s| <= rtol ds), or None when phi fails or does not change sign."""
    a, b = 0.0, ds
    ra, rb = phi(a), phi(b)
    if ra is None or rb is None or ra[0] * rb[0] > 0:
        return None
    fa, fb = ra[0], rb[0]
    zbest = ra[1] if abs(fa) < abs(fb) else rb[1]
    for _ in range(max_iter):
        s = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < s < max(a, b)):
            s = 0.5 * (a + b)
        r = phi(s)
        if r is None:
            return None
        fs, zbest = r
        if fs * fb < 0:
            a, fa = b, fb
        else:
            fa *= 0.5  # Illinois: halve the retained end's value
        b, fb = s, fs
        if abs(a - b) <= rtol * ds or fs == 0.0:
            break
    return zbest


def continue_orbits(config: Config, *, param: str = "road.frequency", start: float | None = None,
                    stop: float | None = None, k: int = 1, ds: float = 0.01, ds_max: float = 0.05,
                    max_points: int = 2000, tol: float = 1e-10, from_run_periods: int = 300,
                    refine: bool = True, margin: float = 0.05, model: str = "halfcar") -> Branch:
    """The car's (``model``'s: "halfcar" or "fullcar") branch of period-k orbits in ``param`` from ``start``
    (default sweep.fmin) to ``stop``.

    The branch starts on the orbit a run of ``from_run_periods`` from rest settles on, and ends when it
    leaves [min, max] of (start, stop) widened by ``margin`` of its width on each side (so folds just
    outside are turned), or after ``max_points``.
    """
    if param not in config.as_dict() or isinstance(config[param], (str, bool)):
        raise ConfigError(f"--param: {param!r} is not a numeric configuration key")
    start = config.sweep.fmin if start is None else float(start)
    stop = config.sweep.fmax if stop is None else float(stop)
    lo, hi = min(start, stop), max(start, stop)

    n = check_model(model)
    pmap = FlowMap(car_builder(config, param, model), config.solver.steps_per_period)
    r = pmap.iterate(np.zeros(n), start, from_run_periods)
    if r is None:
        raise RunFailed(f"the initial run at {param} = {start:g} failed (non-finite or diverged)")
    pad = margin * (hi - lo)
    br = continue_periodic(pmap, r[0], start, p_min=lo - pad, p_max=hi + pad, k=k, ds=ds, ds_max=ds_max,
                           max_points=max_points, tol=tol, direction=1.0 if stop >= start else -1.0, refine=refine)
    return Branch(param, br.k, br.p, br.x, br.multipliers, br.stable, br.amplitude, br.bifurcations, br.success,
                  br.message)


@dataclass
class ContinuationStudy:
    """What ``ridechaos continue`` computes: the period-k branch, optionally the period-2k branch switched onto
    at its first period doubling, and optionally the up/down sweep over the branch's range (for the figure)."""

    branch: Branch
    switched: Branch | None = None
    sweep: object | None = None

    @property
    def success(self) -> bool:
        return self.branch.success

    def summary(self) -> dict:
        s = self.branch.summary()
        if self.switched is not None:
            s["switched"] = self.switched.summary()
        return s

    def to_dataset(self):
        return self.branch.to_dataset()


def continuation_study(config: Config, *, param: str = "road.frequency", start: float | None = None,
                       stop: float | None = None, k: int = 1, switch: bool = False,
                       with_sweep: bool = False, model: str = "halfcar") -> ContinuationStudy:
    """:func:`continue_orbits` of ``model`` from ``start`` to ``stop`` (default sweep.fmin, sweep.fmax); with
    ``switch`` the period-2k branch born at the first period doubling (:func:`switch_period_doubling`, over the
    branch's range); with ``with_sweep`` the half car's up/down sweep over that range.  Raises
    :class:`RunFailed` when the first run fails, :class:`ConfigError` for a bad request."""
    import math

    check_model(model)
    if with_sweep and model != "halfcar":
        raise ConfigError("--with-sweep: the sweep runs the half car; not with --model fullcar")
    if k < 1:
        raise ConfigError(f"--k: must be >= 1, got {k!r}")
    for name, v in (("--start", start), ("--stop", stop)):
        if v is not None and not math.isfinite(v):
            raise ConfigError(f"{name}: must be finite, got {v!r}")
    lo = config.sweep.fmin if start is None else start
    hi = config.sweep.fmax if stop is None else stop
    if lo == hi:
        raise ConfigError(f"--start/--stop: the range is empty (both {lo!r}); give two different values")
    br = continue_orbits(config, param=param, start=start, stop=stop, k=k, model=model)
    study = ContinuationStudy(br)
    lo, hi = (sorted((float(br.p.min()), float(br.p.max()))) if br.p.size else (lo, hi))
    pds = [b for b in br.bifurcations if b.kind == "period-doubling"]
    if switch and pds:
        study.switched = switch_period_doubling(car_builder(config, param, model), br, pds[0],
                                                steps_per_period=config.solver.steps_per_period, p_min=lo, p_max=hi)
    if with_sweep:
        from .sweep import sweep

        study.sweep = sweep(config.replace({"sweep.fmin": lo, "sweep.fmax": hi}), param=param)
    return study


def switch_period_doubling(build, branch: Branch, bifurcation: Bifurcation, *,
                           steps_per_period: int | None = None, p_min: float, p_max: float, eps: float = 1e-3,
                           ds: float = 0.005, ds_max: float = 0.05, max_points: int = 500,
                           tol: float = 1e-10, refine: bool = True) -> Branch:
    """Branch switching at a period doubling onto the period-2k branch.

    At the branch point nearest the bifurcation on each side, the period-2k orbit is sought by
    Newton from x +- e |x| v for e = eps, 10 eps, ..., 300 eps (the new orbit's distance grows
    like the square root of the distance to the bifurcation), v the eigenvector of the multiplier
    nearest -1; then from where a trajectory started there settles after SETTLE_PERIODS periods
    (a supercritical doubling's stable period-2k orbit); the first guess
    that converges to an orbit that is not the period-k orbit starts the continuation of the
    period-2k branch, away from the bifurcation.  ``build`` as in ``continue_periodic``.
    """
    pmap = _as_map(build, steps_per_period)
    k = branch.k
    n = branch.x.shape[1]
    i0 = bifurcation.index
    doubled = _Problem(pmap, 2 * k, bifurcation.p)
    for i, side in ((i0 + 1, 1.0), (i0, -1.0)):
        if not 0 <= i < branch.p.size:
            continue
        p = float(branch.p[i])
        r = pmap.iterate(branch.x[i], p, k, True)
        if r is None:
            continue
        w, V = np.linalg.eig(r[1])
        v = np.real(V[:, np.argmin(np.abs(w + 1))])
        v /= np.linalg.norm(v)
        size = max(np.linalg.norm(branch.x[i]), 1e-6)
        guesses = [branch.x[i] + s * size * e * v for e in (eps, 10 * eps, 30 * eps, 100 * eps, 300 * eps)
                   for s in (1.0, -1.0)]
        for s in (1.0, -1.0):  # a supercritical doubling: the period-2k orbit attracts the unstable side
            settled = pmap.iterate(branch.x[i] + s * size * eps * v, p, SETTLE_PERIODS * k)
            if settled is not None:
                guesses.append(settled[0])
        for guess in guesses:
            x2 = doubled.newton(guess, p, tol)
            if x2 is None:
                continue
            once = pmap.iterate(x2, p, k)
            if once is None or np.max(np.abs(once[0] - x2)) <= 1e3 * tol:  # fell back onto the period-k orbit
                continue
            direction = side if p != bifurcation.p else 1.0
            new = continue_periodic(pmap, x2, p, p_min=p_min, p_max=p_max, k=2 * k, ds=ds, ds_max=ds_max,
                                    max_points=max_points, tol=tol, direction=direction, refine=refine)
            return Branch(branch.param, new.k, new.p, new.x, new.multipliers, new.stable, new.amplitude,
                          new.bifurcations, new.success, new.message)
    return Branch(branch.param, 2 * k, np.empty(0), np.empty((0, n)), np.empty((0, n), complex), np.empty(0, bool),
                  np.empty(0), [], False, f"no period-{2 * k} orbit found near p = {bifurcation.p:.6g}")


#: The plants ``continue`` and ``curves`` take (``--model``) and their state counts.
MODELS = {"halfcar": 8, "fullcar": 14}


def check_model(model: str) -> int:
    """The state count of ``model``; ConfigError for an unknown name."""
    if model not in MODELS:
        raise ConfigError(f"--model: {model!r} is not one of {', '.join(MODELS)}")
    return MODELS[model]


def model_builder(config: Config, keys, model: str = "halfcar"):
    """``build(p) -> (system, period)`` for the half car (or the 7-DOF full car) with ``keys[i] = p[i]``.

    For road keys only the half car's road is rebuilt (its packed parameters and static equilibrium do not
    depend on it): a corrector step builds three cars, which otherwise cost about as much as the variational
    period map itself.  The full car is rebuilt every time (its right track's shift is a fraction of the period).
    """
    import dataclasses

    from ..models.halfcar import HalfCar
    from ..roads import make_road

    check_model(model)
    keys = tuple(keys)
    if model == "fullcar":
        from ..models.fullcar import FullCar

        def make(cfg):
            m = FullCar.from_config(cfg)
            return m.system(), m.road.period
    else:
        base = HalfCar.from_config(config) if all(k.startswith("road.") for k in keys) else None

        def make(cfg):
            m = HalfCar.from_config(cfg) if base is None else dataclasses.replace(base, config=cfg,
                                                                                 road=make_road(cfg))
            return m.system, m.road.period

    def build(p):
        p = np.atleast_1d(p)
        system, T = make(config.replace({k: float(v) for k, v in zip(keys, p)}))
        if T is None:
            raise ConfigError(f"road.kind: continuation needs a periodic road, got {config.road.kind!r}")
        return system, T

    return build


def car_builder(config: Config, param: str, model: str = "halfcar"):
    """``build(p) -> (system, period)`` for the half car (or ``model``) with ``param = p``
    (:func:`model_builder` for one key)."""
    build2 = model_builder(config, (param,), model)
    return lambda p: build2(np.array([float(p)]))
