"""The half-car controllers driving the 7-DOF full car (unmodeled dynamics: roll, four wheels, two tracks).

Each side runs the half-car law designed on the nominal half car, unchanged: it sees the half-car state
of its side (:func:`ridechaos.models.fullcar.side_projection`: body heave at the side's track line, pitch,
its front and rear wheels), reads that side's own delay history, integrates its own internal states, and
commands a half-car pair (u_f, u_r), of which each of the side's two corners gets half (the full car's
corners carry half an axle).  The model terms of the sliding laws use the left track's road (the
design knows one road).  Both sides switch on together.  With equal tracks and a symmetric car both
sides see the half car and the loop equals the half-car loop.

State: the 14 full-car states, the left law's internal states, the right law's, then the actuator-lag
states of the left pair and of the right pair (``control.actuator_bandwidth``; saturation
``control.force_limit`` applies to each side's half-car pair).  Optional sensor noise: each side's law
sees its projected car states plus white Gaussian noise, one sample per solver step
(``control.noise_position`` [m, rad], ``control.noise_velocity`` [m/s, rad/s], seeded by
``control.noise_seed``); its delay history holds the true states.  With noise the verdict is that the
stroboscopic cloud of the body states has shrunk to at most 10x the noise level (a point is impossible).
"""

from __future__ import annotations

import functools
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..config import Config, ConfigError
from ..integrate.observers import Recorder
from ..integrate.plugins import observe_of, register_observer, register_system
from ..integrate.rk import RunStatus, integrate_fixed
from ..integrate.tableau import RK4
from ..metrics import last_quarter
from ..models import fullcar as fc
from . import plugin
from .common import C_ACTIVE, C_FMAX, C_LAG, C_TAU, N_CL_OUTPUTS, O_SWITCHING, W_AUX, W_SIZE, W_U, LoopSystem, actuate
from .history import M_COUNT, M_NBUF, hist_eval, hist_push, make_history

__all__ = ["FullCarRun", "simulate_fullcar_controlled"]
#: scratch of the full loop: two side states (16 each) and their derivatives
F_YS, F_DS, F_SIZE = 0, 32, 64

#: The full car under two half-car laws (a numba-compatible named tuple): the tag, the full car's packed
#: parameters ``p`` and road ``rp``, the two sides' closed loops ``sides`` (each a
#: :class:`~ridechaos.control.common.LoopSystem` on the nominal half car, with its own history), the scratch
#: ``w`` (``F_*`` slots), the four corner forces ``u4`` [N], the sensor ``noise`` (2, steps, 8) and ``rate``
#: (1 / h: the noise sample of a time).
FullCarSystem = namedtuple("FullCarSystem", ["tag", "p", "rp", "sides", "w", "u4", "noise", "rate"])


@njit(inline="always")
def _side_state(y, p, left, nown, ys):
    """The side's half-car loop state: projection (8), its law's internal states, its two actuator-lag states."""
    fc.side_projection(y, p, left, ys)
    off = 14 if left else 14 + nown
    for m in range(nown):
        ys[8 + m] = y[off + m]
    lag = 14 + 2 * nown + (0 if left else 2)
    ys[8 + nown] = y[lag]
    ys[9 + nown] = y[lag + 1]


@njit(inline="always")
def _measure(t, ys, system, s):
    """Add the sensor noise of the current step (held over the step's stages) to the projected car states."""
    noise = system.noise
    k = int(t * system.rate[0] + 1e-6)
    k = min(max(k, 0), noise.shape[1] - 1)
    for m in range(8):
        ys[m] += noise[s, k, m]


@njit(inline="always")
def _apply(side, left, u4, ys, dact):
    w = side.w
    actuate(ys, side.cp, w, dact)
    i, j = (0, 2) if left else (1, 3)
    u4[i] = 0.5 * w[W_U]
    u4[j] = 0.5 * w[W_U + 1]


def _fullcar_rhs(law, nown: int):
    """The full car driven by ``law`` on each side (its own states after the car's 14, then the lag states)."""

    @njit(inline="always", cache=False)
    def rhs(t, y, system, out):
        p, rp, sides, w, u4 = system.p, system.rp, system.sides, system.w, system.u4
        for s in range(2):
            left = s == 0
            side = sides[s]
            ys = w[F_YS + 16 * s:F_YS + 16 * s + 10 + nown]
            _side_state(y, p, left, nown, ys)
            _measure(t, ys, system, s)
            off = 14 + s * nown
            law(t, ys, side, out[off:off + nown])
            lag = 14 + 2 * nown + 2 * s
            _apply(side, left, u4, ys, out[lag:lag + 2])
        fc.rhs_actuated(t, y, p, rp, u4, out[:14])

    return rhs


