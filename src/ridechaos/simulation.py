"""One run of the car on its road: :func:`simulate` -> :class:`SimulationResult`."""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from ._version import __version__
from .config import Config, ConfigError
from .integrate import pieces
from .integrate.observers import Recorder
from .integrate.registers import integrate_registers
from .integrate.rk import RunStatus, integrate_adaptive, integrate_fixed
from .integrate.stepsize import make_step_control
from .integrate.tableau import get_tableau
from .models.halfcar import HalfCar, StaticEquilibrium

__all__ = ["SimulationResult", "simulate", "step_size"]

#: Largest adaptive step as a multiple of the nominal step (T / steps_per_period or solver.dt).
ADAPTIVE_MAX_STEP_FACTOR = 10.0
#: Largest number of steps of one run.
MAX_STEPS = 1e12
#: Largest memory of a kept trajectory (16 channels x 8 bytes per sample) [bytes].
MAX_TRAJECTORY_BYTES = 4 * 2**30
#: A run goes in pieces of about PIECE_SECONDS of wall time (PIECE_FIRST_STEPS steps, adaptive: accepted steps,
#: first, then PIECE_MIN_STEPS to PIECE_MAX_STEPS), between which Ctrl-C is seen and a checkpoint saved; the
#: results do not depend on the pieces (:mod:`ridechaos.integrate.pieces`).
PIECE_SECONDS = pieces.PIECE_SECONDS
PIECE_FIRST_STEPS = pieces.PIECE_FIRST_STEPS
PIECE_MIN_STEPS = pieces.PIECE_MIN_STEPS
PIECE_MAX_STEPS = pieces.PIECE_MAX_STEPS
#: Fraction of the run, at its end, over which max |.| and RMS are taken by default.
DEFAULT_WINDOW_FRACTION = 0.25


def step_size(cfg: Config, period: float | None) -> float:
    """Nominal step [s]: T / solver.steps_per_period on a periodic road, solver.dt otherwise."""
    return period / cfg.solver.steps_per_period if period is not None else cfg.solver.dt


