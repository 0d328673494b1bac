"""Periodic orbits of the forced car: shooting on the stroboscopic map, Floquet multipliers, UPOs.

A period-k orbit of a T-periodically forced system is a fixed point of the
k-th iterate of the stroboscopic map P (the flow over one forcing period T,
from phase 0):  G(x) = P^k(x) - x = 0.  Newton's method uses the monodromy
matrix M = dP^k/dx from the variational equations (the same tangent system
as the Lyapunov exponents, integrated with V(0) = I):

    (M - I) dx = -G(x),     x <- x + s dx   (s halved until |G| decreases).

The Floquet multipliers of the orbit are the eigenvalues of M; it is stable
when all lie inside the unit circle.  A multiplier leaving through +1 marks a
fold (saddle-node: the jumps of the sweeps), through -1 a period doubling,
a complex pair a Neimark-Sacker bifurcation.

Note: the map is the integrator's (RK4 with solver.steps_per_period steps per
period), so Newton converges to the orbit of the discretised flow, within the
integrator's O(h^4) of the exact orbit.

Unstable periodic orbits (UPOs) inside a chaotic attractor are found by
starting Newton from near-recurrences s_{i+k} ~ s_i of a chaotic run's
stroboscopic samples (Lathrop & Kostelich 1989).

References
----------
T. S. Parker, L. O. Chua, Practical Numerical Algorithms for Chaotic Systems, Springer (1989), ch. 5.
D. P. Lathrop, E. J. Kostelich, "Characterization of an experimental strange attractor by periodic orbits",
Phys. Rev. A 40 (1989) 4028, doi:10.1103/PhysRevA.40.4028.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, ConfigError
from ..integrate.observers import Recorder
from ..integrate.rk import integrate_fixed
from ..integrate.tableau import RK4
from .lyapunov import tangent_system

__all__ = ["PeriodicOrbit", "RunFailed", "find_periodic_orbit", "find_upos", "floquet", "flow_map", "newton_fixed_point",
           "shoot"]

#: Newton iteration limit, and the largest number of step halvings of the line search.
MAX_NEWTON = 40
MAX_HALVINGS = 30


@dataclass(frozen=True)
class PeriodicOrbit:
    """A period-k orbit of the stroboscopic map.

    Attributes
    ----------
    x0 : (n,) array
        State on the orbit at phase 0 (t = 0 mod T).
    k : int
        Period in forcing periods.
    period_s : float
        k T [s].
    residual : float
        max |P^k(x0) - x0| (in the states' SI units).
    iterations : int
        Newton iterations used.
    multipliers : (n,) complex array
        Floquet multipliers, largest modulus first.
    stable : bool
        All multipliers inside the unit circle.
    success : bool
        Newton converged (residual <= tol).
    message : str
    """

    x0: np.ndarray
    k: int
    period_s: float
    residual: float
    iterations: int
    multipliers: np.ndarray
    stable: bool
    success: bool
    message: str

    @property
    def unstable_multipliers(self) -> np.ndarray:
        return self.multipliers[np.abs(self.multipliers) > 1]

    def summary(self) -> dict:
        return {"k": self.k, "period_s": self.period_s, "x0": [float(v) for v in self.x0],
                "residual": self.residual, "iterations": self.iterations,
                "multipliers": [[float(z.real), float(z.imag)] for z in self.multipliers],
                "max_abs_multiplier": float(np.max(np.abs(self.multipliers))) if self.multipliers.size else None,
                "stable": self.stable, "success": self.success, "message": self.message}

    def to_dataset(self):
        import xarray as xr

        return xr.Dataset(
            {"x0": ("state", self.x0), "multiplier_real": ("index", self.multipliers.real),
             "multiplier_imag": ("index", self.multipliers.imag)},
            attrs={"k": self.k, "period_s": self.period_s, "residual": self.residual, "stable": int(self.stable),
                   "success": int(self.success), "message": self.message})


class RunFailed(RuntimeError, ArithmeticError):
    """The run an orbit search starts from failed (non-finite or diverged): a numerical failure, not bad input.

    Also an ArithmeticError, so that a caller without its own handler (the CLI's generic one for failed
    computations) reports it as a failure (exit 1), never as bad input (exit 2) or a traceback."""


#: Relative step of the central-difference monodromy (systems without an analytic Jacobian): the truncation
#: error ~ eps^2 and the rounding error ~ 1e-16 / eps balance near 1e-5 (M to ~1e-10 relative).
EPS_MONODROMY = 1e-5


def has_variational(system: tuple) -> bool:
    """True when the registered system of ``system`` has an analytic Jacobian (or a tangent form), so that its
    monodromy comes from the variational equations."""
    from ..integrate.plugins import _SYSTEMS, _no_jacobian, _no_tangent

    spec = _SYSTEMS.get(system[0].dtype.names[0])
    return spec is None or spec.jacobian is not _no_jacobian or spec.tangent is not _no_tangent


def difference_monodromy(system: tuple, x: np.ndarray, *, t0: float, h: float, n_steps: int):
    """(x_end, M, status) of ``n_steps`` RK4 steps, M by central differences of the map (2 n runs)."""
    n = x.size
    xe, _, st = flow_map(system, x, t0=t0, h=h, n_steps=n_steps, monodromy=False)
    if not st.success:
        return xe, None, st
    M = np.empty((n, n))
    for j in range(n):
        e = EPS_MONODROMY * max(1.0, abs(float(x[j])))
        xp, xm = np.array(x, dtype=np.float64), np.array(x, dtype=np.float64)
        xp[j] += e
        xm[j] -= e
        ap, _, sp = flow_map(system, xp, t0=t0, h=h, n_steps=n_steps, monodromy=False)
        am, _, sm = flow_map(system, xm, t0=t0, h=h, n_steps=n_steps, monodromy=False)
        if not (sp.success and sm.success):
            return xe, None, sp if not sp.success else sm
        M[:, j] = (ap - am) / (2 * e)
    return xe, M, st


def flow_map(system: tuple, x: np.ndarray, *, t0: float, h: float, n_steps: int, monodromy: bool):
    """Integrate ``n_steps`` RK4 steps from ``x`` at ``t0``; returns (x_end, M or None, status).

    The monodromy M = d x_end / d x comes from the variational equations where the system has a Jacobian,
    otherwise from central differences of the map (2 n runs, steps ``EPS_MONODROMY`` max(1, |x_j|)): the
    derivative of the same discrete RK4 map either way."""
    n = x.size
    if monodromy and not has_variational(system):
        return difference_monodromy(system, x, t0=t0, h=h, n_steps=n_steps)
    if monodromy:
        y = np.concatenate([x, np.eye(n).ravel()])  # tangent vectors v_j = e_j (rows of I, stored contiguously)
        st = integrate_fixed(tangent_system(system, n), Recorder(n_states=n * (n + 1)).state, RK4, y, t0, h, n_steps)
        M = y[n:].reshape(n, n).T  # column j = dx(T)/dx_j
        return y[:n].copy(), M, st
    y = np.array(x, dtype=np.float64)
    st = integrate_fixed(system, Recorder(n_states=n).state, RK4, y, t0, h, n_steps)
    return y, None, st


def _multipliers(M: np.ndarray) -> np.ndarray:
    mu = np.linalg.eigvals(M)
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def newton_fixed_point(iterate, x_guess: np.ndarray, *, tol: float, max_iter: int = MAX_NEWTON):
    """Damped Newton for G(x) = F(x) - x = 0, backtracking on max |G|.

    ``iterate(x, jac) -> (F(x), dF/dx or None)``, or None where F cannot be evaluated (the flow failed).
    Returns ``(x, residual, M, iterations, message)``: M = dF/dx at the returned x, ``message`` empty on
    convergence.
    """
    x = np.array(x_guess, dtype=np.float64)
    n = x.size
    res = math.inf
    M = np.eye(n)
    for it in range(max_iter + 1):
        r = iterate(x, True)
        if r is None or not np.all(np.isfinite(r[1])):
            return x, math.inf, None, it, "the map could not be evaluated (the flow failed)"
        G = r[0] - x
        M = r[1]
        res = float(np.max(np.abs(G)))
        if res <= tol:
            return x, res, M, it, ""
        if it == max_iter:
            break
        try:
            dx = np.linalg.solve(M - np.eye(n), -G)
        except np.linalg.LinAlgError:
            break
        s = 1.0
        for _ in range(MAX_HALVINGS):
            rt = iterate(x + s * dx, False)
            if rt is not None and np.max(np.abs(rt[0] - x - s * dx)) < res:
                break
            s *= 0.5
        x = x + s * dx
    return x, res, M, max_iter, f"Newton did not converge: residual {res:.3g} > tol {tol:.3g}"


def shoot(system: tuple, x_guess: np.ndarray, *, period: float, steps_per_period: int, k: int = 1,
          tol: float = 1e-10, max_iter: int = MAX_NEWTON) -> PeriodicOrbit:
    """Newton shooting for a period-k orbit of any registered T-periodic system with a Jacobian."""
    if k < 1:
        raise ConfigError(f"k: must be >= 1, got {k!r}")
    h = period / steps_per_period
    failed = []

    def iterate(x, jac):
        xe, M, st = flow_map(system, x, t0=0.0, h=h, n_steps=k * steps_per_period, monodromy=jac)
        if not st.success:
            failed.append(st)
        return (xe, M) if st.success else None

    x, res, M, it, message = newton_fixed_point(iterate, x_guess, tol=tol, max_iter=max_iter)
    n = x.size
    if M is None:  # the flow from the current iterate failed (non-finite or diverged)
        if failed:
            message = f"{message}: {failed[-1].message} at t = {failed[-1].t_end:.4g} s"
        return PeriodicOrbit(x, k, k * period, math.inf, it, np.full(n, np.nan + 0j), False, False, message)
    mu = _multipliers(M)
    return PeriodicOrbit(x, k, k * period, res, it, mu, bool(np.all(np.abs(mu) < 1)), not message,
                         message or "converged")


def _car(config: Config):
    from ..models.halfcar import HalfCar

    model = HalfCar.from_config(config)
    if model.road.period is None:
        raise ConfigError(f"road.kind: periodic orbits need a periodic road, got {config.road.kind!r}")
    return model


def find_periodic_orbit(config: Config, *, k: int = 1, guess: np.ndarray | None = None,
                        from_run_periods: int = 200, tol: float = 1e-10,
                        shooting_fails: bool = True) -> PeriodicOrbit:
    """A period-k orbit of the car: Newton from ``guess``, or from the end of a run of ``from_run_periods``.

    Returns an orbit with ``success`` False when Newton does not converge.  Raises :class:`RunFailed` (a
    numerical failure, not bad input) when the flow becomes non-finite or diverges: in the initial run, or
    from the guess or a Newton iterate (where the map cannot be evaluated; ``shooting_fails`` False: then an
    orbit with ``success`` False instead, the search having found none).
    """
    model = _car(config)
    T = model.road.period
    spp = config.solver.steps_per_period
    if guess is None:
        x, _, st = flow_map(model.system, np.zeros(8), t0=0.0, h=T / spp, n_steps=from_run_periods * spp,
                            monodromy=False)
        if not st.success:
            raise RunFailed(f"the initial run failed: {st.message} at t = {st.t_end:.4g} s")
        guess = x
    orb = shoot(model.system, np.asarray(guess, dtype=float), period=T, steps_per_period=spp, k=k, tol=tol)
    if not orb.success and not math.isfinite(orb.residual) and shooting_fails:  # a flow it could not integrate
        raise RunFailed(f"shooting for a period-{k} orbit failed: {orb.message}")
    return orb


def floquet(config: Config, x0: np.ndarray, *, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Floquet multipliers (largest modulus first) and monodromy matrix of the k-period map at ``x0``.

    Raises :class:`RunFailed` when the flow from ``x0`` becomes non-finite or diverges.
    """
    model = _car(config)
    T = model.road.period
    spp = config.solver.steps_per_period
    _, M, st = flow_map(model.system, np.asarray(x0, dtype=float), t0=0.0, h=T / spp, n_steps=k * spp,
                        monodromy=True)
    if not st.success:
        raise RunFailed(f"the flow from x0 failed: {st.message} at t = {st.t_end:.4g} s")
    return _multipliers(M), M


def find_upos(config: Config, *, periods_max: int = 2, transient_periods: int = 200, sample_periods: int = 2000,
              candidates: int = 20, tol: float = 1e-10) -> list[PeriodicOrbit]:
    """Distinct unstable period-k orbits (k = 1..periods_max) from near-recurrences of a chaotic run.

    The stroboscopic samples of the run are scaled by their spread; for each k the ``candidates``
    closest recurrences |s_{i+k} - s_i| start Newton; converged orbits with a multiplier outside
    the unit circle, distinct from those found (and from the lower-k orbits they repeat), are kept.
    """
    if periods_max < 1 or transient_periods < 0 or sample_periods < 10:
        raise ConfigError("--max-period/--transient/--periods: need k >= 1, transient >= 0, periods >= 10")
    model = _car(config)
    T = model.road.period
    spp = config.solver.steps_per_period
    x, _, st = flow_map(model.system, np.zeros(8), t0=0.0, h=T / spp, n_steps=transient_periods * spp,
                        monodromy=False)
    if not st.success:
        raise RunFailed(f"the transient run failed: {st.message} at t = {st.t_end:.4g} s")
    rec = Recorder(n_states=8, strobe_t0=0.0, strobe_period=T, strobe_count=sample_periods + 1)
    st = integrate_fixed(model.system, rec.state, RK4, x, 0.0, T / spp, sample_periods * spp)
    if not st.success:
        raise RunFailed(f"the sampling run failed: {st.message} at t = {st.t_end:.4g} s")
    s = rec.strobe()[1]
    scale = np.maximum(np.ptp(s, axis=0), 1e-12)
    found: list[PeriodicOrbit] = []
    for k in range(1, periods_max + 1):
        d = np.max(np.abs(s[k:] - s[:-k]) / scale, axis=1)
        for i in np.argsort(d)[:candidates]:
            orb = shoot(model.system, s[i], period=T, steps_per_period=spp, k=k, tol=tol)
            if not orb.success or orb.stable:
                continue
            if any(_same_orbit(orb, other, model.system, T, spp, scale) for other in found):
                continue
            found.append(orb)
    return found


def _same_orbit(a: PeriodicOrbit, b: PeriodicOrbit, system, T, spp, scale) -> bool:
    """a lies on b's orbit (any of b's k points), or on an orbit whose period divides a's."""
    if a.k % b.k:
        return False
    x = b.x0.copy()
    for _ in range(b.k):
        if np.max(np.abs(a.x0 - x) / scale) < 1e-6:
            return True
        x, _, _ = flow_map(system, x, t0=0.0, h=T / spp, n_steps=spp, monodromy=False)
    return False
