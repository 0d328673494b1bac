"""Lyapunov exponents: variational equations with Benettin's QR method, and a two-trajectory check.

The tangent (variational) system of dy/dt = f(t, y) carries k tangent vectors
V = [v_1 ... v_k] with dV/dt = J(t, y) V, J = df/dy the system's analytic
Jacobian.  Every ``renorm_steps`` steps the vectors are re-orthonormalised by
modified Gram-Schmidt, V = Q R; the exponents are

    lambda_i = lim (1 / (t - t_s)) sum log R_ii        [1/s]

(Benettin et al. 1980).  The confidence band is a batch-means 95 % interval:
the increments are split into ``n_batches`` consecutive blocks, lambda_b per
block, mean +- t_{0.975, B-1} s_b / sqrt(B).

Non-smooth contact: the unilateral tire force N = max(-(k zeta + c zeta'), 0)
is continuous across lift-off and touch-down, so the vector field is
continuous and the saltation matrix at a switch is the identity: the
variational equations with the one-sided Jacobian (tire rows zero while the
wheel is airborne) are exact between and across switches.  Grazing contacts
(switching with zero normal velocity) are measure-zero events that this does
not treat specially.

The two-trajectory estimate integrates a copy displaced by d0 and rescales the
separation to d0 every ``renorm_steps`` steps (Wolf et al. 1985), an
independent check of the largest exponent.

References
----------
G. Benettin, L. Galgani, A. Giorgilli, J.-M. Strelcyn, "Lyapunov characteristic exponents for smooth
dynamical systems and for Hamiltonian systems; a method for computing all of them", Meccanica 15 (1980)
9-20, doi:10.1007/BF02128236.
A. Wolf, J. B. Swift, H. L. Swinney, J. A. Vastano, "Determining Lyapunov exponents from a time series",
Physica D 16 (1985) 285-317, doi:10.1016/0167-2789(85)90011-9.
R. I. Leine, H. Nijmeijer, Dynamics and Bifurcations of Non-Smooth Mechanical Systems, Springer (2004),
ch. 2 (saltation matrices).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..config import Config, ConfigError
from ..models import halfcar as hc
from ..integrate import pieces
from ..integrate.observers import Recorder
from ..integrate.plugins import register_observer, register_system, rhs_of, tangent_of
from ..integrate.registers import CONTRACT, integrate_registers, register_dense_steps, register_registers
from ..integrate.rk import STATE_CHANGED, STATUS_DEGENERATE, STATUS_DIVERGED, integrate_fixed
from ..integrate.tableau import RK4, ButcherTableau

__all__ = ["LyapunovResult", "lyapunov", "lyapunov_spectrum", "lyapunov_two_trajectory", "tangent_system"]

#: Number of consecutive blocks of the batch-means confidence interval.
N_BATCHES = 10
#: Initial separation of the two-trajectory method (Euclidean norm of the state difference).
PAIR_SEPARATION = 1e-8


# --- the tangent system --------------------------------------------------------------


@njit(inline="always")
def _tangent_rhs(t, y, system, out):
    """y = [x (n), v_1 (n), ..., v_k (n)]: dx/dt = f(t, x), dv/dt = J(t, x) v."""
    tangent_of(system[1], t, y, out, system[2])


TANGENT = register_system("tangent", _tangent_rhs)


def tangent_system(base: tuple, n: int) -> tuple:
    """The variational system of ``base`` (a registered system with a Jacobian) of dimension ``n``."""
    return (TANGENT.tag, base, np.empty((n, n)))


@njit(inline="always")
def _pair_rhs(t, y, system, out):
    """y = [x (n), x~ (n)]: both copies of the base system."""
    base = system[1]
    n = y.shape[0] // 2
    rhs_of(base, t, y[:n], out[:n])
    rhs_of(base, t, y[n:], out[n:])


PAIR = register_system("pair", _pair_rhs)

# QR observer state: ip = [n, k, every, counter, count, cap], fp = [bound, log R (cap, k) ..., times (cap)]
Q_N, Q_K, Q_EVERY, Q_COUNTER, Q_COUNT, Q_CAP, Q_MODE, Q_ISIZE = range(8)
MODE_QR = 0
MODE_PAIR = 1


@njit(inline="always")
def _renormalise(ostate, system, t0, h, y0, y1, K, P):
    """Every ``every`` steps: Gram-Schmidt of the tangent vectors (or rescale the pair), log-growth kept."""
    ip = ostate[1]
    fp = ostate[2]
    n = ip[Q_N]
    bound = fp[0]
    for m in range(n):
        if abs(y1[m]) > bound:
            return STATUS_DIVERGED
    ip[Q_COUNTER] += 1
    if ip[Q_COUNTER] < ip[Q_EVERY]:
        return 0
    ip[Q_COUNTER] = 0
    c = ip[Q_COUNT]
    if c >= ip[Q_CAP]:
        return 0
    k = ip[Q_K]
    base = 1 + c * k
    if ip[Q_MODE] == MODE_PAIR:
        d = 0.0
        for m in range(n):
            d += (y1[n + m] - y1[m]) ** 2
        d = math.sqrt(d)
        if d == 0.0:
            return STATUS_DEGENERATE
        fp[base] = math.log(d / PAIR_SEPARATION)
        s = PAIR_SEPARATION / d
        for m in range(n):
            y1[n + m] = y1[m] + s * (y1[n + m] - y1[m])
    else:
        for v in range(k):  # modified Gram-Schmidt
            o = n + v * n
            for u in range(v):
                q = n + u * n
                dot = 0.0
                for m in range(n):
                    dot += y1[o + m] * y1[q + m]
                for m in range(n):
                    y1[o + m] -= dot * y1[q + m]
            nrm = 0.0
            for m in range(n):
                nrm += y1[o + m] * y1[o + m]
            nrm = math.sqrt(nrm)
            if nrm == 0.0:
                return STATUS_DEGENERATE
            fp[base + v] = math.log(nrm)
            for m in range(n):
                y1[o + m] /= nrm
    fp[1 + ip[Q_CAP] * k + c] = t0 + h
    ip[Q_COUNT] = c + 1
    return STATE_CHANGED


RENORM = register_observer("renormalise", _renormalise)


@njit(inline="always")
def _renormalise_dense(ostate, t0, h):
    """The renormalisation reads the step's end only, never the stages."""
    return False