@dataclass(frozen=True)
class SimulationResult:
    """A simulated run.  Shapes do not depend on the options: empty arrays stand for what was not kept.

    Attributes
    ----------
    config : Config
    static : StaticEquilibrium
    time : (k,) float array [s]
        Output grid of the kept trajectory.
    states : (k, 8) array
        States on ``time`` (``state_names``, SI units).
    outputs : (k, 8) array
        Derived channels (``output_names``) on ``time``.
    strobe_time : (m,) array [s], strobe_states : (m, 8) array
        Stroboscopic samples, once per forcing period (empty on non-periodic roads).
    window : (float, float)
        Time window [s] of the statistics.
    max_abs, rms : dict name -> float
        max |.| and RMS over the window for every state and output.
    liftoff_fraction : dict ``front``/``rear`` -> float
        Fraction of the window with zero tire contact force (unilateral contact).
    status : RunStatus
    step : float
        Nominal (RK4: actual) step [s].
    wall_time : float [s]
        Of this call (a resumed run: of the part after the checkpoint).
    resumed_at_step : int
        The step (adaptive: the accepted steps) a checkpoint resumed the run from (0: not resumed).
    """

    config: Config
    static: StaticEquilibrium
    time: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    strobe_time: np.ndarray
    strobe_states: np.ndarray
    window: tuple[float, float]
    max_abs: dict[str, float]
    rms: dict[str, float]
    liftoff_fraction: dict[str, float]
    status: RunStatus
    step: float
    wall_time: float
    period: float | None = None
    state_names: tuple[str, ...] = field(default=HalfCar.state_names)
    output_names: tuple[str, ...] = field(default=HalfCar.output_names)
    resumed_at_step: int = 0

    @property
    def success(self) -> bool:
        return self.status.success

    @property
    def message(self) -> str:
        if self.success:
            return self.status.message
        return f"{self.status.message} at t = {self.status.t_end:.6g} s"

    def flags(self) -> list:
        """The validity flags of the motion over the window (:func:`ridechaos.validity.check`); empty if valid
        or if the run failed (a failed run is flagged by its status)."""
        from .validity import check

        if not self.success:
            return []
        return check(self.config, self.max_abs, self.liftoff_fraction)

    def validity(self) -> list[str]:
        """Why the motion over the window leaves the model's validity, one line per flag; empty if valid."""
        return [f.message for f in self.flags()]

    def stops(self) -> dict | None:
        """Per axle, from the kept trajectory, when ``stops.enabled``: the stop force [N] and penetration [m]
        series, and over the statistics window (as ``liftoff_fraction``) the fractions of the time on the bump
        (jounce) and on the rebound stop and their maxima; None when the stops are off or no trajectory was
        kept."""
        if not self.config.stops.enabled or self.time.size == 0:
            return None
        from .models.halfcar import P_LF, P_LR, P_SJC, stop_series

        p = HalfCar.from_config(self.config).p
        y = self.states
        cth = np.cos(y[:, 1])
        rates = {"front": y[:, 4] - y[:, 6] - p[P_LF] * cth * y[:, 5],
                 "rear": y[:, 4] - y[:, 7] + p[P_LR] * cth * y[:, 5]}
        w = (self.time >= self.window[0]) & (self.time <= self.window[1])
        if not w.any():
            w = np.ones(self.time.shape, bool)
        out = {}
        for side, col in (("front", 6), ("rear", 7)):
            d = np.ascontiguousarray(self.outputs[:, col])
            force, pen = np.empty_like(d), np.empty_like(d)
            stop_series(d, np.ascontiguousarray(rates[side]), p, force, pen)
            on = pen > 0
            jounce = on & (d < -p[P_SJC])
            out[side] = {"force_n": force, "penetration_m": pen, "jounce_fraction": float(np.mean(jounce[w])),
                         "rebound_fraction": float(np.mean((on & ~jounce)[w])),
                         "max_force_n": float(np.max(np.abs(force[w]))), "max_penetration_m": float(np.max(pen[w]))}
        return out

    #: The ride channels of :meth:`ride_series`: name -> (unit, long name).
    RIDE_CHANNELS = {
        "heave_acceleration": ("m/s^2", "body heave acceleration at the centre of mass"),
        "pitch_acceleration": ("rad/s^2", "body pitch acceleration"),
        "seat_acceleration": ("m/s^2", "vertical acceleration of the seat point (ride.seat_position)"),
        "front_axle_acceleration": ("m/s^2", "vertical body acceleration above the front axle"),
        "rear_axle_acceleration": ("m/s^2", "vertical body acceleration above the rear axle"),
        "dynamic_tire_load_f": ("N", "front tire load minus its static load"),
        "dynamic_tire_load_r": ("N", "rear tire load minus its static load"),
    }

    def ride_series(self) -> dict[str, np.ndarray]:
        """The ride channels (:attr:`RIDE_CHANNELS`) on the kept trajectory's time grid.

        The body's vertical acceleration at a point x forward of the centre of mass (its displacement
        z = x_b - x sin(theta), as the suspension points in eq. (6)) is
        z'' = x_b'' - x (cos(theta) theta'' - sin(theta) theta'^2); the front axle is at x = l_f, the rear at
        x = -l_r, the seat at ``ride.seat_position``.  The accelerations are the model's right-hand side at
        the kept states (exact, not differentiated samples).  Empty without a kept trajectory."""
        if self.time.size == 0:
            return {}
        model = HalfCar.from_config(self.config)
        d = model.evaluate_derivatives(self.time, self.states)
        ah, ap = d[:, 4], d[:, 5]
        th, om = self.states[:, 1], self.states[:, 5]

        def at(x):
            return ah - x * (np.cos(th) * ap - np.sin(th) * om * om)

        v = self.config.vehicle
        i_f, i_r = model.tire_outputs
        return {"heave_acceleration": ah, "pitch_acceleration": ap,
                "seat_acceleration": at(self.config.ride.seat_position), "front_axle_acceleration": at(v.lf),
                "rear_axle_acceleration": at(-v.lr),
                "dynamic_tire_load_f": self.outputs[:, i_f] - self.static.tire_force_f,
                "dynamic_tire_load_r": self.outputs[:, i_r] - self.static.tire_force_r}

    def ride(self) -> dict | None:
        """The ride figures of the run over its window (:func:`ridechaos.metrics.ride_metrics`: ISO 2631-1
        a_w, VDV, crest factor, MTVV, comfort reaction at the centre of mass and the seat, pitch with We, the
        dynamic load coefficients, low-load time and travel); None without a kept trajectory sampled at
        >= 200 Hz over at least 1 s of window, or after a failed run."""
        from .config import ConfigError
        from .metrics import ride_metrics

        if "_ride" in self.__dict__:  # computed once: the summary and the dataset both show it
            return self.__dict__["_ride"]
        out = None
        if self.success and self.time.size >= 3:
            s = self.ride_series()
            try:
                out = ride_metrics(self.time, heave_acc=s["heave_acceleration"], pitch_acc=s["pitch_acceleration"],
                                   seat_acc=s["seat_acceleration"], tire_force_f=self.outputs[:, 4],
                                   tire_force_r=self.outputs[:, 5], static_tire_f=self.static.tire_force_f,
                                   static_tire_r=self.static.tire_force_r, deflection_f=self.outputs[:, 6],
                                   deflection_r=self.outputs[:, 7], travel_available=self.config.ride.travel_available,
                                   window=self.window, min_load_fraction=self.config.ride.min_load_fraction)
            except ConfigError:  # too coarse a trajectory or too short a window for the weightings
                out = None
        self.__dict__["_ride"] = out  # a frozen dataclass: set beside __setattr__
        return out

    def summary(self) -> dict:
        """The JSON summary of ``ridechaos simulate --json``."""
        st = self.stops()
        stops = {} if st is None else {"stops": {side: {k: v for k, v in s.items() if not isinstance(v, np.ndarray)}
                                                for side, s in st.items()}}
        return stops | {
            "success": self.success,
            "message": self.message,
            "physically_valid": not self.validity(),
            "validity_flags": self.validity(),
            "validity_flag_names": sorted({f.name for f in self.flags()}),
            "t_end_s": self.status.t_end,
            "steps": self.status.steps,
            "resumed_at_step": self.resumed_at_step,
            "window_s": list(self.window),
            "max_abs_last_quarter": {k: self.max_abs[k] for k in self.state_names},
            "rms_last_quarter": {k: self.rms[k] for k in self.state_names},
            "liftoff_fraction": self.liftoff_fraction,
            "static_equilibrium": self.static.as_dict(),
            "ride": self.ride() or {"undefined": "no ride figures: the kept trajectory is sampled below 200 Hz "
                                                 "(--stride) or the window is shorter than 1 s, or the run failed"},
        }

    def road_outputs(self) -> dict:
        """The road kind's own outputs on the kept times (``ROAD["outputs"]``: the chirp's instantaneous
        frequency), ``{name: (values, unit)}``; empty for the other kinds."""
        from . import registry
        from .roads import make_road

        if not registry.road(self.config.road.kind).outputs:
            return {}
        return make_road(self.config).outputs(self.time)

    def to_dataset(self):
        """The run as an ``xarray.Dataset`` with CF-style units and the configuration in the attributes."""
        import xarray as xr

        units = dict(zip(HalfCar.state_names, HalfCar.state_units)) | dict(zip(HalfCar.output_names,
                                                                              HalfCar.output_units))
        long = dict(zip(HalfCar.state_names, HalfCar.state_long_names)) | dict(zip(HalfCar.output_names,
                                                                                  HalfCar.output_long_names))
        data = {}
        for i, name in enumerate(self.state_names):
            data[name] = ("time", self.states[:, i], {"units": units[name], "long_name": long[name]})
        for i, name in enumerate(self.output_names):
            data[name] = ("time", self.outputs[:, i], {"units": units[name], "long_name": long[name]})
        for i, name in enumerate(self.state_names):
            data[f"strobe_{name}"] = ("strobe_time", self.strobe_states[:, i],
                                      {"units": units[name], "long_name": f"stroboscopic sample of {long[name]}"})
        for name, series in self.ride_series().items():
            u, ln = self.RIDE_CHANNELS[name]
            data[name] = ("time", series, {"units": u, "long_name": ln})
        for name, (values, unit) in self.road_outputs().items():
            data[name] = ("time", values, {"units": unit, "long_name": f"road: {name}"})
        for name in self.state_names + self.output_names:
            data[f"max_abs_{name}"] = ((), self.max_abs[name], {"units": units[name],
                                                                  "long_name": f"max |{name}| over the window"})
            data[f"rms_{name}"] = ((), self.rms[name], {"units": units[name], "long_name": f"RMS {name} over the window"})
        coords = {
            "time": ("time", self.time, {"units": "s", "long_name": "time", "standard_name": "time"}),
            "strobe_time": ("strobe_time", self.strobe_time, {"units": "s", "long_name": "stroboscopic sample time"}),
        }
        attrs = {
            "title": "ridechaos simulation",
            "ridechaos_version": __version__,
            "config_toml": self.config.to_toml(),
            "config_sha256": self.config.digest(),
            "success": int(self.success),
            "message": self.message,
            "t_end_s": self.status.t_end,
            "steps": self.status.steps,
            "step_s": self.step,
            "resumed_at_step": self.resumed_at_step,
            "window_start_s": self.window[0],
            "window_end_s": self.window[1],
            "liftoff_fraction_front": self.liftoff_fraction["front"],
            "liftoff_fraction_rear": self.liftoff_fraction["rear"],
            "physically_valid": int(not self.validity()),
            "validity_flags": "; ".join(self.validity()),
            "validity_flag_names": " ".join(sorted({f.name for f in self.flags()})),
            "Conventions": "CF-1.8",
        }
        for k, v in self.static.as_dict().items():
            attrs[f"static_{k}"] = v
        for k, v in (self.ride() or {}).items():  # the ride figures over the window (ISO 2631-1, DLC, travel)
            if isinstance(v, bool):
                attrs[f"ride_{k}"] = int(v)
            elif isinstance(v, (int, float, str)):
                attrs[f"ride_{k}"] = v
        st = self.stops()
        for side, s in (st or {}).items():
            a = side[0]
            data[f"stop_force_{a}"] = ("time", s["force_n"], {"units": "N", "long_name": f"{side} bump/rebound "
                                       "stop force, tension positive (included in the suspension force)"})
            data[f"stop_penetration_{a}"] = ("time", s["penetration_m"], {"units": "m", "long_name": f"{side} "
                                             "penetration into a stop (0: between the stops)"})
            for k in ("jounce_fraction", "rebound_fraction", "max_force_n", "max_penetration_m"):
                attrs[f"stop_{k}_{side}"] = s[k]
        return xr.Dataset(data, coords=coords, attrs=attrs)


