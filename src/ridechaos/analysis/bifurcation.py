"""Bifurcation diagram: stroboscopic samples of one state against a parameter, with or without continuation.

At each value of the parameter the car runs ``transient_periods`` forcing
periods, then ``record_periods`` stroboscopic samples of the chosen state are
kept: one point for a period-1 response, n points for period n, a cloud for
quasi-periodic or chaotic motion.  With continuation the previous value's
final state starts the next (a branch is followed, as in the up/down sweeps);
without it every value starts from rest.

Reference: S. H. Strogatz, Nonlinear Dynamics and Chaos, 2nd ed., Westview (2015), sec. 10.2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..config import Config, ConfigError
from ..models.halfcar import STATE_NAMES, STATE_UNITS, HalfCar
from .sweep import SweepPoint, swept_values, sweep_core

__all__ = ["BifurcationResult", "bifurcation"]


@dataclass(frozen=True)
class BifurcationResult:
    """Stroboscopic samples against the parameter.

    Attributes
    ----------
    param : str
    values : (num,) array
    state : str
    samples : (num, record_periods) array of the state at t = kT (NaN where the run failed: ``failed``)
    period : (num,) int array, detected stroboscopic period (0: none up to 8)
    failed : (num,) bool array
    continuation : bool
    success, message
    """

    param: str
    values: np.ndarray
    state: str
    samples: np.ndarray
    period: np.ndarray
    failed: np.ndarray
    continuation: bool
    success: bool = True
    message: str = "completed"

    def summary(self) -> dict:
        return {"param": self.param, "state": self.state, "values": [float(v) for v in self.values],
                "period": [int(p) for p in self.period], "failed": [float(v) for v in self.values[self.failed]],
                "continuation": self.continuation, "success": self.success, "message": self.message}

    def to_dataset(self):
        import xarray as xr

        dim = self.param.split(".")[-1]
        unit = dict(zip(STATE_NAMES, STATE_UNITS))[self.state]
        return xr.Dataset(
            {f"strobe_{self.state}": ((dim, "sample"), self.samples, {"units": unit}),
             "period": (dim, self.period), "failed": (dim, self.failed.astype(np.int8))},
            coords={dim: (dim, self.values, {"long_name": self.param})},
            attrs={"param": self.param, "state": self.state, "continuation": int(self.continuation),
                   "success": int(self.success), "message": self.message})


def bifurcation(config: Config, *, param: str | None = None, values: np.ndarray | None = None, state: str = "x_b",
                continuation: bool = True, transient_periods: int | None = None, record_periods: int | None = None,
                progress: Callable[[int, int], None] | None = None) -> BifurcationResult:
    """Bifurcation diagram of ``state`` against ``param`` (defaults from the [sweep] section)."""
    if state not in STATE_NAMES:
        raise ConfigError(f"--state: unknown state {state!r}; one of {', '.join(STATE_NAMES)}")
    sw = config.sweep
    param, values = swept_values(config, param, values)
    cast = int if isinstance(config[param], int) else float

    def build(value: float) -> SweepPoint:
        cfg = config.replace({param: cast(value)})
        model = HalfCar.from_config(cfg)
        if model.road.period is None:
            raise ConfigError(f"road.kind: a bifurcation diagram needs a periodic road, got {cfg.road.kind!r}")
        return SweepPoint(model.system, model.road.period, cfg.solver.steps_per_period, 0, cfg.solver.divergence_bound,
                          cfg.solver.trajectory == "fast")

    raw = sweep_core(build, values, n_states=8, transient_periods=sw.transient_periods if transient_periods is None
                     else transient_periods, record_periods=sw.record_periods if record_periods is None
                     else record_periods, progress=progress, continuation=continuation, directions=1)
    k = STATE_NAMES.index(state)
    return BifurcationResult(param, values, state, raw.strobe[0, :, :, k], raw.period[0], raw.failed[0], continuation)
