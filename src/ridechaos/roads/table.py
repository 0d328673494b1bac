"""``iso8608`` and ``table``: two profiles (front, rear) on a uniform time grid with their exact time
derivatives, interpolated by cubic Hermite polynomials (C1, 4th-order accurate); held constant with zero rate
outside the grid.  Packed data ``(nodes (n, 4) = [z_f, dz_f, z_r, dz_r], (t_first, dt))``.

``iso8608``: a random profile of an ISO 8608 class (:func:`ridechaos.roads.iso8608_profile`) at
``road.speed``, the rear wheel one wheelbase behind.  ``table``: a CSV ``time_s, front_m[, rear_m]``
resampled by a natural cubic spline (scipy) at its smallest time step.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._jit import njit
from ..config import Config, ConfigError
from ..integrate.plugins import register_road
from . import MAX_TABLE_NODES, Road, iso8608_profile

ROAD = {"name": ["iso8608", "table"], "order": 20, "periodic": False,
        "doc": "an ISO 8608 random profile at road.speed, or a CSV time table (road.table_file)"}


@njit(inline="always")
def _hermite(tau, x0, x1, d0, d1, dt):
    """Cubic Hermite value and derivative on one interval (tau in [0, 1], dt the interval)."""
    tau2 = tau * tau
    tau3 = tau2 * tau
    val = (2 * tau3 - 3 * tau2 + 1) * x0 + (tau3 - 2 * tau2 + tau) * dt * d0 + (-2 * tau3 + 3 * tau2) * x1 \
        + (tau3 - tau2) * dt * d1
    der = ((6 * tau2 - 6 * tau) * (x0 - x1)) / dt + (3 * tau2 - 4 * tau + 1) * d0 + (3 * tau2 - 2 * tau) * d1
    return val, der


@njit(inline="always")
def _table_channel(t, tab, t_first, dt, ch):
    n = tab.shape[0]
    x = (t - t_first) / dt
    if x <= 0.0:
        return tab[0, 2 * ch], 0.0
    if x >= n - 1:
        return tab[n - 1, 2 * ch], 0.0
    i = int(x)
    return _hermite(x - i, tab[i, 2 * ch], tab[i + 1, 2 * ch], tab[i, 2 * ch + 1], tab[i + 1, 2 * ch + 1], dt)


@njit(inline="always")
def evaluate(t, rp):
    tab, grid = rp[1]
    zf, vf = _table_channel(t, tab, grid[0], grid[1], 0)
    zr, vr = _table_channel(t, tab, grid[0], grid[1], 1)
    return zf, zr, vf, vr


TABLE = register_road("table", evaluate)


def _pack_table(t_first: float, dt: float, zf, dzf, zr, dzr) -> tuple:
    return (np.ascontiguousarray(np.column_stack([zf, dzf, zr, dzr]), dtype=np.float64), (float(t_first), float(dt)))


def _read_table(path: str) -> np.ndarray:
    try:
        data = np.loadtxt(path, delimiter=",", comments="#", ndmin=2, skiprows=_header_rows(path))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"road.table_file: cannot read {path!r} as CSV ({type(exc).__name__})") from None
    if data.shape[1] not in (2, 3) or data.shape[0] < 2:
        raise ConfigError(f"road.table_file: expected >= 2 rows of 2 or 3 columns (time_s, front_m[, rear_m]), "
                          f"got shape {data.shape}")
    if not np.all(np.isfinite(data)):
        raise ConfigError(f"road.table_file: {path!r} contains non-finite values")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ConfigError(f"road.table_file: times in {path!r} must be strictly increasing")
    return data


def _header_rows(path: str) -> int:
    try:
        with open(path, encoding="utf-8") as fh:
            first = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"road.table_file: cannot read {path!r} ({type(exc).__name__})") from None
    try:
        [float(x) for x in first.split(",")]
        return 0
    except ValueError:
        return 1


def _table_from_csv(cfg: Config) -> np.ndarray:
    from scipy.interpolate import CubicSpline

    path = cfg.road.table_file
    if not Path(path).is_file():
        raise ConfigError(f"road.table_file: no such file {path!r}")
    data = _read_table(path)
    t = data[:, 0]
    steps = np.diff(t)
    span = float(t[-1] - t[0])
    intervals = int(math.ceil(span / float(steps.min()) * (1 - 1e-12)))  # a grid no coarser than the data
    n = intervals + 1
    if n > MAX_TABLE_NODES:
        raise ConfigError(f"road.table_file: resampling {path!r} at its smallest time step {steps.min():.3g} s needs "
                          f"{n} nodes (> {MAX_TABLE_NODES}); resample the file more evenly")
    dt = span / intervals  # uniform, ending exactly at the last time
    grid = t[0] + dt * np.arange(n)
    grid[-1] = t[-1]
    front = CubicSpline(t, data[:, 1], bc_type="natural")
    zf, dzf = front(grid), front(grid, 1)
    if data.shape[1] == 3:
        rear = CubicSpline(t, data[:, 2], bc_type="natural")
        zr, dzr = rear(grid), rear(grid, 1)
    else:
        delayed = np.clip(grid - cfg.road.table_delay, t[0], t[-1])
        zr = front(delayed)
        dzr = np.where(grid - cfg.road.table_delay > t[0], front(delayed, 1), 0.0)
    return _pack_table(float(t[0]), dt, zf, dzf, zr, dzr)


def make(cfg: Config) -> Road:
    r = cfg.road
    wheelbase = cfg.vehicle.lf + cfg.vehicle.lr
    if r.kind == "iso8608":
        # at least 20 nodes per shortest wavelength (Hermite error < 2e-3 relative), and a whole number m of
        # nodes per wheelbase, so the front profile is the rear one m nodes ahead (one profile computed)
        m = int(math.ceil(wheelbase * 20.0 * r.n_max))
        ds = wheelbase / m
        dt = ds / r.speed
        nodes = int(math.ceil(r.length / ds)) + 1
        if (nodes + m) * r.n_waves > 50 * MAX_TABLE_NODES or nodes + m > MAX_TABLE_NODES:
            raise ConfigError(f"road.length: {r.length:g} m at 20 nodes per shortest wave (n_max = {r.n_max:g} "
                              f"cycles/m) x {r.n_waves} harmonics is too large; shorten the road or lower n_max")
        z, dz = iso8608_profile(r.iso_class, ds * np.arange(nodes + m), seed=r.seed, n_min=r.n_min, n_max=r.n_max,
                                n_waves=r.n_waves)
        z_r, dz_r, z_f, dz_f = z[:nodes], dz[:nodes], z[m:], dz[m:]
        return Road("iso8608", (TABLE.tag, _pack_table(0.0, dt, z_f, r.speed * dz_f, z_r, r.speed * dz_r)), None,
                    f"ISO 8608 class {r.iso_class} at v={r.speed:g} m/s, seed {r.seed}, {r.length:g} m")
    return Road("table", (TABLE.tag, _table_from_csv(cfg)), None, f"table {cfg.road.table_file}")