register_dense_steps(RENORM, _renormalise_dense)


# --- register forms (solver.trajectory = "fast"): the half car with one tangent vector, and its pair ---------

def _on_half_car(system, y) -> bool:
    """The register forms below cover a tangent or pair system whose base is the passive half car, 16 states."""
    return y.shape[0] == 16 and system[1][0].dtype.names == hc.PASSIVE.tag.dtype.names


@njit(inline="always", fastmath=CONTRACT)
def _base_prepare(system):
    return hc.prepare_registers(system[1])


@njit(inline="always", fastmath=CONTRACT)
def _pair_registers(q, y, F, variant):
    """Both copies of the half car, on the same road."""
    return hc.rhs_registers(q, y[0:8], F, variant) + hc.rhs_registers(q, y[8:16], F, variant)


def _base_variant(system) -> int:
    return hc.variant_registers(system[1])


register_registers(TANGENT, 16, _base_prepare, hc.forcing_registers, hc.tangent_registers, variant=_base_variant,
                   accepts=_on_half_car)
register_registers(PAIR, 16, _base_prepare, hc.forcing_registers, _pair_registers, variant=_base_variant,
                   accepts=_on_half_car)


@dataclass(frozen=True)
class LyapunovResult:
    """Lyapunov exponents and their convergence.

    Attributes
    ----------
    exponents : (k,) array [1/s], largest first
    band : (k, 2) array [1/s]
        95 % batch-means confidence interval of each exponent.
    running_time : (m,) array [s]
        Times of the re-orthonormalisations (from the start of the measurement).
    running : (m, k) array [1/s]
        Running estimates at those times.
    method : str
        ``"variational"`` (Benettin QR) or ``"two-trajectory"``.
    success : bool
    message : str
    """

    exponents: np.ndarray
    band: np.ndarray
    running_time: np.ndarray
    running: np.ndarray
    method: str
    success: bool
    message: str

    def summary(self) -> dict:
        return {"exponents": [float(x) for x in self.exponents], "band": self.band.tolist(),
                "method": self.method, "units": "1/s", "success": self.success, "message": self.message}

    def to_dataset(self):
        import xarray as xr

        k = self.exponents.size
        return xr.Dataset(
            {
                "exponent": ("index", self.exponents, {"units": "1/s", "long_name": "Lyapunov exponent"}),
                "band_low": ("index", self.band[:, 0], {"units": "1/s", "long_name": "95 % interval, low"}),
                "band_high": ("index", self.band[:, 1], {"units": "1/s", "long_name": "95 % interval, high"}),
                "running": (("renormalisation", "index"), self.running,
                            {"units": "1/s", "long_name": "running estimate"}),
            },
            coords={"index": np.arange(1, k + 1),
                    "running_time": ("renormalisation", self.running_time, {"units": "s"})},
            attrs={"method": self.method, "success": int(self.success), "message": self.message},
        )


