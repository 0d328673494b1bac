"""Estimated sizes [bytes] of each command's outputs, for the free-space check made before the work
(:func:`ridechaos.outputs.check_outputs`).  Upper estimates from the layout of the written variables: float64
values, 8 states and 8-9 outputs per kept sample, plus :data:`SMALL_BYTES` of metadata."""

from __future__ import annotations

import math

from ..config import Config

#: a figure; a small file (a summary, a table, a TOML, a NetCDF of a few arrays)
FIGURE_BYTES = 1 << 20
SMALL_BYTES = 64 << 10
#: float64 values per kept sample of a trajectory: time, 8 states and 8 outputs
_PER_SAMPLE = 17 * 8


def trajectory_bytes(cfg: Config, periods: float | None, duration: float | None, stride: int) -> float:
    """A simulation's NetCDF file: its run length (``periods`` forcing periods or ``duration`` [s]) over the
    nominal step (:func:`ridechaos.simulation.step_size`), every ``stride``-th step kept."""
    from ..models.halfcar import HalfCar
    from ..simulation import step_size

    period = HalfCar.from_config(cfg).road.period
    if periods is not None and period is not None:
        duration = periods * period
    if duration is None or not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        return SMALL_BYTES  # simulate() names the problem
    h = step_size(cfg, period)
    return (duration / h / max(int(stride), 1) + 1) * _PER_SAMPLE + SMALL_BYTES


def sweep_bytes(cfg: Config) -> float:
    """An up/down sweep: both directions, the recorded periods of 8 states per value."""
    return 2 * cfg.sweep.num * (cfg.sweep.record_periods + 8) * 8 * 8 + SMALL_BYTES


def bifurcation_bytes(cfg: Config) -> float:
    """A bifurcation diagram: the recorded stroboscopic samples per swept value."""
    return cfg.sweep.num * (cfg.sweep.record_periods + 8) * 8 + SMALL_BYTES


def lyapunov_bytes(periods: int) -> float:
    """The exponents and their running estimates, once per measured period."""
    return periods * 8 * 8 + SMALL_BYTES


def poincare_bytes(periods: int, plane: bool) -> float:
    """The section's points: one per period (stroboscopic), up to four per period (a plane)."""
    return periods * _PER_SAMPLE * (4 if plane else 1) + SMALL_BYTES


def control_bytes(cfg: Config) -> float:
    """One controlled run: the uncontrolled and controlled periods, every ``control.output_stride``-th step."""
    c = cfg.control
    return (c.on_periods + c.periods) * cfg.solver.steps_per_period / max(c.output_stride, 1) * _PER_SAMPLE \
        + SMALL_BYTES


def stability_bytes(n_map: int) -> float:
    """A gain or delay map: two values per point."""
    return 16 * n_map + SMALL_BYTES


def ride_bytes(n_speeds: int, realisations: int) -> float:
    """Ride against speed: about 40 figures per run."""
    return 64.0 * n_speeds * realisations * 40 + SMALL_BYTES


def robustness_bytes(cfg: Config, samples: int | None) -> float:
    """The Monte Carlo's factors and verdicts per plant."""
    return 2048 * max(cfg.robustness.samples if samples is None else samples, 0) + SMALL_BYTES
