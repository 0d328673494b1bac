"""Run the car with a controller: the closed loop as a delay equation in the stepping kernels.

The loop runs ``control.on_periods`` forcing periods with the controller off (the history then holds
the uncontrolled, typically chaotic, motion), switches it on at t_on on the step grid and runs
``control.periods`` more.  Before t = 0 the history is the initial state (constant); with
``control.history = constant`` the history restarts at t_on and reads a constant before it
(``control.history_state``, or the state at the switch-on).  The plant may
differ from the controller's nominal model (``plant``: a perturbed configuration), which is how the
robustness studies use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._jit import njit
from ..config import Config, ConfigError
from ..integrate import pieces
from ..integrate.observers import Recorder
from ..integrate.plugins import outputs_of, rhs_of
from ..integrate.registers import integrate_registers, registers_of
from ..integrate.rk import RunStatus
from ..integrate.stepsize import make_step_control
from ..integrate.tableau import DOPRI5, RK4
from . import plugin
from .common import (CL_OUTPUT_NAMES, CL_OUTPUT_UNITS, C_ACTIVE, C_FMAX, C_LAG, C_TAU, N_ACTUATOR_STATES, N_CL_OUTPUTS,
                     W_SIZE, LoopSystem)
from .history import M_COUNT, delay_observer, hist_eval, history_start, make_history

__all__ = ["ControlledRun", "closed_loop", "closed_loop_lle", "simulate_controlled"]


@njit(cache=True)
def _eval_rhs(system, t, y, out):
    rhs_of(system, t, y, out)


@njit(cache=True)
def _eval_outputs(system, t, y, out):
    outputs_of(system, t, y, out)


@njit(cache=True)
def _eval_history(H, s, out):
    hist_eval(H, s, out, 0, out.shape[0])


@dataclass
class ClosedLoop:
    """The assembled loop: ``system`` for the kernels, its history ``H`` and parameters ``cp``."""

    controller: str
    system: tuple
    H: tuple
    cp: np.ndarray
    n: int
    h: float
    T: float
    tau: float
    model: object
    nominal: object
    history_constant: np.ndarray | None = None

    def derivative(self, t: float, y: np.ndarray) -> np.ndarray:
        out = np.empty(self.n)
        _eval_rhs(self.system, float(t), np.ascontiguousarray(y, dtype=np.float64), out)
        return out

    def outputs(self, t: float, y: np.ndarray) -> np.ndarray:
        """The loop's output channels (:data:`~ridechaos.control.common.CL_OUTPUT_NAMES`) at (t, y): the law (its
        delayed terms from the history), the actuator and the car's derived quantities."""
        out = np.empty(N_CL_OUTPUTS)
        _eval_outputs(self.system, float(t), np.ascontiguousarray(y, dtype=np.float64), out)
        return out

    def delayed(self, s: float) -> np.ndarray:
        out = np.empty(self.n)
        _eval_history(self.H, float(s), out)
        return out

    def switch_on(self, t: float, y: np.ndarray) -> None:
        """Turn the controller on at t with state y; with ``control.history = constant`` the history
        restarts at t and reads the constant before it."""
        if self.history_constant is not None:
            d = self.derivative(t, y)
            self.H.meta[M_COUNT] = 0.0
            self.H.hconst[:8] = np.where(np.isnan(self.history_constant), y[:8], self.history_constant)
            self.H.hconst[8:] = y[8:]
            history_start(self.H, t, y, d)
        plugin.get(self.controller).switch_on(self.cp, y, self.delayed(t - self.tau))
        self.cp[C_ACTIVE] = 1.0