def _estimates(logs: np.ndarray, times: np.ndarray, t_start: float) -> tuple:
    """Exponents, batch-means band and running estimates from the log-growth increments."""
    from scipy.stats import t as student

    span = times - t_start
    running = np.cumsum(logs, axis=0) / span[:, None]
    exps = running[-1]
    m = logs.shape[0]
    edges = np.linspace(0, m, N_BATCHES + 1).astype(int)
    prev_t = np.concatenate([[t_start], times[:-1]])
    blocks = np.array([logs[a:b].sum(axis=0) / (times[b - 1] - prev_t[a]) for a, b in zip(edges[:-1], edges[1:])])
    half = student.ppf(0.975, N_BATCHES - 1) * blocks.std(axis=0, ddof=1) / math.sqrt(N_BATCHES)
    order = np.argsort(-exps, kind="stable")
    band = np.column_stack([exps - half, exps + half])
    return exps[order], band[order], running[:, order]


def _renorm_state(mode, n, k, n_steps, renorm_steps, bound):
    """The observer state of :func:`_renormalise`: (tag, ip, fp), log-growths and times kept in fp."""
    cap = n_steps // renorm_steps
    ip = np.zeros(Q_ISIZE, dtype=np.int64)
    ip[[Q_N, Q_K, Q_EVERY, Q_CAP, Q_MODE]] = n, k, renorm_steps, cap, mode
    fp = np.zeros(1 + cap * k + cap)
    fp[0] = bound
    return (RENORM.tag, ip, fp)


def _renorm_results(ostate, k):
    ip, fp = ostate[1], ostate[2]
    cap = int(ip[Q_CAP])
    c = int(ip[Q_COUNT])
    return fp[1:1 + cap * k].reshape(cap, k)[:c], fp[1 + cap * k:][:c]


def _check_periods(transient_periods: int, periods: int, renorm_periods: int = 1) -> None:
    if transient_periods < 0:
        raise ConfigError(f"--transient: must be >= 0, got {transient_periods!r}")
    if periods < 1:
        raise ConfigError(f"--periods: must be >= 1, got {periods!r}")
    if renorm_periods < 1:
        raise ConfigError(f"renorm_periods: must be >= 1, got {renorm_periods!r}")


def _check(n_steps, renorm_steps):
    if renorm_steps < 1:
        raise ConfigError(f"renorm_steps: must be >= 1, got {renorm_steps!r}")
    if n_steps < N_BATCHES * renorm_steps:
        raise ConfigError(f"n_steps: need at least {N_BATCHES} renormalisations ({N_BATCHES * renorm_steps} steps), "
                          f"got {n_steps!r}")


