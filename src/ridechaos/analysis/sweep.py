"""Up/down parameter sweeps with continuation, jump (hysteresis) detection and validity flags.

The paper's Figure 2: the forcing frequency is slowly increased, then
decreased; at each value the final state of the previous value is the initial
state (continuation), ``transient_periods`` forcing periods are dropped and
max |.| and RMS of every state and output are taken over the next
``record_periods`` periods, together with one stroboscopic sample per period.

Hysteresis: where at least one branch is periodic (stroboscopic samples
repeat with some period n <= 8), neither diverged, and max |.| of a body or
wheel coordinate differs between the up and the down branch by more than
``sweep.jump_tolerance`` of that variable's range, two attractors coexist;
each contiguous run of such values is a hysteresis interval, bounded by the
two jumps (the up branch jumps near its upper end, the down branch near its
lower end).  Values where both branches are non-periodic are excluded: two
chaotic samples of one attractor differ without bistability.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..config import Config, ConfigError
from ..integrate.observers import Recorder
from ..integrate.registers import integrate_registers
from ..integrate.rk import integrate_fixed
from ..integrate.tableau import RK4
from .. import validity
from ..models.halfcar import HalfCar
from .periodicity import detect_period

__all__ = ["Jump", "RawSweep", "SweepPoint", "SweepResult", "sweep", "sweep_core", "detect_jumps", "JUMP_VARIABLES"]

DIRECTIONS = ("up", "down")
#: Variables whose up/down difference marks hysteresis (the paper's Figure 2 panels).
JUMP_VARIABLES = ("x_b", "theta", "x_f", "x_r")
#: Grid points beyond a hysteresis interval searched for each branch's jump.
JUMP_SEARCH = 3
#: Stroboscopic samples repeat when they agree to this fraction of each state's amplitude (max |.|):
#: loose enough for the slowly decaying transient (heave mode: 0.23 1/s) after the dropped periods.
PERIOD_TOL = 2e-3


@dataclass(frozen=True)
class Jump:
    """One hysteresis interval [f_low, f_high] (in the unit of the swept parameter).

    ``jumps_up`` / ``jumps_down``: per variable, the largest step of that branch
    near the interval, in the branch's sweep direction, as ``(value_before, value_after, change)``; ``flagged``: some
    value of the interval is flagged non-physical on either branch.
    """

    f_low: float
    f_high: float
    jumps_up: dict
    jumps_down: dict
    flagged: bool = False

    def as_dict(self) -> dict:
        return {"f_low_hz": self.f_low, "f_high_hz": self.f_high, "flagged_nonphysical": self.flagged,
                "jump_up": {k: {"from": a, "to": b, "size": s} for k, (a, b, s) in self.jumps_up.items()},
                "jump_down": {k: {"from": a, "to": b, "size": s} for k, (a, b, s) in self.jumps_down.items()}}


@dataclass(frozen=True)
class SweepResult:
    """An up/down sweep.  Arrays are indexed (direction, value, ...), both directions in increasing value order.

    Attributes
    ----------
    param : str
        Swept configuration key.
    values : (num,) array
    channels : tuple of str
        States then outputs (columns of ``max_abs`` and ``rms``).
    max_abs, rms : (2, num, n_channels) arrays over the recorded window
    strobe : (2, num, record_periods, 8) array of stroboscopic samples (NaN after a failed run, flagged)
    period : (2, num) int array, stroboscopic period (0: not periodic up to 8)
    liftoff : (2, num, 2) array, fraction of the window with zero (unilateral) or negative (bilateral) tire force
    diverged, nonphysical : (2, num) bool arrays
    reason : (2, num) array of str, why a point is flagged ("" if valid)
    on_stops : (2, num, 4) array, fraction of the window on the jounce stop (front, rear) and the rebound stop
        (front, rear): 0 without stops
    flags : (2, num) int array, the validity flags as bits (:func:`ridechaos.validity.flag_bits`)
    jumps : list of Jump
    success : bool
        False only if the sweep could not run; flagged points do not make it fail.
    message : str
    """

    config: Config
    param: str
    values: np.ndarray
    channels: tuple
    max_abs: np.ndarray
    rms: np.ndarray
    strobe: np.ndarray
    period: np.ndarray
    liftoff: np.ndarray
    diverged: np.ndarray
    nonphysical: np.ndarray
    reason: np.ndarray
    jumps: list = field(default_factory=list)
    success: bool = True
    message: str = "completed"
    on_stops: np.ndarray | None = None
    flags: np.ndarray | None = None

    def channel(self, name: str) -> np.ndarray:
        """max |name| as (2, num)."""
        return self.max_abs[:, :, self.channels.index(name)]

    def text(self) -> str:
        """The hysteresis intervals with their up and down jumps of max |x_b|, and the count of flagged runs."""
        lines = [f"{len(self.jumps)} hysteresis interval(s) of {self.param}:"]
        for j in self.jumps:
            up, dn = j.jumps_up["x_b"], j.jumps_down["x_b"]
            lines.append(f"  [{j.f_low:.6g}, {j.f_high:.6g}]  up jump of max|x_b| {up[2]:+.4g} m at {up[0]:.6g}-"
                         f"{up[1]:.6g},  down jump {dn[2]:+.4g} m at {dn[0]:.6g}-{dn[1]:.6g}"
                         + ("  [flagged non-physical]" if j.flagged else ""))
        n_flag = int((self.nonphysical | self.diverged).sum())
        if n_flag:
            lines.append(f"{n_flag} of {2 * self.values.size} runs flagged (non-physical or diverged): see "
                         "flag_reason in the output")
        return "\n".join(lines)

    def summary(self) -> dict:
        return {
            "param": self.param,
            "values": [float(v) for v in self.values],
            "jumps": [j.as_dict() for j in self.jumps],
            "flagged": {d: [float(v) for v, f in zip(self.values, self.diverged[i] | self.nonphysical[i]) if f]
                        for i, d in enumerate(DIRECTIONS)},
            "success": self.success,
            "message": self.message,
        }

    def to_dataset(self):
        import xarray as xr

        from ..models.halfcar import OUTPUT_UNITS, STATE_NAMES, STATE_UNITS

        units = dict(zip(self.channels, STATE_UNITS + OUTPUT_UNITS))
        dim = self.param.split(".")[-1]
        data = {}
        flag = "flag_reason"  # NaN only where a run failed, and flag_reason says why
        for i, name in enumerate(self.channels):
            data[f"max_abs_{name}"] = (("direction", dim), self.max_abs[:, :, i],
                                       {"units": units[name], "ancillary_variables": flag})
            data[f"rms_{name}"] = (("direction", dim), self.rms[:, :, i],
                                   {"units": units[name], "ancillary_variables": flag})
        for i, name in enumerate(STATE_NAMES):
            data[f"strobe_{name}"] = (("direction", dim, "sample"), self.strobe[:, :, :, i],
                                      {"units": units[name], "ancillary_variables": flag})
        data["period"] = (("direction", dim), self.period, {"long_name": "stroboscopic period (0: none <= 8)"})
        data["liftoff_fraction_front"] = (("direction", dim), self.liftoff[:, :, 0],
                                          {"units": "1", "ancillary_variables": flag})
        data["liftoff_fraction_rear"] = (("direction", dim), self.liftoff[:, :, 1],
                                         {"units": "1", "ancillary_variables": flag})
        if self.on_stops is not None:
            for k, name in enumerate(("jounce_stop_fraction_front", "jounce_stop_fraction_rear",
                                      "rebound_stop_fraction_front", "rebound_stop_fraction_rear")):
                data[name] = (("direction", dim), self.on_stops[:, :, k], {"units": "1", "ancillary_variables": flag})
        if self.flags is not None:
            data["validity_flags"] = (("direction", dim), self.flags.astype(np.int16),
                                      {"flag_masks": [1 << i for i in range(len(validity.FLAG_NAMES))],
                                       "flag_meanings": " ".join(validity.FLAG_NAMES)})
        data["diverged"] = (("direction", dim), self.diverged.astype(np.int8))
        data["nonphysical"] = (("direction", dim), self.nonphysical.astype(np.int8))
        data["flag_reason"] = (("direction", dim), self.reason.astype(str))
        jl = np.array([j.f_low for j in self.jumps]) if self.jumps else np.empty(0)
        jh = np.array([j.f_high for j in self.jumps]) if self.jumps else np.empty(0)
        data["jump_low"] = ("jump", jl)
        data["jump_high"] = ("jump", jh)
        return xr.Dataset(data, coords={"direction": list(DIRECTIONS), dim: (dim, self.values, {"long_name": self.param})},
                          attrs={"param": self.param, "config_toml": self.config.to_toml(),
                                 "config_sha256": self.config.digest(), "success": int(self.success),
                                 "message": self.message})


@dataclass(frozen=True)
class SweepPoint:
    """What the generic sweep needs at one parameter value."""

    system: tuple
    period: float
    steps_per_period: int
    n_outputs: int
    bound: float
    #: the register kernel (``solver.trajectory = "fast"``, :mod:`ridechaos.integrate.registers`)
    fast: bool = False


@dataclass(frozen=True)
class RawSweep:
    """Per (direction, value): window statistics, stroboscopic samples, status."""

    max_abs: np.ndarray  # (2, num, n + n_outputs)
    rms: np.ndarray
    nonpositive: np.ndarray  # (2, num, n_outputs) fraction of the window with output <= 0
    strobe: np.ndarray  # (2, num, record_periods, n)
    period: np.ndarray  # (2, num)
    failed: np.ndarray  # (2, num) bool
    reason: np.ndarray  # (2, num) str


def sweep_core(build: Callable[[float], SweepPoint], values: np.ndarray, *, n_states: int, transient_periods: int,
               record_periods: int, progress: Callable[[int, int], None] | None = None,
               continuation: bool = True, directions: int = 2, checkpoint: str | None = None,
               checkpoint_key: str = "", checkpoint_every_s: float = 2.0) -> RawSweep:
    """Up then down over ``values`` for any registered system ``build(value)`` returns.

    Each value runs ``transient_periods + record_periods`` forcing periods from the
    previous value's final state (``continuation``; from rest after a failure, or
    always from rest without continuation); the statistics and stroboscopic
    samples cover the last ``record_periods``.  ``directions = 1`` runs the up
    sweep only (the down rows stay NaN and flagged as not run).

    ``checkpoint``: a file where the values done so far and the carried state are saved (atomically, at most
    every ``checkpoint_every_s`` seconds); a sweep started with an existing checkpoint of the same
    ``checkpoint_key`` resumes after its last value and gives exactly the uninterrupted result.  The
    checkpoint is removed when the sweep completes.
    """
    num = values.size
    n_t, n_r = transient_periods, record_periods
    first = build(float(values[0]))
    nc = n_states + first.n_outputs
    max_abs = np.full((2, num, nc), np.nan)
    rms = np.full((2, num, nc), np.nan)
    nonpos = np.full((2, num, first.n_outputs), np.nan)
    strobe = np.full((2, num, n_r, n_states), np.nan)
    period = np.zeros((2, num), dtype=np.int64)
    failed = np.zeros((2, num), dtype=bool)
    reason = np.full((2, num), "", dtype=object)
    done = 0
    if directions == 1:
        failed[1] = True
        reason[1] = "not run (up sweep only)"
    arrays = {"max_abs": max_abs, "rms": rms, "nonpos": nonpos, "strobe": strobe, "period": period, "failed": failed}
    resume, y_resume = _load_checkpoint(checkpoint, checkpoint_key, arrays, reason)
    last_save = time.monotonic()
    for d, order in enumerate((range(num), range(num - 1, -1, -1))[:directions]):
        y = np.zeros(n_states)
        for i in order:
            if done < resume:  # computed before the interruption
                done += 1
                if done == resume:
                    y = y_resume.copy()
                continue
            if not continuation:
                y = np.zeros(n_states)
            pt = first if (d == 0 and i == 0) else build(float(values[i]))
            T = pt.period
            t_rec = n_t * T
            rec = Recorder(n_states=n_states, n_monitor=pt.n_outputs, strobe_t0=t_rec + T, strobe_period=T,
                           strobe_count=n_r, window=(t_rec, (n_t + n_r) * T), bound=pt.bound)
            integrate = integrate_registers if pt.fast else integrate_fixed
            status = integrate(pt.system, rec.state, RK4, y, 0.0, T / pt.steps_per_period,
                               (n_t + n_r) * pt.steps_per_period)
            if not status.success:
                failed[d, i] = True
                reason[d, i] = f"{status.message} at t = {status.t_end:.4g} s"
                y = np.zeros(n_states)
            else:
                stats = rec.window_stats()
                max_abs[d, i] = stats["max_abs"]
                rms[d, i] = stats["rms"]
                nonpos[d, i] = stats["nonpositive_time"] / stats["time"]
                strobe[d, i] = rec.strobe()[1]
                amp = np.maximum(stats["max_abs"][:n_states], 1e-300)
                period[d, i] = detect_period(strobe[d, i] / amp, rtol=0.0, atol=PERIOD_TOL).period
            done += 1
            if progress is not None:
                progress(done, directions * num)
            if checkpoint and time.monotonic() - last_save > checkpoint_every_s and done < directions * num:
                _save_checkpoint(checkpoint, checkpoint_key, arrays, reason, done, y)
                last_save = time.monotonic()
    if checkpoint:
        from .. import _checkpoint

        _checkpoint.remove(checkpoint)
    return RawSweep(max_abs, rms, nonpos, strobe, period, failed, reason)


def _save_checkpoint(path: str, key: str, arrays: dict, reason: np.ndarray, done: int, y: np.ndarray) -> None:
    from .. import _checkpoint

    _checkpoint.save(path, key, {"done": np.array(done), "y": y, "reason": reason.astype(str), **arrays})


def _load_checkpoint(path: str | None, key: str, arrays: dict, reason: np.ndarray) -> tuple[int, np.ndarray | None]:
    """Fill ``arrays`` from a matching, whole checkpoint (:mod:`ridechaos._checkpoint`: a damaged one is
    reported and removed); returns (values done, carried state)."""
    from .. import _checkpoint

    z = _checkpoint.load(path, key)
    if z is None:
        return 0, None
    if any(name not in z or z[name].shape != a.shape for name, a in arrays.items()) or z["reason"].shape != reason.shape:
        return 0, None
    for name, a in arrays.items():
        a[...] = z[name]
    reason[...] = z["reason"].astype(object)
    return int(z["done"]), z["y"].copy()


def swept_values(config: Config, param: str | None, values) -> tuple[str, np.ndarray]:
    """The swept key (default sweep.param) and its values (default the [sweep] range), validated."""
    sw = config.sweep
    param = param or sw.param
    if param not in config.as_dict() or isinstance(config[param], (str, bool)):
        raise ConfigError(f"sweep.param: {param!r} is not a numeric configuration key")
    values = np.linspace(sw.fmin, sw.fmax, sw.num) if values is None else np.asarray(values, dtype=float)
    if values.ndim != 1 or values.size < 2 or np.any(np.diff(values) <= 0):
        raise ConfigError("sweep values: need >= 2 strictly increasing values")
    return param, values


def sweep(config: Config, *, param: str | None = None, values: np.ndarray | None = None,
          transient_periods: int | None = None, record_periods: int | None = None,
          progress: Callable[[int, int], None] | None = None, checkpoint: str | None = None,
          checkpoint_every_s: float = 2.0) -> SweepResult:
    """Sweep ``param`` up then down with continuation (defaults from ``config``'s [sweep] section).

    Parameters
    ----------
    config : Config
        The car and road (periodic: sine or wavelength); RK4 with ``solver.steps_per_period``.
    param : str, optional
        Any numeric configuration key (default ``sweep.param``, the forcing frequency).
    values : array, optional
        The swept values (default ``linspace(sweep.fmin, sweep.fmax, sweep.num)``), increasing.
    transient_periods, record_periods : int, optional
        Periods dropped and measured at each value.
    progress : callable, optional
        ``progress(done, total)`` after every value.

    Returns
    -------
    SweepResult
        Diverged or non-physical points are flagged with their reason; the sweep goes on
        (after a divergence the next value starts from rest).
    """
    sw = config.sweep
    param, values = swept_values(config, param, values)
    n_t = sw.transient_periods if transient_periods is None else int(transient_periods)
    n_r = sw.record_periods if record_periods is None else int(record_periods)
    if n_r < 1 or n_t < 0:
        raise ConfigError("sweep.record_periods: must be >= 1 (and transient_periods >= 0)")
    if config.solver.method != "rk4":
        raise ConfigError("solver.method: sweeps use rk4 (fixed steps per forcing period)")
    from ..io import check_memory

    check_memory(2.0 * len(values) * n_r * 8 * 8 * 2, f"sweep: {len(values)} values x {n_r} recorded periods",
                 "sweep fewer values (sweep.num) or record fewer periods (sweep.record_periods)")
    cast = int if isinstance(config[param], int) else float
    configs = {}

    def build(value: float) -> SweepPoint:
        try:
            cfg = config.replace({param: cast(value)})
        except ConfigError as exc:
            raise ConfigError(f"sweep value {value!r}: {exc}") from None
        model = HalfCar.from_config(cfg)
        if model.road.period is None:
            raise ConfigError(f"road.kind: sweeps need a periodic road, got {cfg.road.kind!r}")
        configs[value] = cfg
        return SweepPoint(model.system, model.road.period, cfg.solver.steps_per_period, len(model.output_names),
                          cfg.solver.divergence_bound, cfg.solver.trajectory == "fast")

    key = f"{config.digest()}|{param}|{np.asarray(values).tobytes().hex()}|{n_t}|{n_r}"
    raw = sweep_core(build, values, n_states=8, transient_periods=n_t, record_periods=n_r, progress=progress,
                     checkpoint=checkpoint, checkpoint_key=hashlib.sha256(key.encode()).hexdigest(),
                     checkpoint_every_s=checkpoint_every_s)
    channels = HalfCar.state_names + HalfCar.output_names
    liftoff = raw.nonpositive[:, :, list(HalfCar.tire_outputs)]
    on_stops = 1.0 - raw.nonpositive[:, :, list(HalfCar.stop_outputs)]  # time with a stop force > 0

    def limits(value):
        return validity.Limits.from_config(configs[value] if value in configs else config.replace({param: cast(value)}))

    nonphysical = np.zeros_like(raw.failed)
    flags = np.zeros(raw.failed.shape, dtype=np.int16)
    reason = raw.reason.copy()
    for d in range(2):
        for i in range(values.size):
            if raw.failed[d, i]:
                continue
            why = validity.check(limits(values[i]), dict(zip(channels, raw.max_abs[d, i])),
                                 {"front": liftoff[d, i, 0], "rear": liftoff[d, i, 1]})
            nonphysical[d, i] = bool(why)
            flags[d, i] = validity.flag_bits(why)
            reason[d, i] = "; ".join(f.message for f in why)
    res = SweepResult(config, param, values, channels, raw.max_abs, raw.rms, raw.strobe, raw.period, liftoff,
                      raw.failed, nonphysical, reason.astype(str), on_stops=on_stops, flags=flags)
    # coexisting attractors: at least one branch periodic (two chaotic branches differ without bistability);
    # hysteresis is reported even where flagged non-physical, and the flags say so
    ok = (raw.period > 0).any(axis=0) & ~raw.failed.any(axis=0)
    jumps = detect_jumps(values, {name: res.channel(name) for name in JUMP_VARIABLES}, ok,
                         tolerance=config.sweep.jump_tolerance)
    bad = nonphysical.any(axis=0)
    jumps = [Jump(j.f_low, j.f_high, j.jumps_up, j.jumps_down,
                  bool(bad[(values >= j.f_low) & (values <= j.f_high)].any())) for j in jumps]
    return SweepResult(config, param, values, channels, raw.max_abs, raw.rms, raw.strobe, raw.period, liftoff,
                       raw.failed, nonphysical, reason.astype(str), jumps, on_stops=on_stops, flags=flags)


def _largest_step(values, branch, lo, hi, downward=False):
    """(value before, value after, change) of the largest step of a branch, in its sweep direction."""
    seg = branch[lo:hi + 1]
    if seg.size < 2 or not np.all(np.isfinite(seg)):
        return (float(values[lo]), float(values[hi]), 0.0)
    k = int(np.argmax(np.abs(np.diff(seg))))
    if downward:
        return (float(values[lo + k + 1]), float(values[lo + k]), float(seg[k] - seg[k + 1]))
    return (float(values[lo + k]), float(values[lo + k + 1]), float(seg[k + 1] - seg[k]))


def detect_jumps(values: np.ndarray, branches: dict, ok: np.ndarray, *, tolerance: float) -> list[Jump]:
    """Hysteresis intervals (module docstring).

    ``branches``: name -> (2, num) array of max |.| on the up and down sweep;
    ``ok``: (num,) mask of the values that may count (the car's sweep: at least one
    branch periodic, neither diverged).
    """
    differ = np.zeros(values.size, dtype=bool)
    for branch in branches.values():
        up, down = branch
        both = np.concatenate([up[ok], down[ok]])
        if both.size == 0:
            continue
        scale = np.nanmax(both) - np.nanmin(both)
        if scale <= 0:
            continue
        differ |= ok & (np.abs(up - down) > tolerance * scale)
    jumps = []
    i = 0
    n = values.size
    while i < n:
        if not differ[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and differ[j + 1]:
            j += 1
        lo, hi = max(i - JUMP_SEARCH, 0), min(j + JUMP_SEARCH, n - 1)
        up_j = {name: _largest_step(values, b[0], lo, hi) for name, b in branches.items()}
        dn_j = {name: _largest_step(values, b[1], lo, hi, downward=True) for name, b in branches.items()}
        jumps.append(Jump(float(values[i]), float(values[j]), up_j, dn_j))
        i = j + 1
    return jumps
