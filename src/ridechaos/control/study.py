"""The control studies of the CLI (and, for the stability study, the report): one controlled case with its
verdict, and the closed-loop stability study (error eigenvalues, Floquet multipliers, Pyragas gain and delay
maps).  The command line
parses and prints; what is decided (the chaos-removed verdict, which orbit a gain map linearises about,
what a map point means) is decided here."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import Config, ConfigError
from . import plugin

__all__ = ["CONTROL_DEFAULTS", "METRIC_TABLE_KEYS", "StabilityStudy", "check_stability", "controller_names",
           "metrics_row", "run_controlled", "run_text", "stability"]

#: The control commands' own defaults: the paper's chaotic case (4.2 Hz, docs/paper-notes.md), unless the
#: configuration file or --set gives the frequency.
CONTROL_DEFAULTS = {"road.frequency": 4.2}


#: The metrics of the comparison table (``control --compare``), in its column order; a per-side metric
#: becomes one column per side.
METRIC_TABLE_KEYS = ("settling_time_s", "settling_time_orbit_s", "overshoot", "force_rms_n", "force_peak_n",
                     "sws_peak_m", "power_paper_eq14_w", "power_eq14_velocity_w", "mechanical_power_mean_w",
                     "energy_j", "chattering_index_n2", "iso2631_wk_rms_m_s2", "dynamic_tire_load_rms",
                     "liftoff_fraction", "largest_lyapunov_exponent", "chaos_removed")


def controller_names(config: Config, controller: str | None = None, compare: str | None = None) -> list[str]:
    """The controllers a control command runs: the comma-separated ``compare`` list, else ``controller``, else
    ``control.kind``; each must be declared, none twice (its files would overwrite each other)."""
    from .. import registry

    names = [c.strip() for c in compare.split(",")] if compare else [controller or config.control.kind]
    if len(set(names)) != len(names):
        raise ConfigError(f"--compare: {compare!r} names a controller twice (its files would overwrite each other)")
    for n in names:
        registry.controller(n, "--compare" if compare else "--controller")
    return names


def metrics_row(m: dict) -> dict:
    """One row of the comparison table from a run's metrics: :data:`METRIC_TABLE_KEYS`, and ``undefined``
    naming those of them that are undefined (NaN; their reasons are in the JSON and the NetCDF)."""
    row = {}
    for k in METRIC_TABLE_KEYS:
        v = m.get(k)
        if isinstance(v, dict):
            for side, x in v.items():
                row[f"{k}_{side}"] = x
        else:
            row[k] = v
    row["undefined"] = "; ".join(k for k in m.get("undefined", {}) if k.split(".")[0] in METRIC_TABLE_KEYS)
    return row


def run_controlled(config: Config, name: str, *, lle: bool = True, checkpoint: str | None = None,
                   lle_checkpoint: str | None = None):
    """``name`` on ``config``: :func:`~ridechaos.control.closedloop.simulate_controlled`, then (``lle``) the
    closed loop's largest Lyapunov exponent (:func:`~ridechaos.control.closedloop.closed_loop_lle`) and the
    verdict with it (:func:`ridechaos.metrics.chaos_removed`).  Returns the :class:`~ridechaos.control.closedloop.ControlledRun`."""
    from ..metrics import chaos_removed, explain_undefined
    from .closedloop import closed_loop_lle, simulate_controlled

    plugin.get(name)
    run = simulate_controlled(config, name, checkpoint=checkpoint)
    if lle:
        m = run.metrics
        m["largest_lyapunov_exponent"] = closed_loop_lle(config, name, checkpoint=lle_checkpoint)
        m["chaos_removed"] = chaos_removed(m["strobe_converged"], m["largest_lyapunov_exponent"])
        run.metrics = explain_undefined(m)
    return run


@dataclass
class StabilityStudy:
    """The stability study of one controller: ``summary`` (JSON-ready: the sliding design's error
    eigenvalues and the paper's, the controlled orbit's Floquet summary, and the map summaries), the
    controlled orbit's :class:`~ridechaos.control.floquet.ControlledFloquet` ``floquet``, the error
    eigenvalues ``eigenvalues`` and the gain or delay map as an ``xarray.Dataset`` (None without a map)."""

    summary: dict
    floquet: object
    eigenvalues: dict
    dataset: object = None
    extra: dict = field(default_factory=dict)

    def text(self, name: str) -> str:
        """The eigenvalues beside the paper's, the controlled orbit's multipliers and the map summaries."""
        from .sliding_delayed import PAPER_EIGENVALUES

        fmt = lambda z: f"{z.real:.3f}{z.imag:+.3f}j" if abs(z.imag) > 0 else f"{z.real:.3f}"  # noqa: E731
        eig, fl = self.eigenvalues, self.floquet
        lines = ["sliding error eigenvalues (ours):  heave " + ", ".join(fmt(z) for z in eig["heave"])
                 + ";  pitch " + ", ".join(fmt(z) for z in eig["pitch"]),
                 "paper:                             " + ", ".join(fmt(complex(z)) for z in PAPER_EIGENVALUES),
                 f"{name}: controlled orbit multipliers |mu| = " + ", ".join(f"{abs(z):.4f}" for z in fl.multipliers[:6])
                 + f"  ({'stable' if fl.stable else 'UNSTABLE'}; fixed-point residual {fl.residual:.1e})"]
        if "delay_map" in self.summary:
            g = self.summary["delay_map"]
            lines.append(f"delay map: the loop settles on a T-periodic orbit at {g['settled_fraction']:.0%} of the "
                         f"points, stable there at {g['stable_fraction']:.0%}")
        if "gain_map" in self.summary:
            g = self.summary["gain_map"]
            lines.append(f"gain map: {g['stable_fraction']:.0%} of the gains stabilise the UPO "
                         f"(uncontrolled max |mu| = {g['upo_max_abs_multiplier']:.4f})")
        return "\n".join(lines)


def run_text(run) -> str:
    """The summary of one controlled run (``ridechaos control``): the status and switch-on time, the verdict,
    settling time, RMS forces and the power by the paper's eq. (14), beside the paper's figures."""
    m = run.metrics
    lines = [f"{run.controller}: {run.status.message}; control on at {run.t_on:.2f} s"]
    if "force_rms_n" not in m:  # the run failed before anything could be measured
        return lines[0]
    p, pv, f = m["power_paper_eq14_w"], m["power_eq14_velocity_w"], m["force_rms_n"]
    lines += [f"  chaos removed: {m['chaos_removed']}  (strobe increment {m.get('strobe_increment_last_m')})",
              f"  settling time {m.get('settling_time_s')} s; force RMS front {f['front']:.1f} N, rear {f['rear']:.1f} N",
              f"  power (paper eq. 14) front {p['front']:.1f} W, rear {p['rear']:.1f} W (paper: 1211.7 W, 411.4 W); "
              f"with the suspension velocity front {pv['front']:.1f} W, rear {pv['rear']:.1f} W"]
    return "\n".join(lines)


def check_stability(config: Config, name: str, *, kv_heave=None, kv_pitch=None, tau_periods=None) -> int:
    """The inputs of :func:`stability` checked before any work: a :class:`ConfigError` naming the option.
    Returns the number of points of the gain or delay map (0 without one)."""
    from .. import registry

    plugin.get(name)
    if tau_periods is not None and (kv_pitch is None or kv_heave is not None):
        raise ConfigError("--tau: give it with --kv-pitch (and without --kv-heave) for the delay map")
    if tau_periods is None and (kv_heave is None) != (kv_pitch is None):
        raise ConfigError("--kv-heave/--kv-pitch: give both for a gain map")
    if tau_periods is not None and not np.all(tau_periods > 0):
        raise ConfigError("--tau: the delays must be > 0 forcing periods, got "
                          + ", ".join(f"{v:g}" for v in np.asarray(tau_periods).ravel()))
    if tau_periods is not None and not registry.road(config.road.kind).periodic:
        raise ConfigError("--tau: the delay map needs a periodic road (tau in forcing periods)")
    size = lambda a: 0 if a is None else np.asarray(a).size  # noqa: E731
    return size(kv_pitch) * (size(kv_heave) if kv_heave is not None else size(tau_periods))


def stability(config: Config, name: str, *, kv_heave: np.ndarray | None = None, kv_pitch: np.ndarray | None = None,
              tau_periods: np.ndarray | None = None, progress=None) -> StabilityStudy:
    """Closed-loop stability of ``name`` at ``config``.

    Always: the sliding design's error eigenvalues (:func:`~ridechaos.control.sliding_delayed.error_eigenvalues`)
    beside the paper's, and the Floquet multipliers of the controlled orbit
    (:func:`~ridechaos.control.floquet.controlled_floquet`).  With ``kv_heave`` and ``kv_pitch`` [N s/m,
    N m s/rad]: the map of Pyragas gains that stabilise the period-1 UPO (max |multiplier| < 1), the UPO
    found by Newton shooting from where the Pyragas loop settles.  With ``tau_periods`` and ``kv_pitch``: the
    Pyragas delay map (tau in forcing periods; each point runs the loop to its own orbit).

    Raises
    ------
    ConfigError
        For a map on a non-periodic road, or inconsistent map axes.
    ridechaos.analysis.orbits.RunFailed
        When the period-1 orbit of the gain map is not found.
    """
    import xarray as xr

    from ..analysis.orbits import RunFailed, find_periodic_orbit
    from ..roads import make_road
    from .floquet import controlled_floquet, pyragas_delay_map, pyragas_gain_map
    from .sliding_delayed import PAPER_EIGENVALUES, error_eigenvalues

    check_stability(config, name, kv_heave=kv_heave, kv_pitch=kv_pitch, tau_periods=tau_periods)
    eig = error_eigenvalues(config)
    fl = controlled_floquet(config, name)
    summary = {"sliding_error_eigenvalues": {k: [[z.real, z.imag] for z in v] for k, v in eig.items()},
               "paper_eigenvalues": [[complex(z).real, complex(z).imag] for z in PAPER_EIGENVALUES],
               "floquet": fl.summary()}
    ds = None
    if tau_periods is not None:
        T = make_road(config).period
        m, res = pyragas_delay_map(config, kv_pitch, tau_periods * T, progress=progress)
        ds = xr.Dataset({"max_abs_multiplier": (("kv_pitch", "tau_periods"), m),
                         "fixed_point_residual": (("kv_pitch", "tau_periods"), res)},
                        coords={"kv_pitch": ("kv_pitch", kv_pitch, {"units": "N m s/rad"}),
                                "tau_periods": ("tau_periods", tau_periods, {"units": "1", "long_name": "tau / T"})},
                        attrs={"road_frequency_hz": 1.0 / T, "kv_heave": config.control.pyragas_kv_heave})
        settled = res <= 1e-4  # the loop reached a T-periodic orbit (the map point is meaningful)
        summary["delay_map"] = {"stable_fraction": float(np.mean(settled & (m < 1))),
                                "settled_fraction": float(np.mean(settled))}
    if kv_heave is not None:
        from .closedloop import simulate_controlled

        run_fl = controlled_floquet(config, "pyragas", k=2) if name != "pyragas" else fl
        x = simulate_controlled(config, "pyragas", metrics=False).strobe_y[-1, :8]
        try:
            upo = find_periodic_orbit(config, guess=x)
        except RunFailed as exc:
            raise RunFailed(f"no period-1 orbit for the gain map ({exc})") from None
        if not upo.success:
            raise RunFailed(f"no period-1 orbit for the gain map ({upo.message})")
        m = pyragas_gain_map(config, upo.x0, kv_heave, kv_pitch, progress=progress)
        mu = float(np.max(np.abs(upo.multipliers)))
        ds = xr.Dataset({"max_abs_multiplier": (("kv_heave", "kv_pitch"), m)},
                        coords={"kv_heave": ("kv_heave", kv_heave, {"units": "N s/m"}),
                                "kv_pitch": ("kv_pitch", kv_pitch, {"units": "N m s/rad"})},
                        attrs={"upo_x0": upo.x0, "upo_max_abs_multiplier": mu,
                               "road_frequency_hz": 1.0 / make_road(config).period})
        summary["gain_map"] = {"stable_fraction": float(np.mean(m < 1)), "min_max_abs_multiplier": float(np.nanmin(m)),
                               "upo_max_abs_multiplier": mu, "default_gains_max_abs_multiplier": run_fl.max_abs}
    return StabilityStudy(summary, fl, eig, ds)