def _measure(system, x0, make_y, mode, k, method, *, h, n_steps, renorm_steps, t0, transient_steps, bound,
             tableau, key, checkpoint, checkpoint_every_s, integrate=None) -> LyapunovResult:
    """Transient from ``x0`` (phase 0), then the renormalised run of ``system`` from ``make_y(x)`` (phase 1),
    both in pieces with a checkpoint (:mod:`ridechaos.integrate.pieces`), by ``integrate`` (None: the
    reference kernel)."""
    n = x0.size
    x = x0.copy()
    y = make_y(x)
    obs = _renorm_state(mode, n, k, n_steps, renorm_steps, bound)
    run = pieces.Resumable(checkpoint, key, checkpoint_every_s)
    seg0 = run.segment("transient", system[1], Recorder(n_states=n, bound=bound).state, x)  # the base system
    seg1 = run.segment("measure", system, obs, y)
    run.resume()
    t_start = t0 + transient_steps * h if transient_steps > 0 else t0
    if run.phase == 0:
        if transient_steps > 0:  # the first transient_steps steps are dropped
            st = pieces.run_fixed(seg0, tableau, t0, h, transient_steps, run, integrate=integrate)
            if not st.success:
                run.finish()
                return _failed(k, method, f"transient: {st.message} at t = {st.t_end:.6g} s")
        y[:] = make_y(x)
        run.phase = 1
    status = pieces.run_fixed(seg1, tableau, t_start, h, n_steps, run, integrate=integrate)
    run.finish()
    logs, times = _renorm_results(obs, k)
    if not status.success or logs.shape[0] < N_BATCHES:
        return _failed(k, method, f"{status.message} at t = {status.t_end:.6g} s")
    exps, band, running = _estimates(logs, times, t_start)
    return LyapunovResult(exps, band, times - t_start, running, method, True, "completed")


def lyapunov_spectrum(system: tuple, y0: np.ndarray, *, n_exponents: int, h: float, n_steps: int,
                      renorm_steps: int, t0: float = 0.0, transient_steps: int = 0, bound: float = math.inf,
                      tableau: ButcherTableau = RK4, seed: int = 0, checkpoint: str | None = None,
                      checkpoint_every_s: float = 2.0, integrate=None) -> LyapunovResult:
    """The ``n_exponents`` largest Lyapunov exponents of a registered system with a Jacobian.

    Parameters
    ----------
    system : tuple
        A registered system (:mod:`ridechaos.integrate.plugins`) with an analytic Jacobian.
    y0 : (n,) array
        Initial state; the first ``transient_steps`` steps are discarded.
    n_exponents : int, 1 <= n_exponents <= n
    h : float
        Fixed step [s].
    n_steps : int
        Steps of the measurement (after the transient).
    renorm_steps : int
        Steps between re-orthonormalisations (at least 10 renormalisations in all).
    t0 : float
        Initial time [s].
    bound : float
        Divergence bound on |state|.
    seed : int
        Seed of the random orthonormal initial tangent vectors.
    checkpoint : str, optional
        A file where the transient and the measurement save their state between pieces (at most every
        ``checkpoint_every_s`` seconds of wall time; <= 0: between every two pieces); a run with the same
        inputs (system arrays included) resumes from it, bit-identical; removed at the end.
    integrate : callable, optional
        The fixed-step integrator (:func:`~ridechaos.integrate.rk.integrate_fixed`, the default, or
        :func:`~ridechaos.integrate.registers.integrate_registers`: the register kernel where the system has a
        register form, here the half car with one tangent vector).

    Returns
    -------
    LyapunovResult
    """
    y0 = np.ascontiguousarray(y0, dtype=np.float64)
    n = y0.size
    if not 1 <= n_exponents <= n:
        raise ConfigError(f"n_exponents: must lie in 1..{n}, got {n_exponents!r}")
    _check(n_steps, renorm_steps)
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(n, n)))
    v = q[:, :n_exponents].T.ravel()
    key = "" if checkpoint is None else pieces.run_key("lyapunov_spectrum", system, y0, n_exponents, h, n_steps,
                                                       renorm_steps, t0, transient_steps, bound, tableau.name,
                                                       tableau.A, tableau.b, seed, *_kernel_key(integrate))
    return _measure(tangent_system(system, n), y0, lambda x: np.concatenate([x, v]), MODE_QR, n_exponents,
                    "variational", h=h, n_steps=n_steps, renorm_steps=renorm_steps, t0=t0,
                    transient_steps=transient_steps, bound=bound, tableau=tableau, key=key, checkpoint=checkpoint,
                    checkpoint_every_s=checkpoint_every_s, integrate=integrate)