def closed_loop(config: Config, controller: str | None = None, *, plant: Config | None = None) -> ClosedLoop:
    """Assemble the loop of ``controller`` (default ``control.kind``) designed on ``config``, driving ``plant``."""
    from ..models.halfcar import HalfCar
    from ..simulation import step_size

    name = config.control.kind if controller is None else controller
    ctl = plugin.get(name)
    nominal = HalfCar.from_config(config)
    model = nominal if plant is None else HalfCar.from_config(plant)
    T = model.road.period
    if T is None:
        if config.control.tau <= 0:
            raise ConfigError("control.tau: the road is not periodic, so the delay must be given (> 0)")
        T = config.control.tau
    h = step_size(config, model.road.period)
    tau = config.control.tau if config.control.tau > 0 else T
    if tau < h:
        raise ConfigError(f"control.tau: the delay {tau:g} s must be at least one solver step ({h:g} s)")
    n = 8 + ctl.n_states + (N_ACTUATOR_STATES if config.control.actuator_bandwidth > 0 else 0)
    cp = ctl.parameters(config, nominal)
    cp[C_TAU] = tau
    cp[C_ACTIVE] = 0.0
    cp[C_FMAX] = config.control.force_limit
    fa = config.control.actuator_bandwidth
    cp[C_LAG] = 1.0 / (2.0 * math.pi * fa) if fa > 0 else 0.0
    adaptive = config.solver.method != "rk4"
    n_aux = N_CL_OUTPUTS if ctl.decl.keeps_force_history else 0
    H = make_history(n, tau, h, np.zeros(n), uniform=not adaptive, h_min=h / 20 if adaptive else None,
                     n_aux=n_aux)
    system = LoopSystem(ctl.system.tag, model.p, model.road.rp, cp, H, np.zeros(W_SIZE), nominal.p)
    return ClosedLoop(name, system, H, cp, n, h, T, tau, model, nominal, _history_constant(config))


def _history_constant(config: Config) -> np.ndarray | None:
    """The constant pre-switch-on history (``control.history = constant``), or None for the uncontrolled run."""
    c = config.control
    if c.history != "constant":
        return None
    text = c.history_state.strip()
    if not text:
        return np.full(8, np.nan)  # the state at the switch-on, filled in by switch_on
    try:
        v = np.array([float(x) for x in text.replace(",", " ").split()])
    except ValueError:
        raise ConfigError(f"control.history_state: expected 8 numbers, got {text!r}") from None
    if v.shape != (8,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"control.history_state: expected 8 finite numbers, got {text!r}")
    return v


@dataclass
class ControlledRun:
    """A controlled run: trajectory, outputs, stroboscopic samples, metrics.

    ``t`` [s], ``y`` (m, n) states (car, then controller), ``outputs`` (m, 15) channels
    :data:`~ridechaos.control.common.CL_OUTPUT_NAMES`; ``strobe_t``, ``strobe_y`` once per period.
    """

    config: Config
    controller: str
    t_on: float
    T: float
    tau: float
    h: float
    t: np.ndarray
    y: np.ndarray
    outputs: np.ndarray
    strobe_t: np.ndarray
    strobe_y: np.ndarray
    status: RunStatus
    metrics: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status.code == 0

    def output(self, name: str) -> np.ndarray:
        return self.outputs[:, CL_OUTPUT_NAMES.index(name)]

    def to_dataset(self):
        import json

        import xarray as xr

        from ..io import finite_json
        from ..models.halfcar import STATE_NAMES, STATE_UNITS

        decl = plugin.get(self.controller).decl
        own = decl.state_names
        lag = ("actuator_force_f", "actuator_force_r") if self.y.shape[1] > 8 + len(own) else ()
        names = STATE_NAMES + own + lag
        units = STATE_UNITS + decl.state_units + ("N", "N")[: len(lag)]
        data = {nm: ("time", self.y[:, i], {"units": units[i]}) for i, nm in enumerate(names)}
        data.update({nm: ("time", self.outputs[:, i], {"units": CL_OUTPUT_UNITS[i]})
                     for i, nm in enumerate(CL_OUTPUT_NAMES)})
        data["strobe_x_b"] = ("period", self.strobe_y[:, 0], {"units": "m"})
        data["strobe_theta"] = ("period", self.strobe_y[:, 1], {"units": "rad"})
        return xr.Dataset(data, coords={"time": ("time", self.t, {"units": "s"}),
                                        "period": ("period", self.strobe_t, {"units": "s"})},
                          attrs={"controller": self.controller, "t_on_s": self.t_on, "forcing_period_s": self.T,
                                 "tau_s": self.tau, "status": self.status.code, "message": self.status.message,
                                 "metrics_json": json.dumps(finite_json(self.metrics))})