def _sides_observer(law):
    """Each side's history push after every step, with ``law``'s own switching terms when it keeps them."""

    @njit(inline="always", cache=False)
    def observe(ostate, system, t0, h, y0, y1, K, P):
        """Push each side's projected state, its derivative and (sliding laws) its switching terms."""
        p = system.p
        sides = system.sides
        w = system.w
        d = K[K.shape[0] - 1]
        nown = int(ostate[2])
        t1 = t0 + h
        for s in range(2):
            left = s == 0
            side = sides[s]
            H = side.H
            ys = w[F_YS + 16 * s:F_YS + 16 * s + 10 + nown]
            ds = w[F_DS + 16 * s:F_DS + 16 * s + 10 + nown]
            _side_state(y1, p, left, nown, ys)
            sg = 1.0 if left else -1.0
            b = 0.5 * (p[fc.Q_BF] + p[fc.Q_BR])
            sph = np.sin(y1[2])
            cph = np.cos(y1[2])
            ds[0] = ys[4]
            ds[1] = y1[8]
            ds[2] = y1[10] if left else y1[11]
            ds[3] = y1[12] if left else y1[13]
            ds[4] = d[7] + sg * b * (cph * d[9] - sph * y1[9] * y1[9])
            ds[5] = d[8]
            ds[6] = d[10] if left else d[11]
            ds[7] = d[12] if left else d[13]
            off = 14 + s * nown
            for m in range(nown):
                ds[8 + m] = d[off + m]
            lag = 14 + 2 * nown + 2 * s
            ds[8 + nown] = d[lag]
            ds[9 + nown] = d[lag + 1]
            ab = H.aux
            if ab.shape[1] > 0:  # the law's own switching terms at the new point (read back one period later)
                i = int(H.meta[M_COUNT]) % int(H.meta[M_NBUF])
                dz = ostate[3]
                law(t1, ys, side, dz)
                ab[i, O_SWITCHING] = side.w[W_AUX + 4]
                ab[i, O_SWITCHING + 1] = side.w[W_AUX + 5]
            hist_push(H, t1, ys, ds)
        return observe_of(ostate[1], system, t0, h, y0, y1, K, P)

    return observe


@functools.lru_cache(maxsize=None)
def _loop(name: str):
    """(system spec, observer spec) of the full car under controller ``name``, registered once per process."""
    ctl = plugin.get(name)
    if not ctl.decl.fullcar:
        raise ConfigError(f"--controller: the full-car plant runs {', '.join(plugin.names(fullcar=True))}, "
                          f"not {name!r}")
    stem = ctl.module.__name__.rsplit(".", 1)[1]
    return (register_system(f"fullcar_{stem}", _fullcar_rhs(ctl.law, ctl.n_states)),
            register_observer(f"fullcar_side_histories_{stem}", _sides_observer(ctl.law)))


@dataclass
class FullCarRun:
    """Stroboscopic samples of a controlled full-car run and its verdict."""

    controller: str
    t_on: float
    strobe_t: np.ndarray
    strobe_y: np.ndarray
    status: RunStatus
    chaos_removed: bool
    strobe_increment_last: float
    max_abs_roll: float
    body_spread: float = float("nan")
    noisy: bool = False

    def summary(self) -> dict:
        return {"controller": self.controller, "plant": "fullcar", "success": self.chaos_removed,
                "run_completed": self.status.code == 0, "status": self.status.message,
                "strobe_increment_last": self.strobe_increment_last, "max_abs_roll_rad": self.max_abs_roll,
                "sensor_noise": self.noisy, "body_spread_over_noise": self.body_spread}