def lyapunov_two_trajectory(system: tuple, y0: np.ndarray, *, h: float, n_steps: int, renorm_steps: int,
                            t0: float = 0.0, transient_steps: int = 0, bound: float = math.inf,
                            tableau: ButcherTableau = RK4, seed: int = 0, checkpoint: str | None = None,
                            checkpoint_every_s: float = 2.0, integrate=None) -> LyapunovResult:
    """Largest exponent from a neighbouring trajectory rescaled to d0 = 1e-8 every ``renorm_steps`` steps.

    ``checkpoint``, ``checkpoint_every_s``, ``integrate``: as in :func:`lyapunov_spectrum`."""
    y0 = np.ascontiguousarray(y0, dtype=np.float64)
    n = y0.size
    _check(n_steps, renorm_steps)
    d = np.random.default_rng(seed).normal(size=n)
    key = "" if checkpoint is None else pieces.run_key("lyapunov_two_trajectory", system, y0, h, n_steps,
                                                       renorm_steps, t0, transient_steps, bound, tableau.name,
                                                       tableau.A, tableau.b, seed, *_kernel_key(integrate))
    return _measure((PAIR.tag, system), y0, lambda x: np.concatenate([x, x + PAIR_SEPARATION * d / np.linalg.norm(d)]),
                    MODE_PAIR, 1, "two-trajectory", h=h, n_steps=n_steps, renorm_steps=renorm_steps, t0=t0,
                    transient_steps=transient_steps, bound=bound, tableau=tableau, key=key, checkpoint=checkpoint,
                    checkpoint_every_s=checkpoint_every_s, integrate=integrate)


def _kernel_key(integrate) -> tuple:
    """What the checkpoint key adds for a kernel other than the reference (the two round differently)."""
    return () if integrate is None or integrate is integrate_fixed else ("fast",)


def _failed(k: int, method: str, message: str) -> LyapunovResult:
    nan = np.full(k, np.nan)
    return LyapunovResult(nan, np.column_stack([nan, nan]), np.empty(0), np.empty((0, k)), method, False, message)


def lyapunov(config: Config, *, spectrum: bool = False, transient_periods: int = 200, periods: int = 1000,
             renorm_periods: int = 1, method: str = "variational", checkpoint: str | None = None,
             checkpoint_every_s: float = 2.0) -> LyapunovResult:
    """Lyapunov exponents of the half car of ``config`` on its periodic road.

    Parameters
    ----------
    config : Config
        RK4 with ``solver.steps_per_period`` steps per forcing period.
    spectrum : bool
        All 8 exponents (True) or the largest only.
    transient_periods, periods : int
        Forcing periods discarded, then measured.
    renorm_periods : int
        Forcing periods between re-orthonormalisations.
    method : str
        ``"variational"`` or ``"two-trajectory"`` (largest exponent only).
    checkpoint : str, optional
        A file where the run saves its state between pieces (the transient and the renormalised run, at most
        every ``checkpoint_every_s`` seconds of wall time; <= 0: between every two pieces).  A rerun of the
        same inputs resumes from it and gives exactly the same exponents and running estimates; a damaged
        one is reported and the run starts over; it is removed when the run ends.
    """
    from ..models.halfcar import HalfCar

    _check_periods(transient_periods, periods, renorm_periods)
    model = HalfCar.from_config(config)
    T = model.road.period
    if T is None:
        raise ConfigError(f"road.kind: the Lyapunov analysis needs a periodic road, got {config.road.kind!r}")
    spp = config.solver.steps_per_period
    h = T / spp
    common = dict(h=h, n_steps=periods * spp, renorm_steps=renorm_periods * spp, transient_steps=transient_periods * spp,
                  bound=config.solver.divergence_bound, checkpoint=checkpoint, checkpoint_every_s=checkpoint_every_s,
                  integrate=integrate_registers if config.solver.trajectory == "fast" else None)
    if method == "two-trajectory":
        if spectrum:
            raise ConfigError("--spectrum: the two-trajectory method gives the largest exponent only")
        return lyapunov_two_trajectory(model.system, np.zeros(8), **common)
    if method != "variational":
        raise ConfigError(f"--method: expected 'variational' or 'two-trajectory', got {method!r}")
    return lyapunov_spectrum(model.system, np.zeros(8), n_exponents=8 if spectrum else 1, **common)