def simulate_controlled(config: Config, controller: str | None = None, *, plant: Config | None = None,
                        on_periods: int | None = None, periods: int | None = None,
                        output_stride: int | None = None, metrics: bool = True, checkpoint: str | None = None,
                        checkpoint_every_s: float = 2.0) -> ControlledRun:
    """Run the loop: ``on_periods`` uncontrolled, then ``periods`` controlled (defaults from [control]).

    ``checkpoint``: a file where the run saves its whole state between pieces (the car's and the
    controller's states, the delay history, the controller's parameters and scratch, what is kept so far,
    OGY's per-period decisions), atomically, at most every ``checkpoint_every_s`` seconds of wall time (<= 0:
    between every two pieces).  A rerun of the same inputs resumes from it, bit-identical to an uninterrupted
    run; a damaged one is reported and the run starts over; removed when the run ends.  Every controller of
    the registry (:func:`ridechaos.control.plugin.names`) resumes (their state is all in numpy arrays, OGY's decisions are saved with it).
    """
    loop = closed_loop(config, controller, plant=plant)
    c = config.control
    on_periods = c.on_periods if on_periods is None else int(on_periods)
    periods = c.periods if periods is None else int(periods)
    stride = c.output_stride if output_stride is None else int(output_stride)
    h, T, n = loop.h, loop.T, loop.n
    steps_per_T = round(T / h)
    # the switch-on at control.on_phase within the forcing period, on the step grid
    n_on = on_periods * steps_per_T + int(round(c.on_phase / (2 * math.pi) * steps_per_T)) % steps_per_T
    n_ctrl = periods * steps_per_T
    total = n_on + n_ctrl
    count = total // stride + 1
    est = count * (n + len(CL_OUTPUT_NAMES)) * 8
    if est > 4 * 2**30:
        raise ConfigError(f"control.output_stride: the trajectory would take {est / 2**30:.1f} GiB; "
                          f"keep fewer samples (a larger stride)")
    from ..io import check_memory

    check_memory(est, f"control.output_stride: keeping {count:.3g} samples of the controlled run",
                 "raise control.output_stride or run fewer periods")
    rec = Recorder(n_states=n, n_monitor=len(CL_OUTPUT_NAMES), traj_t0=0.0, traj_dt=stride * h, traj_count=count,
                   strobe_t0=0.0, strobe_period=T, strobe_count=on_periods + periods + 2,
                   bound=config.solver.divergence_bound, bound_states=8)
    y = np.zeros(n)
    history_start(loop.H, 0.0, y, loop.derivative(0.0, y))
    obs = delay_observer(loop.H, rec.state, N_CL_OUTPUTS)
    t_on = n_on * h
    per_period = plugin.get(loop.controller).per_period
    if per_period is not None and config.solver.method != "rk4":
        raise ConfigError(f"solver.method: {loop.controller} updates its input once per period; use rk4")
    key = "" if checkpoint is None else pieces.run_key(
        "simulate_controlled", config, plant, loop.controller, on_periods, periods, stride, n, h, T, loop.tau)
    ck = pieces.Resumable(checkpoint, key, checkpoint_every_s)
    seg = ck.segment("loop", loop.system, obs, y)
    # the driver's own state: phase-0 counts, periods done and their start time, OGY's decisions
    counts = np.zeros(3, dtype=np.int64)  # accepted, rejected of the uncontrolled part; periods done
    t_next = np.zeros(1)  # start [s] of the next period of the per-period loop
    active = np.zeros(max(periods, 1) if per_period is not None else 0, dtype=np.int8)
    ck.track("driver", counts, t_next, active)
    ctrl = make_step_control(config.solver.step_control)
    if config.solver.method != "rk4":
        ck.track("step_control", ctrl)
    ck.resume()
    if config.solver.method == "rk4":
        # the register kernel where the loop has a register form (integrate/registers.py), else the reference
        fast = {}
        if config.solver.trajectory == "fast" and registers_of(loop.system[0]) is not None:
            fast = dict(integrate=integrate_registers)
        st = RunStatus(0, n_on, t_on, 0, "completed")
        if ck.phase == 0:
            st = pieces.run_fixed(seg, RK4, 0.0, h, n_on, ck, **fast)
            if st.code == 0:
                loop.switch_on(t_on, y)
                t_next[0] = t_on
                ck.phase = 1
        if ck.phase == 1:
            if per_period is None:
                st2 = pieces.run_fixed(seg, RK4, t_on, h, n_ctrl, ck, **fast)
                st = RunStatus(st2.code, n_on + st2.steps, st2.t_end, 0, st2.message)
            else:  # the input is held over each period and set from the stroboscopic state (OGY)
                design = plugin.get(loop.controller).design(config)
                st2 = RunStatus(0, 0, t_on, 0, "completed")
                while counts[2] < periods:
                    k = int(counts[2])
                    active[k] = per_period(loop.cp, design, y)
                    st2 = pieces.run_fixed(seg, RK4, float(t_next[0]), h, steps_per_T, **fast)  # saved between periods
                    t_next[0] += steps_per_T * h
                    counts[2] = k + 1
                    if st2.code != 0:
                        break
                    ck.maybe_save()
                done = n_ctrl if st2.code == 0 else (int(counts[2]) - 1) * steps_per_T + st2.steps
                st = RunStatus(st2.code, n_on + done, st2.t_end, 0, st2.message)
    else:
        s = config.solver
        # the Hermite history is O(h^4) on each stored step, which the error control does not see:
        # bound the steps by the RK4 step (tests/test_delay.py)
        hmax = min(loop.tau, h)
        adaptive = dict(rtol=s.rtol, atol=s.atol, h_max=hmax, max_steps=s.max_steps, run=ck, control=ctrl)
        st = RunStatus(0, int(counts[0]), t_on, int(counts[1]), "completed")
        if ck.phase == 0:
            st = pieces.run_adaptive(seg, DOPRI5, 0.0, t_on, **adaptive) if n_on else st
            if st.code == 0:
                loop.switch_on(t_on, y)
                counts[:2] = st.steps, st.rejected
                ck.phase = 1
        if ck.phase == 1:
            st2 = pieces.run_adaptive(seg, DOPRI5, t_on, t_on + n_ctrl * h, **adaptive)
            st = RunStatus(st2.code, st.steps + st2.steps, st2.t_end, st.rejected + st2.rejected, st2.message)
    ck.finish()
    t, yy, out = rec.trajectory()
    ts, ys = rec.strobe()
    run = ControlledRun(config, loop.controller, t_on, T, loop.tau, h, t.copy(), yy.copy(), out.copy(), ts.copy(),
                        ys.copy(), st)
    if metrics:
        from ..metrics import control_metrics

        run.metrics = control_metrics(run, nominal=loop.nominal)
    if per_period is not None:
        on = active[:int(counts[2])].astype(bool)
        off = np.nonzero(~on)[0]
        run.metrics["ogy_active_fraction"] = float(on.mean()) if on.size else 0.0
        # periods before the final controlled stretch began (None: the control was off at the end)
        run.metrics["ogy_waiting_periods"] = (int(off[-1] + 1) if off.size else 0) if on.size and on[-1] else None
        if metrics:
            from ..metrics import explain_undefined

            run.metrics = explain_undefined(run.metrics)
    return run