def simulate(
    config: Config,
    *,
    periods: float | None = None,
    duration: float | None = None,
    y0: np.ndarray | None = None,
    t0: float = 0.0,
    output_stride: int = 1,
    keep_trajectory: bool = True,
    strobe_phase: float = 0.0,
    window: tuple[float, float] | None = None,
    checkpoint: str | None = None,
    checkpoint_every_s: float = 2.0,
) -> SimulationResult:
    """Simulate the half car of ``config`` on its road.

    Parameters
    ----------
    config : Config
    periods : float, optional
        Run length in forcing periods (periodic roads; RK4 needs an integer).
    duration : float, optional
        Run length [s]; exactly one of ``periods`` and ``duration``.
    y0 : (8,) array, optional
        Initial state relative to the static equilibrium (default: at rest).
    t0 : float
        Initial time [s].
    output_stride : int
        Keep every ``output_stride``-th nominal step of the trajectory.
    keep_trajectory : bool
        False keeps only the streaming statistics and stroboscopic samples (O(1) memory).
    strobe_phase : float
        Phase [rad] of the stroboscopic samples: t_k = t0 + (strobe_phase / 2 pi + k) T.
    window : (float, float), optional
        Window [s] of max |.| and RMS; default the last quarter of the run.
    checkpoint : str, optional
        A file where the run (fixed-step or adaptive) saves its state and everything kept so far
        (atomically, with a checksum, at most every ``checkpoint_every_s`` seconds of wall time; <= 0:
        between every two pieces).  A run started with a checkpoint of the same inputs continues from it,
        bit-identical to an uninterrupted run; a damaged one is reported and the run starts over; the file
        is removed when the run ends.

    Returns
    -------
    SimulationResult
        ``success`` False (with ``message``) if the run diverged or became non-finite;
        what was kept up to that time is returned.
    """
    model = HalfCar.from_config(config)
    period = model.road.period
    if (periods is None) == (duration is None):
        raise ConfigError("--periods/--duration: give exactly one")
    if periods is not None:
        if period is None:
            raise ConfigError(f"--periods: road.kind = {config.road.kind!r} is not periodic; use --duration")
        if not (periods > 0 and math.isfinite(periods)):
            raise ConfigError(f"--periods: must be > 0, got {periods!r}")
        duration = periods * period
    if not (duration > 0 and math.isfinite(duration)):
        raise ConfigError(f"--duration: must be > 0, got {duration!r}")
    if output_stride < 1:
        raise ConfigError(f"--stride: must be >= 1, got {output_stride!r}")
    tableau = get_tableau(config.solver.method)
    h = step_size(config, period)
    if duration / h > MAX_STEPS:
        raise ConfigError(f"--duration/--periods: {duration / h:.3g} steps of {h:.3g} s exceed {MAX_STEPS:.0e}; "
                          "shorten the run or lower solver.steps_per_period")
    nsteps = int(round(duration / h))
    if tableau.adaptive or abs(nsteps * h - duration) > 1e-9 * duration:
        nsteps = max(1, int(math.ceil(duration / h - 1e-9)))
    if not tableau.adaptive:
        duration = nsteps * h
    t_end = t0 + duration
    dt_out = output_stride * h
    n_out = int(math.floor(duration / dt_out * (1 + 1e-12))) + 1
    if keep_trajectory and n_out * 16 * 8 > MAX_TRAJECTORY_BYTES:
        raise ConfigError(f"--stride: keeping {n_out:.3g} trajectory samples needs {n_out * 128 / 2**30:.3g} GiB "
                          f"(> {MAX_TRAJECTORY_BYTES / 2**30:.0f} GiB); raise --stride or keep no trajectory")
    if keep_trajectory:
        from .io import check_memory

        check_memory(n_out * 16 * 8, f"--stride: keeping {n_out:.3g} trajectory samples",
                     "raise --stride or keep no trajectory (--no-trajectory keeps only the reductions)")
    if window is None:
        window = (t0 + (1 - DEFAULT_WINDOW_FRACTION) * duration, t_end)
    n_strobe = 0
    strobe_t0 = t0
    if period is not None:
        strobe_t0 = t0 + (strobe_phase / (2 * math.pi)) % 1.0 * period
        n_strobe = int(math.floor((t_end - strobe_t0) / period * (1 + 1e-12))) + 1
    n_mon = len(model.output_names)
    rec = Recorder(
        n_states=model.n_states, n_monitor=n_mon,
        traj_t0=t0, traj_dt=dt_out if keep_trajectory else None, traj_count=n_out,
        strobe_t0=strobe_t0, strobe_period=period, strobe_count=n_strobe,
        window=window, bound=config.solver.divergence_bound,
    )
    y = np.zeros(model.n_states) if y0 is None else np.array(y0, dtype=np.float64, copy=True)
    if y.shape != (model.n_states,) or not np.all(np.isfinite(y)):
        raise ConfigError(f"y0: expected {model.n_states} finite values")
    start = _time.perf_counter()
    key = "" if checkpoint is None else _checkpoint_key(config, nsteps, h, t0, dt_out, keep_trajectory, strobe_t0,
                                                         window, y, t_end)
    run = pieces.Resumable(checkpoint, key, checkpoint_every_s)
    seg = run.segment("simulate", model.system, rec.state, y)
    ctrl = make_step_control(config.solver.step_control)
    if tableau.adaptive:
        run.track("step_control", ctrl)
    resumed = int(seg.pos[0]) if run.resume() else 0
    sizes = dict(piece_seconds=PIECE_SECONDS, first_steps=PIECE_FIRST_STEPS, min_steps=PIECE_MIN_STEPS)
    if tableau.adaptive:  # in pieces of accepted steps, continued from (t, y, h, counts)
        status = pieces.run_adaptive(seg, tableau, t0, t_end, rtol=config.solver.rtol, atol=config.solver.atol,
                                     h_max=ADAPTIVE_MAX_STEP_FACTOR * h, max_steps=config.solver.max_steps, run=run,
                                     integrate=integrate_adaptive, max_piece_steps=PIECE_MAX_STEPS, control=ctrl,
                                     **sizes)
    else:  # in pieces continued by step index (bit-identical to one call)
        integrate = integrate_registers if config.solver.trajectory == "fast" else integrate_fixed
        status = pieces.run_fixed(seg, tableau, t0, h, nsteps, run, integrate=integrate,
                                  max_steps=PIECE_MAX_STEPS, **sizes)
    run.finish()
    wall = _time.perf_counter() - start
    t, ys, outs = rec.trajectory()
    st, sy = rec.strobe()
    stats = rec.window_stats()
    names = model.state_names + model.output_names
    if stats["time"] > 0:
        max_abs = dict(zip(names, map(float, stats["max_abs"])))
        rms = dict(zip(names, map(float, stats["rms"])))
        lift = {"front": float(stats["nonpositive_time"][model.tire_outputs[0]] / stats["time"]),
                "rear": float(stats["nonpositive_time"][model.tire_outputs[1]] / stats["time"])}
    else:  # the run stopped before the window: statistics are undefined, and the status says why
        max_abs = dict.fromkeys(names, math.nan)
        rms = dict.fromkeys(names, math.nan)
        lift = {"front": math.nan, "rear": math.nan}
    return SimulationResult(
        config=config, static=model.static, time=t.copy(), states=ys.copy(), outputs=outs.copy(),
        strobe_time=st.copy(), strobe_states=sy.copy(), window=window, max_abs=max_abs, rms=rms,
        liftoff_fraction=lift, status=status, step=h, wall_time=wall, period=period, resumed_at_step=resumed,
    )


def _checkpoint_key(config: Config, *inputs) -> str:
    """Hash of everything that determines a run (the configuration, the run's sizes, the package version and
    its compiled code): a checkpoint is reused only by the same run."""
    import hashlib

    from ._jit import SOURCE_HASH

    h = hashlib.sha256(config.digest().encode())
    for x in inputs:
        h.update(np.asarray(x, dtype=np.float64).tobytes() if not isinstance(x, bool) else bytes([x]))
    h.update(__version__.encode())
    h.update(SOURCE_HASH.encode())
    return h.hexdigest()
