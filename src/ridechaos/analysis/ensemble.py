"""Batched ensembles: N independent configurations integrated in one compiled call, parallel over cores.

Every member is the passive half car on a periodic road (any set of config keys varied: road
frequency and amplitude, vehicle parameters, ...), run for the same number of forcing periods with
``solver.steps_per_period`` RK4 steps each, from rest.  The members' packed parameters and roads are
stacked into arrays and one ``numba.prange`` loop runs the ordinary stepping kernel
(:func:`ridechaos.integrate.rk.fixed_kernel`) on each row with its own recorder: the stroboscopic
samples and the max |.| / RMS over the last quarter (the window of :func:`ridechaos.simulation.simulate`).
No Python runs per step; per member only the packing (static equilibrium, road) before the call.
A member gives exactly the numbers :func:`~ridechaos.simulation.simulate` gives for its configuration
(the same kernel; tests/test_ensemble.py), whatever the thread count.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numba import prange

from .._jit import njit
from ..config import Config, ConfigError
from ..integrate.observers import (F_NEXT, F_STROBE_T, F_STROBE_T0, F_WIN_T0, F_WIN_T1, Recorder)
from ..integrate.rk import _message, fixed_kernel
from ..integrate.tableau import RK4

__all__ = ["ControlledEnsembleResult", "EnsembleResult", "controlled_ensemble", "ensemble", "grid_updates"]


@njit(parallel=True, cache=True)
def _ensemble_kernel(tag, P, RP, otag, IP, FP, A, b, c, Pm, Y, H, nsteps, WORK, CODES):
    for i in prange(P.shape[0]):
        system = (tag, P[i], RP[i])
        ostate = (otag, IP[i], FP[i])
        code, steps, t_end = fixed_kernel(system, ostate, A, b, c, Pm, Y[i], 0.0, H[i], nsteps, WORK[i], 0, False)
        CODES[i] = code


@njit(parallel=True, cache=True)
def _pair_kernel(ptag, btag, P, RP, rtag, IPR, FPR, A, b, c, Pm, Y2, H, T0, nsteps, WORK, CODES):
    for i in prange(P.shape[0]):
        system = (ptag, (btag, P[i], RP[i]))
        ostate = (rtag, IPR[i], FPR[i])
        code, steps, t_end = fixed_kernel(system, ostate, A, b, c, Pm, Y2[i], T0[i], H[i], nsteps, WORK[i], 0, False)
        CODES[i] = code


def _pair_lle(tag, P, RP, Y, H, t0, spp: int, periods: int, bound: float, seed: int = 0) -> np.ndarray:
    """Largest exponent [1/s] per member: the two-trajectory method of
    :func:`ridechaos.analysis.lyapunov.lyapunov_two_trajectory` (twin at 1e-8, rescaled every period) from
    the states Y at times t0, over ``periods`` periods, all members in one parallel call.  NaN if a pair failed."""
    from .lyapunov import MODE_PAIR, PAIR, PAIR_SEPARATION, Q_CAP, Q_COUNT, Q_EVERY, Q_ISIZE, Q_K, Q_MODE, Q_N, RENORM

    N = P.shape[0]
    d = np.random.default_rng(seed).normal(size=8)
    d *= PAIR_SEPARATION / np.linalg.norm(d)
    Y2 = np.ascontiguousarray(np.concatenate([Y, Y + d], axis=1))
    cap = periods
    IPR = np.zeros((N, Q_ISIZE), dtype=np.int64)
    IPR[:, [Q_N, Q_K, Q_EVERY, Q_CAP, Q_MODE]] = 8, 1, spp, cap, MODE_PAIR
    FPR = np.zeros((N, 1 + 2 * cap))
    FPR[:, 0] = bound
    codes = np.zeros(N, dtype=np.int64)
    _pair_kernel(PAIR.tag, tag, P, RP, RENORM.tag, IPR, FPR, RK4.A, RK4.b, RK4.c, RK4.P, Y2, H, t0, periods * spp,
                 np.empty((N, RK4.stages + 5, 16)), codes)
    counts = IPR[:, Q_COUNT]
    logs = FPR[:, 1:1 + cap]
    ok = (codes == 0) & (counts == cap)
    return np.where(ok, logs.sum(axis=1) / (periods * spp * H), np.nan)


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


@dataclass
class EnsembleResult:
    """Per member: status code and message, stroboscopic samples (N, periods + 1, 8), and max |.| and RMS
    over the last quarter (N, 8 states + 8 outputs, in :attr:`names` order)."""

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

    @property
    def success(self) -> np.ndarray:
        return self.codes == 0

    def messages(self) -> list[str]:
        return [_message(int(c)) for c in self.codes]


def ensemble(config: Config, updates: list[dict], *, periods: int = 100, lle_periods: int = 0) -> EnsembleResult:
    """Integrate ``config.replace(u)`` for every u in ``updates`` (``periods`` forcing periods from rest);
    ``lle_periods`` > 0 then continues each member with its twin for that many periods and estimates its
    largest Lyapunov exponent [1/s] (:attr:`EnsembleResult.lle`)."""
    from ..models.halfcar import PASSIVE, HalfCar

    if config.solver.method != "rk4":
        raise ConfigError("solver.method: ensembles run the fixed-step rk4 kernel")
    if periods < 1:
        raise ConfigError(f"--periods: must be >= 1, got {periods}")
    if not updates:
        raise ConfigError("the ensemble is empty")
    _check_ensemble_memory(len(updates), periods + 1, 2 * (8 + 8) + 16)
    _check_steps((periods + lle_periods) * config.solver.steps_per_period)
    models = [HalfCar.from_config(config.replace(u)) for u in updates]
    rps = [m.road.rp for m in models]
    if any(m.road.period is None for m in models) or any(not isinstance(r, np.ndarray) for r in rps) \
            or len({r.shape for r in rps}) != 1:
        raise ConfigError("road.kind: ensembles need a periodic road of one kind (sine or wavelength)")
    N = len(models)
    spp = config.solver.steps_per_period
    T = np.array([m.road.period for m in models])
    H = T / spp
    nsteps = periods * spp
    n_mon = len(models[0].output_names)
    template = Recorder(n_states=8, n_monitor=n_mon, strobe_t0=0.0, strobe_period=1.0, strobe_count=periods + 1,
                        window=(0.0, 1.0), bound=config.solver.divergence_bound)
    IP = np.tile(template.ip, (N, 1))
    FP = np.tile(template.fp, (N, 1))
    duration = nsteps * H
    FP[:, F_STROBE_T0] = 0.0
    FP[:, F_STROBE_T] = T
    FP[:, F_WIN_T0] = 0.75 * duration  # simulate's default window: the last quarter
    FP[:, F_WIN_T1] = duration
    FP[:, F_NEXT] = 0.0
    P = np.ascontiguousarray(np.stack([m.p for m in models]))
    RP = np.ascontiguousarray(np.stack(rps))
    Y = np.zeros((N, 8))
    WORK = np.empty((N, RK4.stages + 5, 8))
    CODES = np.zeros(N, dtype=np.int64)
    _ensemble_kernel(PASSIVE.tag, P, RP, template.state[0], IP, FP, RK4.A, RK4.b, RK4.c, RK4.P, Y, H, nsteps, WORK,
                     CODES)
    strobe = np.full((N, periods + 1, 8), np.nan)
    mx = np.full((N, 8 + n_mon), np.nan)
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
    lle = None
    if lle_periods > 0:
        lle = _pair_lle(PASSIVE.tag, P, RP, Y, H, nsteps * H, spp, int(lle_periods), config.solver.divergence_bound)
        lle[CODES != 0] = np.nan
    return EnsembleResult(list(updates), CODES, strobe, mx, rms, models[0].state_names + models[0].output_names,
                          periods, lle, nonpos)


@njit(parallel=True, cache=True)
def _loop_ensemble_kernel(tag, P, RP, CP, TB, YB, DB, META, HC, AUX, AUXO, W, NP, dtag, OBS, otag, IP, FP, A, b, c,
                          Pm, Y, T0, H, nsteps, WORK, CODES):
    for i in prange(P.shape[0]):
        hist = (TB[i], YB[i], DB[i], META[i], HC[i], AUX[i], AUXO[i])
        system = (tag, P[i], RP[i], CP[i], hist, W[i], NP[i])
        ostate = (dtag, hist, (otag, IP[i], FP[i]), OBS[i])
        code, steps, t_end = fixed_kernel(system, ostate, A, b, c, Pm, Y[i], T0[i], H[i], nsteps, WORK[i], 0, False)
        CODES[i] = code


@dataclass
class ControlledEnsembleResult:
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

    @property
    def success(self) -> np.ndarray:
        return self.codes == 0

    def messages(self) -> list[str]:
        return [_message(int(c)) for c in self.codes]


def controlled_ensemble(config: Config, controller: str, updates: list[dict], *, on_periods: int = 100,
                        periods: int = 100) -> ControlledEnsembleResult:
    """The closed loop of ``controller`` for every ``config.replace(u)``: ``on_periods`` forcing periods
    uncontrolled, the switch-on, ``periods`` controlled, as :func:`ridechaos.control.closedloop.simulate_controlled`
    runs them (each member's controller designed on its own configuration).  Both stretches are one
    parallel call over the members; only the switch-on (a few vector operations per member) runs in
    Python.  A member gives the stroboscopic samples simulate_controlled gives (tests/test_ensemble.py)."""
    from ..control import plugin
    from ..control.closedloop import closed_loop
    from ..control.common import CL_OUTPUT_NAMES, N_CL_OUTPUTS
    from ..control.history import DELAY, history_start
    from ..models.halfcar import STATE_NAMES

    if config.solver.method != "rk4":
        raise ConfigError("solver.method: ensembles run the fixed-step rk4 kernel")
    if controller is not None and plugin.get(controller).per_period is not None:
        raise ConfigError(f"--controller: {controller} sets its input once per period, which the batched "
                          "kernel does not do; run it with ridechaos control")
    if on_periods < 1 or periods < 4:
        raise ConfigError(f"--periods: need >= 1 uncontrolled and >= 4 controlled periods, got {on_periods}, "
                          f"{periods}")
    if not updates:
        raise ConfigError("the ensemble is empty")
    _check_ensemble_memory(len(updates), on_periods + periods + 1, 2 * 20 + 8)
    _check_steps((on_periods + periods) * config.solver.steps_per_period)
    loops = [closed_loop(config.replace(u), controller) for u in updates]
    if any(lp.model.road.period is None for lp in loops):
        raise ConfigError("road.kind: controlled ensembles need a periodic road (sine or wavelength)")
    shapes = {(lp.n, lp.cp.shape, lp.model.road.rp.shape, tuple(a.shape for a in lp.H)) for lp in loops}
    if len(shapes) != 1:
        raise ConfigError("the members' loops differ in size (the delay or road kind varies); "
                          "keep control.tau and road.kind fixed across the map")
    N, n = len(loops), loops[0].n
    cols = [np.ascontiguousarray(np.stack([lp.system[k] for lp in loops])) for k in (1, 2, 3, 5, 6)]
    P, RP, CP, W, NP = cols
    Hs = [np.ascontiguousarray(np.stack([lp.H[k] for lp in loops])) for k in range(7)]
    Y = np.zeros((N, n))
    for i, lp in enumerate(loops):  # the loops now read and write the stacked arrays
        lp.H = tuple(a[i] for a in Hs)
        lp.cp = CP[i]
        lp.system = (lp.system[0], P[i], RP[i], CP[i], lp.H, W[i], NP[i])
        history_start(lp.H, 0.0, Y[i], lp.derivative(0.0, Y[i]))
    spp = config.solver.steps_per_period
    Hstep = np.array([lp.h for lp in loops])
    T = np.array([lp.T for lp in loops])
    n_on, n_ctrl = on_periods * spp, periods * spp
    if any(round(t / h) != spp for t, h in zip(T, Hstep)):
        raise ConfigError("solver.steps_per_period: every member must take the same steps per period")
    n_mon = len(CL_OUTPUT_NAMES)
    template = Recorder(n_states=n, n_monitor=n_mon, strobe_t0=0.0, strobe_period=1.0,
                        strobe_count=on_periods + periods + 1, window=(0.0, 1.0), bound=config.solver.divergence_bound,
                        bound_states=8)
    IP = np.tile(template.ip, (N, 1))
    FP = np.tile(template.fp, (N, 1))
    FP[:, F_STROBE_T0] = 0.0
    FP[:, F_STROBE_T] = T
    FP[:, F_WIN_T0] = (n_on + 0.75 * n_ctrl) * Hstep
    FP[:, F_WIN_T1] = (n_on + n_ctrl) * Hstep
    FP[:, F_NEXT] = 0.0
    OBS = np.zeros((N, max(N_CL_OUTPUTS, 1)))
    WORK = np.empty((N, RK4.stages + 5, n))
    codes = np.zeros(N, dtype=np.int64)
    tag = loops[0].system[0]

    def run(t0, nsteps):
        c = np.zeros(N, dtype=np.int64)
        _loop_ensemble_kernel(tag, P, RP, CP, *Hs, W, NP, DELAY.tag, OBS, template.state[0], IP, FP, RK4.A, RK4.b,
                              RK4.c, RK4.P, Y, t0, Hstep, nsteps, WORK, c)
        return c

    codes[:] = run(np.zeros(N), n_on)
    t_on = n_on * Hstep  # each member's switch-on on its own step grid
    for i, lp in enumerate(loops):
        if codes[i] == 0:
            lp.switch_on(float(t_on[i]), Y[i])
    c2 = run(t_on, n_ctrl)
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
                                    on_periods, periods, conv, nonpos)