def simulate_fullcar_controlled(config: Config, controller: str | None = None, *, plant: Config | None = None,
                                on_periods: int | None = None, periods: int | None = None) -> FullCarRun:
    """The half-car ``controller`` designed on ``config`` driving the full car of ``plant`` (default: config)."""
    from ..models.halfcar import HalfCar

    name = config.control.kind if controller is None else controller
    spec, observer = _loop(name)
    ctl = plugin.get(name)
    if config.solver.method != "rk4":
        raise ConfigError("solver.method: the full-car loop runs the fixed-step rk4 solver")
    nominal = HalfCar.from_config(config)
    car = fc.FullCar.from_config(plant if plant is not None else config)
    T = car.road.period
    if T is None:
        raise ConfigError("road.kind: the controlled full car needs a periodic road")
    spp = config.solver.steps_per_period
    h = T / spp
    tau = config.control.tau if config.control.tau > 0 else T
    nown = ctl.n_states
    n_side = 8 + nown + 2
    keeps = ctl.decl.keeps_force_history
    sides = []
    for _ in range(2):
        cp = ctl.parameters(config, nominal)
        cp[C_TAU] = tau
        cp[C_ACTIVE] = 0.0
        cp[C_FMAX] = config.control.force_limit
        fa = config.control.actuator_bandwidth
        cp[C_LAG] = 1.0 / (2.0 * np.pi * fa) if fa > 0 else 0.0
        H = make_history(n_side, tau, h, np.zeros(n_side), n_aux=N_CL_OUTPUTS if keeps else 0)
        sides.append(LoopSystem(np.zeros(0), nominal.p, nominal.road.rp, cp, H, np.zeros(W_SIZE), nominal.p))
    tag = spec.tag
    n = 14 + 2 * nown + 4
    c = config.control
    on_periods = c.on_periods if on_periods is None else int(on_periods)
    periods = c.periods if periods is None else int(periods)
    noise = np.zeros((2, 1, 8))
    if c.noise_position > 0 or c.noise_velocity > 0:
        rng = np.random.default_rng(c.noise_seed)
        std = np.array([c.noise_position] * 4 + [c.noise_velocity] * 4)
        noise = rng.standard_normal((2, (on_periods + periods) * spp + 1, 8)) * std
    system = FullCarSystem(tag, car.p, car.road.rp, (sides[0], sides[1]), np.zeros(F_SIZE), np.zeros(4), noise,
              np.array([1.0 / h]))
    rec = Recorder(n_states=n, strobe_t0=0.0, strobe_period=T, strobe_count=on_periods + periods + 1,
                   bound=config.solver.divergence_bound, bound_states=14)
    obs = (observer.tag, rec.state, float(nown), np.zeros(4))
    y = np.zeros(n)
    for side in sides:
        hist_push(side.H, 0.0, np.zeros(n_side), np.zeros(n_side))  # rest (the controller is off until t_on)
    st = integrate_fixed(system, obs, RK4, y, 0.0, h, on_periods * spp)
    t_on = on_periods * spp * h
    if st.code == 0:
        for s, side in enumerate(sides):
            if "switch_on" in ctl.decl.hooks:
                now, yd = np.zeros(n_side), np.zeros(n_side)
                _side_delayed(side.H, t_on - tau, yd)
                _side_now(y, car.p, s == 0, nown, now)
                ctl.switch_on(side.cp, now, yd)
            side.cp[C_ACTIVE] = 1.0
        st2 = integrate_fixed(system, obs, RK4, y, t_on, h, periods * spp)
        st = RunStatus(st2.code, st.steps + st2.steps, st2.t_end, 0, st2.message)
    ts, ysb = rec.strobe()
    s = ysb[ts >= t_on - 1e-12, :14]
    inc = np.max(np.abs(np.diff(s, axis=0)), axis=1) if s.shape[0] > 1 else np.array([np.inf])
    q = last_quarter(inc.size)
    noisy = bool(c.noise_position > 0 or c.noise_velocity > 0)
    spread = float("nan")
    if noisy and s.shape[0] >= 8:
        # with sensor noise the samples cannot converge to a point: the attractor must shrink to a cloud of
        # the noise's size in the body states (x_b, theta, phi, v_b, omega, omega_phi)
        body = [0, 1, 2, 7, 8, 9]
        level = np.array([c.noise_position] * 3 + [c.noise_velocity] * 3)
        level = np.where(level > 0, level, max(c.noise_position, c.noise_velocity))
        spread = float(np.max(s[-q:, body].std(axis=0) / level))
        removed = bool(st.code == 0 and spread <= 10.0)
    else:
        removed = bool(st.code == 0 and inc.size >= 8 and inc[-q:].max() <= c.settle_tolerance)
    return FullCarRun(name, t_on, ts.copy(), ysb.copy(), st, removed, float(inc[-1]),
                      float(np.max(np.abs(s[:, 2]))) if s.size else float("nan"), spread, noisy)


@njit(cache=True)
def _side_delayed(H, s, out):
    hist_eval(H, s, out, 0, out.shape[0])


@njit(cache=True)
def _side_now(y, p, left, nown, out):
    _side_state(y, p, left, nown, out)