def closed_loop_lle(config: Config, controller: str | None = None, *, plant: Config | None = None,
                    settle_periods: int | None = None, periods: int | None = None,
                    separation: float = 1e-8, checkpoint: str | None = None,
                    checkpoint_every_s: float = 2.0) -> float:
    """Largest Lyapunov exponent [1/s] of the controlled loop (a delay equation), two-trajectory method.

    A twin loop starts from the reference's state at the switch-on plus ``separation`` in every car
    state.  After every forcing period the distance d of the car states is measured and the twin's
    *whole* state, its history segment included (the state of a delay equation is the function on
    [t - tau, t]), is pulled back to distance ``separation`` along the same direction (Benettin et al.,
    Meccanica 15 (1980) 9; Farmer, Physica D 4 (1982) 366 for delay equations).  The mean of log(d /
    separation) per unit time over ``periods`` periods after ``settle_periods`` is the estimate; negative
    when the controlled orbit is stable.

    ``checkpoint``: a file where both loops' whole states, the period count, the time and the sum of the
    logarithms are saved (in pieces during the uncontrolled transient, then between periods; at most every
    ``checkpoint_every_s`` seconds of wall time, <= 0: at every chance); a rerun of the same inputs resumes
    from it and returns exactly the same value; removed at the end.
    """
    c = config.control
    periods = max(c.periods // 2, 10) if periods is None else int(periods)
    settle = max(c.periods - periods, 0) if settle_periods is None else int(settle_periods)
    a = closed_loop(config, controller, plant=plant)
    b = closed_loop(config, controller, plant=plant)
    n, h, T = a.n, a.h, a.T
    spT = round(T / h)
    y = np.zeros(n)
    yb = np.zeros(n)
    history_start(a.H, 0.0, y, a.derivative(0.0, y))
    obs_a = delay_observer(a.H, Recorder(n_states=n).state, N_CL_OUTPUTS)
    obs_b = delay_observer(b.H, Recorder(n_states=n).state, N_CL_OUTPUTS)
    key = "" if checkpoint is None else pieces.run_key(
        "closed_loop_lle", config, plant, a.controller, settle, periods, separation, n, h, T, a.tau)
    ck = pieces.Resumable(checkpoint, key, checkpoint_every_s)
    seg_a = ck.segment("a", a.system, obs_a, y)
    seg_b = ck.segment("b", b.system, obs_b, yb)
    acc = np.zeros(2)  # t [s], sum of log(d / separation)
    done = np.zeros(1, dtype=np.int64)  # periods measured
    ck.track("driver", acc, done)
    ck.resume()
    if ck.phase == 0:
        st = pieces.run_fixed(seg_a, RK4, 0.0, h, c.on_periods * spT, ck)
        if st.code != 0:
            ck.finish()
            return math.nan
        t = c.on_periods * spT * h
        a.switch_on(t, y)
        for x, z in zip(a.H, b.H):
            np.copyto(z, x)
        np.copyto(b.cp, a.cp)
        yb[:] = y
        yb[:8] += separation
        acc[0] = t
        ck.phase = 1
    t, total = float(acc[0]), float(acc[1])
    for k in range(int(done[0]), settle + periods):
        s1 = pieces.run_fixed(seg_a, RK4, t, h, spT)
        s2 = pieces.run_fixed(seg_b, RK4, t, h, spT)
        t += spT * h
        if s1.code != 0 or s2.code != 0:
            ck.finish()
            return math.nan
        d = float(np.linalg.norm(yb[:8] - y[:8]))
        if not (d > 0 and math.isfinite(d)):
            ck.finish()
            return -math.inf if d == 0 else math.nan
        if k >= settle:
            total += math.log(d / separation)
        f = separation / d
        yb[:] = y + f * (yb - y)
        for i in (1, 2, 5):  # states, derivatives, auxiliary outputs of the history
            b.H[i][:] = a.H[i] + f * (b.H[i] - a.H[i])
        acc[:] = t, total
        done[0] = k + 1
        ck.maybe_save()
    ck.finish()
    return total / (periods * spT * h)
