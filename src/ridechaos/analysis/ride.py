"""Ride over a speed range: ISO 2631-1 comfort, road holding and travel against speed (``ridechaos ride``).

For every speed v and realisation k the car drives ``duration`` seconds of its road: an ISO 8608 class
(``road.kind = iso8608``; realisation k is the seed ``road.seed + k``, the profile long enough for the run)
or a sinusoidal road of fixed wavelength (``wavelength``: deterministic, one realisation).  Each run's
ride figures (:func:`ridechaos.metrics.ride_metrics`) are taken over (``transient``, ``duration``) from the
kept trajectory at >= :data:`SAMPLE_RATE_HZ`.  Per speed the realisations give a mean and a 95 %
confidence band of the mean, mean +- t_(0.975, R-1) s / sqrt(R) (Student t; none for R = 1).

The runs are independent and each is one call of the compiled kernel; building an ISO 8608 profile is
O(nodes x harmonics) rotations (:func:`ridechaos.roads.iso8608_profile`), which dominates at high speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import Config, ConfigError

__all__ = ["RideResult", "ride", "SAMPLE_RATE_HZ"]

#: Lowest sample rate [Hz] of the kept trajectory: the Wk and We weightings reach 80-100 Hz.
SAMPLE_RATE_HZ = 400.0
#: The figures drawn and tabulated against speed (keys of ridechaos.metrics.ride_metrics).
PLOTTED = ("a_w_heave_m_s2", "a_w_seat_m_s2", "vdv_heave_m_s1_75", "dlc_front", "dlc_rear",
           "travel_rms_front_m", "travel_rms_rear_m")


@dataclass
class RideResult:
    """``values[key]``: (n_speeds, n_realisations) per scalar figure of :func:`ridechaos.metrics.ride_metrics`
    (NaN where a run failed, ``failed`` says which and ``messages`` why); ``comfort`` the comfort reaction
    of each run's seat a_w."""

    config: Config
    speeds: np.ndarray
    realisations: int
    duration: float
    transient: float
    values: dict
    comfort: list
    failed: np.ndarray
    messages: list = field(default_factory=list)

    def mean(self, key: str) -> np.ndarray:
        v = self.values[key]
        ok = np.isfinite(v)
        return np.array([np.mean(r[o]) if o.any() else math.nan for r, o in zip(v, ok)])

    def band(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """The 95 % confidence band of the mean over the realisations (equal to the mean for one)."""
        from scipy.stats import t as student

        v = self.values[key]
        lo, hi = np.full(len(v), math.nan), np.full(len(v), math.nan)
        for i, r in enumerate(v):
            r = r[np.isfinite(r)]
            if r.size == 1:
                lo[i] = hi[i] = r[0]
            elif r.size > 1:
                h = student.ppf(0.975, r.size - 1) * np.std(r, ddof=1) / math.sqrt(r.size)
                lo[i], hi[i] = r.mean() - h, r.mean() + h
        return lo, hi

    def text(self) -> str:
        """One line per speed: the mean seat a_w [m/s^2], the mean rear DLC and the comfort reaction."""
        sm = self.summary()
        n = len(sm["speeds_kmh"])
        aw = sm.get("a_w_seat_m_s2", {}).get("mean", [None] * n)
        dlc = sm.get("dlc_rear", {}).get("mean", [None] * n)
        word = sm["comfort_reaction_of_the_mean_seat_a_w"] or [""] * n
        fmt = lambda v: "None" if v is None else format(v, ".3f")  # noqa: E731
        return "\n".join(f"{v:7.1f} km/h  a_w seat {fmt(aw[i])} m/s^2  DLC rear {fmt(dlc[i])}  {word[i]}"
                         for i, v in enumerate(sm["speeds_kmh"]))

    def summary(self) -> dict:
        out = {"road": self.config.road.kind, "speeds_kmh": [float(v * 3.6) for v in self.speeds],
               "realisations": self.realisations, "duration_s": self.duration, "transient_s": self.transient,
               "failed_runs": int(self.failed.sum()), "messages": self.messages}
        for k in self.values:
            lo, hi = self.band(k)
            out[k] = {"mean": [_num(x) for x in self.mean(k)], "band95": [[_num(a), _num(b)] for a, b in zip(lo, hi)]}
        out["comfort_reaction_of_the_mean_seat_a_w"] = [_band_word(x) for x in self.mean("a_w_seat_m_s2")] \
            if "a_w_seat_m_s2" in self.values else []
        return out

    def to_dataset(self):
        import xarray as xr

        data = {k: (("speed", "realisation"), v, {"units": _unit(k), "long_name": k}) for k, v in self.values.items()}
        data["failed"] = (("speed", "realisation"), self.failed.astype(np.int8))
        data["comfort_reaction"] = (("speed", "realisation"), np.array(self.comfort, dtype=str))
        return xr.Dataset(data, coords={"speed": ("speed", self.speeds, {"units": "m/s"}),
                                        "realisation": ("realisation", np.arange(self.realisations))},
                          attrs={"config_toml": self.config.to_toml(), "config_sha256": self.config.digest(),
                                 "duration_s": self.duration, "transient_s": self.transient,
                                 "road": self.config.road.kind})


def _num(x):
    return float(x) if np.isfinite(x) else None


def _band_word(a_w):
    from ..metrics import comfort_reaction

    return comfort_reaction(float(a_w)) if np.isfinite(a_w) else None


def _unit(key: str) -> str:
    for suffix, unit in (("_m_s2", "m/s^2"), ("_rad_s2", "rad/s^2"), ("_m_s1_75", "m/s^1.75"), ("_m", "m"),
                         ("_n", "N")):
        if key.endswith(suffix):
            return unit
    return "1"


def ride(config: Config, speeds, *, realisations: int = 1, duration: float = 60.0, transient: float = 10.0,
         progress=None) -> RideResult:
    """Ride figures of the car of ``config`` at each speed [m/s] (module docstring); ``progress(done, total)``."""
    from ..metrics import ride_metrics
    from ..simulation import simulate

    speeds = np.asarray(speeds, dtype=float)
    kind = config.road.kind
    if kind not in ("iso8608", "wavelength"):
        raise ConfigError(f"road.kind: ride drives a road at a speed: iso8608 or wavelength, got {kind!r}")
    if speeds.size == 0 or not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
        raise ConfigError("--speeds-kmh: the speeds must be finite and > 0")
    if not 1 <= realisations <= 10**4:
        raise ConfigError(f"--realisations: expected 1 .. 10000, got {realisations}")
    if kind == "wavelength" and realisations != 1:
        raise ConfigError("--realisations: a wavelength road is deterministic: give 1 (or use road.kind = iso8608)")
    if not (math.isfinite(duration) and duration > 0 and math.isfinite(transient) and 0 <= transient < duration):
        raise ConfigError(f"--duration/--transient: need 0 <= transient < duration, got {transient!r}, {duration!r}")
    dt = config.solver.dt
    if config.solver.method != "rk4":
        raise ConfigError("solver.method: ride keeps a uniform trajectory; use the fixed-step rk4 solver")
    stride = max(1, int(math.floor(1.0 / (SAMPLE_RATE_HZ * dt) + 1e-9)))
    if 1.0 / (stride * dt) < SAMPLE_RATE_HZ * (1 - 1e-9):
        raise ConfigError(f"solver.dt: {dt:g} s samples below {SAMPLE_RATE_HZ:g} Hz; the weightings need more")
    wheelbase = config.vehicle.lf + config.vehicle.lr
    n, R = speeds.size, int(realisations)
    values: dict[str, np.ndarray] = {}
    comfort = [[None] * R for _ in range(n)]
    failed = np.zeros((n, R), dtype=bool)
    messages = []
    total = n * R
    for i, v in enumerate(speeds):
        for k in range(R):
            upd = {"road.speed": float(v)}
            if kind == "iso8608":
                upd |= {"road.seed": config.road.seed + k,
                        "road.length": max(config.road.length, v * duration + wheelbase + 1.0)}
            cfg = config.replace(upd)
            run = simulate(cfg, duration=duration, output_stride=stride, window=(transient, duration))
            if not run.success:
                failed[i, k] = True
                messages.append(f"{v * 3.6:.4g} km/h, realisation {k}: {run.message}")
            else:
                s = run.ride_series()
                m = ride_metrics(run.time, heave_acc=s["heave_acceleration"], pitch_acc=s["pitch_acceleration"],
                                 seat_acc=s["seat_acceleration"], tire_force_f=run.outputs[:, 4],
                                 tire_force_r=run.outputs[:, 5], static_tire_f=run.static.tire_force_f,
                                 static_tire_r=run.static.tire_force_r, deflection_f=run.outputs[:, 6],
                                 deflection_r=run.outputs[:, 7], travel_available=cfg.ride.travel_available,
                                 window=(transient, duration), min_load_fraction=cfg.ride.min_load_fraction)
                for key, x in m.items():
                    if isinstance(x, (int, float)) and not isinstance(x, bool):
                        if key not in values:
                            values[key] = np.full((n, R), math.nan)
                        values[key][i, k] = float(x)
                comfort[i][k] = m.get("comfort_reaction")
            if progress is not None:
                progress(i * R + k + 1, total)
    return RideResult(config, speeds, R, float(duration), float(transient), values, comfort, failed, messages)
