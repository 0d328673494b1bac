"""The stages of ``ridechaos reproduce``: each computes one part of the study and writes its files.

A stage is a function ``(ctx) -> dict``: it reads the configuration and the plan from ``ctx`` (and the
summaries of earlier stages from ``ctx.summary``), writes its NetCDF data, figures (PNG and SVG) and
tables (CSV) under ``ctx.out`` and returns its JSON summary, from which the report's numbers are drawn.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .. import registry
from ..config import Config
from ..io import atomic_path, write_netcdf

#: A chaotic forcing frequency of the default configuration (examples/calibrate_defaults.py: up branch from rest).
CHAOTIC_FREQUENCY_HZ = 4.2
#: Quasi-periodic candidates of the frequency scan checked by a longer classification, largest exponent first.
QUASI_CANDIDATES = 3
#: The controllers compared in the control stage.
CONTROL_COMPARISON = tuple(n for n, d in registry.controllers().items() if "comparison" in d.report)
#: The controllers of the robustness stage.
ROBUSTNESS_CONTROLLERS = tuple(n for n, d in registry.controllers().items() if "robustness" in d.report)
#: The paper's speeds for f = 1.075, 1.8234, 3.6 Hz [km/h] (Sec. 3).
PAPER_SPEEDS_KMH = ((1.075, 12.92), (1.8234, 21.92), (3.6, 43.28))
#: The paper's actuator power by its eq. (14) [W] (Sec. 5), front and rear.
PAPER_POWER_W = {"front": 1211.7, "rear": 411.4}


@dataclass(frozen=True)
class Plan:
    """How much of each stage to run: the defaults, or ``--quick`` (coarser grids, fewer periods)."""

    name: str
    simulation_periods: int
    sweep_num: int | None  # None: the configuration's sweep.num
    sweep_transient: int | None
    sweep_record: int | None
    continuation_ds_max: float
    lle_transient: int
    lle_periods: int
    lle_scan_transient: int
    lle_scan_periods: int
    poincare_periods: int
    spectrum_periods: int
    map_shape: tuple
    map_periods: int
    map_transient: int
    control_on: int | None
    control_periods: int | None
    robustness_samples: int
    quasi_check: tuple  # (transient, recorded) periods of the long classification of quasi-periodic candidates
    ride_speeds: int = 7  # speeds 20-140 km/h of the ride stage
    ride_realisations: int = 4
    ride_duration: float = 60.0  # s of road per run
    curve_points: int = 200  # points per two-parameter curve and direction
    basin_side: int = 64  # the basin slice: side x side initial states
    basin_transient: int = 150
    basin_record: int = 32
    margin_phases: int = 8


PLANS = {
    "default": Plan("default", simulation_periods=200, sweep_num=None, sweep_transient=None, sweep_record=None,
                    continuation_ds_max=0.05, lle_transient=200, lle_periods=1000, lle_scan_transient=200,
                    lle_scan_periods=100, poincare_periods=2000, spectrum_periods=300, map_shape=(32, 16),
                    map_periods=100, map_transient=200, control_on=None, control_periods=None,
                    robustness_samples=20, quasi_check=(1000, 500)),
    "quick": Plan("quick", simulation_periods=60, sweep_num=41, sweep_transient=40, sweep_record=20,
                  continuation_ds_max=0.2, lle_transient=100, lle_periods=200, lle_scan_transient=100,
                  lle_scan_periods=60, poincare_periods=300, spectrum_periods=100, map_shape=(8, 6), map_periods=40,
                  map_transient=100, control_on=40, control_periods=80, robustness_samples=3,
                  quasi_check=(200, 100), ride_speeds=3, ride_realisations=1, ride_duration=20.0,
                  curve_points=40, basin_side=16, basin_transient=150, basin_record=32, margin_phases=4),
}


@dataclass
class Context:
    cfg: Config
    out: Path
    plan: Plan
    log: Callable[[str], None]
    summary: dict = field(default_factory=dict)
    files: list = field(default_factory=list)

    @property
    def chaos_cfg(self) -> Config:
        return self.cfg.replace({"road.frequency": CHAOTIC_FREQUENCY_HZ})

    @property
    def periodic(self) -> bool:
        return registry.road(self.cfg.road.kind).periodic

    def path(self, rel: str) -> Path:
        p = self.out / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        self.files.append(rel)
        return p

    def netcdf(self, ds, rel: str, cfg: Config | None = None) -> None:
        write_netcdf(ds, self.path(rel), config=cfg or self.cfg)

    def figure(self, plot, obj, rel: str, **kw) -> None:
        """A figure as PNG (embedded in the report) and SVG (for print)."""
        for ext in ("png", "svg"):
            plot(obj, self.path(f"{rel}.{ext}"), **kw)

    def table(self, rel: str, header: list, rows: list) -> None:
        with atomic_path(self.path(rel)) as tmp:
            with open(tmp, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                w.writerows(rows)


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


# --------------------------------------------------------------------------- stages

def parameters(ctx: Context) -> dict:
    """Table 1: the vehicle parameters, and the nonlinear coefficients (assumptions, not in the paper)."""
    from ..config import SCHEMA

    rows = []
    for k in SCHEMA:
        if k.section in ("vehicle", "nonlinear") or k.dotted in ("road.amplitude", "road.phase", "road.frequency"):
            assumed = k.section == "nonlinear"
            rows.append({"key": k.dotted, "value": ctx.cfg[k.dotted], "unit": k.unit, "meaning": k.doc,
                         "source": "assumed (not given in the paper)" if assumed else "paper, Table 1 / Sec. 2"})
    ctx.table("tables/table1_parameters.csv", ["key", "value", "unit", "meaning", "source"],
              [[r["key"], r["value"], r["unit"], r["meaning"], r["source"]] for r in rows])
    return {"rows": rows}


def modes(ctx: Context) -> dict:
    """Table 2 (natural frequencies beside the paper's and its ref. [10]'s) and the speed <-> frequency table."""
    from ..analysis.modes import PAPER_TABLE2_HZ, REF10_TABLE2_HZ, modes as modal
    from ..roads import KMH, speed_from_frequency

    m = modal(ctx.cfg)
    ctx.netcdf(m.to_dataset(), "data/modes.nc")
    ours = [float(f) for f in m.natural_frequencies_hz]
    ctx.table("tables/table2_natural_frequencies.csv", ["mode", "ridechaos_hz", "paper_hz", "ref10_hz"],
              [[n, f, p, r] for n, f, p, r in zip(m.mode_names, ours, PAPER_TABLE2_HZ, REF10_TABLE2_HZ)])
    lam = ctx.cfg.road.wavelength
    speeds = [{"frequency_hz": f, "speed_kmh": speed_from_frequency(f, lam) / KMH, "paper_kmh": v}
              for f, v in PAPER_SPEEDS_KMH]
    ctx.table("tables/speed_frequency.csv", ["frequency_hz", "speed_kmh", "paper_kmh"],
              [[s["frequency_hz"], s["speed_kmh"], s["paper_kmh"]] for s in speeds])
    ctx.log("      " + "  ".join(f"{f:.4f}" for f in ours) + " Hz (paper: "
            + "  ".join(f"{f:.4f}" for f in PAPER_TABLE2_HZ) + ")")
    return {"natural_frequencies_hz": ours, "paper_hz": list(PAPER_TABLE2_HZ), "ref10_hz": list(REF10_TABLE2_HZ),
            "mode_names": list(m.mode_names), "wavelength_m": lam, "speeds": speeds, "success": bool(m.success)}


def simulation(ctx: Context) -> dict:
    """One run on the defaults (time histories)."""
    from ..plots import plot_simulation
    from ..simulation import simulate

    n = ctx.plan.simulation_periods
    run = simulate(ctx.cfg, periods=n) if ctx.periodic else simulate(ctx.cfg, duration=10.0)
    ctx.netcdf(run.to_dataset(), "data/simulation.nc")
    ctx.figure(plot_simulation, run, "figures/simulation")
    ctx.log(f"      {'success' if run.success else 'FAILED'}: {run.message}")
    return run.summary() | {"periods": n}


def sweep(ctx: Context) -> dict:
    """Figure 2: the up/down sweep with its jumps, the continuation branch over them and the bifurcation
    diagram of the sweep's stroboscopic samples."""
    from ..analysis.bifurcation import BifurcationResult
    from ..analysis.continuation import continue_orbits
    from ..analysis.sweep import sweep as run_sweep
    from ..plots import plot_bifurcation, plot_branch, plot_sweep

    p = ctx.plan
    upd = {k: v for k, v in (("sweep.num", p.sweep_num), ("sweep.transient_periods", p.sweep_transient),
                             ("sweep.record_periods", p.sweep_record)) if v is not None}
    cfg = ctx.cfg.replace(upd)
    sw = run_sweep(cfg)
    ctx.netcdf(sw.to_dataset(), "data/sweep.nc")
    ctx.figure(plot_sweep, sw, "figures/figure2_sweep")
    for j in sw.jumps:
        ctx.log(f"      hysteresis [{j.f_low:.4g}, {j.f_high:.4g}]" + ("  (flagged non-physical)" if j.flagged else ""))
    out = sw.summary() | {"num": int(sw.values.size)}
    for d, name in enumerate(("up", "down")):
        bif = BifurcationResult(sw.param, sw.values, "x_b", sw.strobe[d, :, :, 0], sw.period[d],
                                sw.diverged[d] | ~np.isfinite(sw.strobe[d, :, 0, 0]), True)
        ctx.figure(plot_bifurcation, bif, f"figures/bifurcation_{name}")
    # the period-1 branch, stable and unstable, over the paper's jump band 3-5 Hz widened to the jumps in it
    near = [j for j in sw.jumps if j.f_high >= 2.5 and j.f_low <= 5.5]
    lo = min([3.0] + [j.f_low - 0.3 for j in near])
    hi = max([5.0] + [j.f_high + 0.3 for j in near])
    lo, hi = max(lo, cfg.sweep.fmin), min(hi, cfg.sweep.fmax)
    try:
        br = continue_orbits(cfg, start=lo, stop=hi, ds_max=p.continuation_ds_max)
    except Exception as exc:  # a failed continuation is reported, the study goes on
        ctx.log(f"      continuation failed: {exc}")
        out["continuation"] = {"success": False, "message": str(exc)}
        return out
    ctx.netcdf(br.to_dataset(), "data/continuation.nc")
    ctx.figure(plot_branch, br, "figures/figure2_continuation", sweep=sw)
    out["continuation"] = br.summary()
    ctx.log(f"      continuation {lo:g}-{hi:g} Hz: {br.p.size} orbits; "
            + ", ".join(f"{b.kind} at {b.p:.4g}" for b in br.bifurcations))
    return out


def lyapunov_scan(ctx: Context) -> dict:
    """The largest exponent against frequency (one batched ensemble over the sweep's frequencies, each from
    rest) and the regime of each point; picks the periodic, quasi-periodic and chaotic examples."""
    from ..analysis.classify import LABELS, classify
    from ..analysis.ensemble import ensemble
    from ..studies.maps import point_quantities
    from ..plots import plot_lle_scan

    p = ctx.plan
    num = p.sweep_num or ctx.cfg.sweep.num
    f = np.linspace(ctx.cfg.sweep.fmin, ctx.cfg.sweep.fmax, num)
    res = ensemble(ctx.cfg, [{"road.frequency": float(x)} for x in f], periods=p.lle_scan_transient + p.lle_scan_periods,
                   lle_periods=p.lle_scan_periods)
    q = point_quantities(ctx.cfg, res, p.lle_scan_transient)
    labels = [LABELS[int(c)] for c in q["regime"]]
    ctx.table("tables/lle_vs_frequency.csv", ["frequency_hz", "lle_per_s", "regime"],
              [[float(a), _f(b), c] for a, b, c in zip(f, q["lle"], labels)])
    import xarray as xr

    ctx.netcdf(xr.Dataset({"lle": ("frequency", q["lle"], {"units": "1/s"}),
                           "regime": ("frequency", q["regime"], {"flag_meanings": " ".join(LABELS)})},
                          coords={"frequency": ("frequency", f, {"units": "Hz"})}), "data/lle_vs_frequency.nc")
    ctx.figure(plot_lle_scan, (f, q["lle"], labels), "figures/lle_vs_frequency")
    lle = q["lle"]

    def pick(pred):
        idx = [i for i, lab in enumerate(labels) if pred(lab) and np.isfinite(lle[i])]
        return idx

    periodic = pick(lambda s: s == "periodic-1")
    quasi = pick(lambda s: s == "quasi-periodic")
    chaotic = pick(lambda s: s == "chaotic")
    examples = {}
    if periodic:  # the most strongly attracting period-1 point in the jump band's neighbourhood
        examples["periodic"] = float(f[min(periodic, key=lambda i: abs(f[i] - 2.5))])
    # the scan's windows are short for the lightly damped car: a slow (or transiently chaotic) approach to an
    # orbit can pass for quasi-periodic there (4.525 Hz: chaotic-looking for ~700 periods, then period-2), so a
    # candidate is shown only if a long classification agrees
    rejected = []
    for i in sorted(quasi, key=lambda i: -lle[i])[:QUASI_CANDIDATES]:
        c = classify(ctx.cfg.replace({"road.frequency": float(f[i])}), transient_periods=p.quasi_check[0],
                     periods=p.quasi_check[1])
        if c.label == "quasi-periodic":
            examples["quasi-periodic"] = float(f[i])
            break
        rejected.append({"frequency_hz": float(f[i]), "label": c.label, "converging": c.converging,
                         "reasons": list(c.reasons)})
        ctx.log(f"      quasi-periodic candidate {f[i]:.4g} Hz: {c.label} after {p.quasi_check[0]} transient periods, "
                "not shown")
    examples["chaotic"] = CHAOTIC_FREQUENCY_HZ
    counts = {lab: labels.count(lab) for lab in sorted(set(labels))}
    ctx.log(f"      regimes over {num} frequencies: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return {"frequencies_hz": [float(x) for x in f], "lle_per_s": [_f(x) for x in lle], "regime": labels,
            "regime_counts": counts, "chaotic_frequencies_hz": [float(f[i]) for i in chaotic],
            "examples_hz": examples, "max_lle_per_s": _f(np.nanmax(lle)) if np.isfinite(lle).any() else None,
            "transient_periods": p.lle_scan_transient, "periods": p.lle_scan_periods,
            "quasi_periodic_rejected": rejected}


def lyapunov_point(ctx: Context) -> dict:
    """The largest exponent at the chaotic frequency by two methods, with confidence bands."""
    from ..analysis.lyapunov import lyapunov
    from ..plots import plot_lyapunov

    p = ctx.plan
    var = lyapunov(ctx.chaos_cfg, transient_periods=p.lle_transient, periods=p.lle_periods)
    two = lyapunov(ctx.chaos_cfg, transient_periods=p.lle_transient, periods=p.lle_periods, method="two-trajectory")
    ctx.netcdf(var.to_dataset(), "data/lyapunov.nc", ctx.chaos_cfg)
    ctx.figure(plot_lyapunov, var, "figures/lyapunov")
    ctx.log(f"      variational {var.exponents[0]:+.4f} 1/s [{var.band[0, 0]:+.4f}, {var.band[0, 1]:+.4f}]; "
            f"two-trajectory {two.exponents[0]:+.4f} 1/s")
    return {"frequency_hz": CHAOTIC_FREQUENCY_HZ, "variational": var.summary(), "two_trajectory": two.summary(),
            "success": bool(var.success and two.success)}


def sections(ctx: Context) -> dict:
    """Poincaré sections and spectra at the periodic, quasi-periodic and chaotic examples."""
    from ..analysis.poincare import poincare
    from ..analysis.spectrum import state_spectrum
    from ..plots import plot_poincare, plot_spectrum

    p = ctx.plan
    out = {}
    for kind, f in ctx.summary["lyapunov_scan"]["examples_hz"].items():
        cfg = ctx.cfg.replace({"road.frequency": f})
        tag = kind.replace("-", "_")
        pc = poincare(cfg, plane="v_b", level=0.0, direction=-1, transient_periods=200, periods=p.poincare_periods)
        ctx.netcdf(pc.to_dataset(), f"data/poincare_{tag}.nc", cfg)
        ctx.figure(plot_poincare, pc, f"figures/poincare_{tag}")
        spec, z, run = state_spectrum(cfg, "x_b", transient_periods=200, periods=p.spectrum_periods)
        if spec is None:
            raise RuntimeError(f"the run at {f:g} Hz failed: {run.message}")
        ctx.figure(plot_spectrum, spec, f"figures/spectrum_{tag}", state="x_b", zero_one=z)
        out[kind] = {"frequency_hz": f, "poincare": pc.summary(), "peaks_hz": [float(x) for x in spec.peaks_hz[:5]],
                     "broadband_fraction": _f(spec.broadband_fraction), "k_01": _f(z.k) if z.success else None}
        ctx.log(f"      {kind:<15} f = {f:.4g} Hz: {pc.time.size} section points, broadband fraction "
                f"{spec.broadband_fraction:.3g}, 0-1 K = {out[kind]['k_01']}")
    if "quasi-periodic" not in out:
        rej = ctx.summary["lyapunov_scan"].get("quasi_periodic_rejected", [])
        if rej:
            found = ", ".join(f"{r['frequency_hz']:.4g} Hz is {r['label']}" + (" (converging)" if r["converging"] else "")
                              for r in rej)
            out["note"] = (f"no quasi-periodic example is shown: classified again after {p.quasi_check[0]} transient "
                           f"periods ({p.quasi_check[1]} more recorded), the scan's candidates are not quasi-periodic "
                           f"({found}); the scan saw a slow transient")
        else:
            out["note"] = "no quasi-periodic frequency in the scan: none is shown"
    return out


def chaos_map(ctx: Context) -> dict:
    """The chaos map over forcing frequency and road amplitude (regime and largest exponent)."""
    import warnings

    from ..analysis.classify import LABELS
    from ..studies.maps import parameter_map, parse_axis
    from ..plots import plot_map

    p = ctx.plan
    nx, ny = p.map_shape
    x = parse_axis(f"road.frequency={ctx.cfg.sweep.fmin}:{ctx.cfg.sweep.fmax}:{nx}", "--x")
    y = parse_axis(f"road.amplitude=0.02:0.1:{ny}", "--y")
    store = ctx.out / "data" / "chaos_map.zarr"
    if store.exists():  # a stage that is rerun starts its map afresh (a finished map is reused via the cache)
        import shutil

        shutil.rmtree(store)
    ctx.path("data/chaos_map.zarr")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        ds = parameter_map(ctx.cfg, x, y, quantities=("regime", "lle"), store=store, chunk=8, periods=p.map_periods,
                           transient=p.map_transient)
        ctx.figure(plot_map, ds, "figures/chaos_map")
        reg = ds["regime"].values
        lle = ds["lle"].values
    codes, counts = np.unique(reg, return_counts=True)
    frac = {LABELS[int(c)]: float(n / reg.size) for c, n in zip(codes, counts) if c >= 0}
    ctx.log(f"      map {ny} x {nx}: " + ", ".join(f"{k} {v:.0%}" for k, v in frac.items()))
    return {"shape": [ny, nx], "regime_fractions": frac, "chaotic_fraction": frac.get("chaotic", 0.0),
            "max_lle_per_s": _f(np.nanmax(lle)) if np.isfinite(lle).any() else None,
            "periods": p.map_periods, "transient_periods": p.map_transient}


def control(ctx: Context) -> dict:
    """Chaos control at the chaotic frequency by the four controllers: Figures 4-6 and the metrics table."""
    from ..control.closedloop import simulate_controlled
    from ..plots import plot_control_comparison

    p = ctx.plan
    runs = [simulate_controlled(ctx.chaos_cfg, name, on_periods=p.control_on, periods=p.control_periods)
            for name in CONTROL_COMPARISON]
    for r in runs:
        ctx.netcdf(r.to_dataset(), f"data/control_{r.controller}.nc", ctx.chaos_cfg)
        m = r.metrics
        ctx.log(f"      {r.controller:<22} chaos removed {m['chaos_removed']!s:<5} settling "
                f"{m.get('settling_time_s', float('nan')):6.2f} s  force RMS {m['force_rms_n']['front']:7.1f} / "
                f"{m['force_rms_n']['rear']:7.1f} N")
    ctx.figure(plot_control_comparison, runs, "figures/figures4_6_control")
    rows = []
    for r in runs:
        m = r.metrics
        rows.append([r.controller, m["chaos_removed"], m.get("settling_time_s"), m.get("overshoot"),
                     m["force_rms_n"]["front"], m["force_rms_n"]["rear"], m["force_peak_n"]["front"],
                     m["force_peak_n"]["rear"], m["sws_peak_m"]["front"], m["sws_peak_m"]["rear"],
                     m["power_paper_eq14_w"]["front"], m["power_paper_eq14_w"]["rear"],
                     m["power_eq14_velocity_w"]["front"], m["power_eq14_velocity_w"]["rear"], m["energy_j"]["front"],
                     m["energy_j"]["rear"], m["chattering_index_n2"]["front"], m["chattering_index_n2"]["rear"],
                     m["iso2631_wk_rms_m_s2"], m["steady_force_n"]["front"], m["steady_force_n"]["rear"],
                     "; ".join(m.get("undefined", {}))])
    ctx.table("tables/control_comparison.csv",
              ["controller", "chaos_removed", "settling_time_s", "overshoot", "force_rms_front_n", "force_rms_rear_n",
               "force_peak_front_n", "force_peak_rear_n", "sws_peak_front_m", "sws_peak_rear_m",
               "power_eq14_front_w", "power_eq14_rear_w", "power_eq14_velocity_front_w", "power_eq14_velocity_rear_w",
               "energy_front_j", "energy_rear_j",
               "chattering_front_n2", "chattering_rear_n2", "iso2631_wk_rms_m_s2", "steady_force_front_n",
               "steady_force_rear_n", "undefined"], rows)
    return {"frequency_hz": CHAOTIC_FREQUENCY_HZ, "controllers": {r.controller: r.metrics for r in runs},
            "success": all(r.success for r in runs)}


def stability_robustness(ctx: Context) -> dict:
    """The sliding design's error eigenvalues beside the paper's, the Pyragas orbit's Floquet multipliers, and
    per controller the +8 % mass test, the full car at a 0.1 rad track phase and a short Monte Carlo."""
    from ..control.robustness import robustness
    from ..control.sliding_delayed import PAPER_EIGENVALUES
    from ..control.study import stability

    cfg = ctx.chaos_cfg
    st = stability(cfg, "pyragas")  # the study `ridechaos stability --controller pyragas` runs
    eig, fl = st.eigenvalues, st.floquet
    ctx.log("      sliding error eigenvalues " + ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" for z in eig["heave"] + eig["pitch"])
            + " (paper: " + ", ".join(f"{complex(z).real:.3g}{complex(z).imag:+.3g}j" for z in PAPER_EIGENVALUES) + ")")
    ctx.log(f"      Pyragas orbit: max |Floquet multiplier| {fl.max_abs:.4f} ({'stable' if fl.stable else 'UNSTABLE'})")
    out = {"sliding_error_eigenvalues": st.summary["sliding_error_eigenvalues"],
           "paper_eigenvalues": st.summary["paper_eigenvalues"], "pyragas_floquet": st.summary["floquet"],
           "robustness": {}}
    rcfg = cfg.replace({"robustness.fullcar_phases": "0.1"})
    n = ctx.plan.robustness_samples
    rows = []
    for name in ROBUSTNESS_CONTROLLERS:
        res = robustness(rcfg, name, samples=n)
        s = res.summary()
        s.pop("cases")
        out["robustness"][name] = s
        full = s["fullcar"][0] if s["fullcar"] else {}
        rows.append([name, res.mass_factor, res.mass["success"], full.get("success"), n, s["success_rate"]])
        ctx.log(f"      {name:<22} mass x{res.mass_factor:g}: {res.mass['success']!s:<5} full car 0.1 rad: "
                f"{full.get('success')!s:<5} Monte Carlo ({n}): {s['success_rate']:.0%}")
    ctx.table("tables/robustness.csv", ["controller", "mass_factor", "mass_success", "fullcar_0.1rad_success",
                                        "monte_carlo_samples", "monte_carlo_success_rate"], rows)
    return out


# --------------------------------------------------------------------------- with bump stops

#: The paper's chaotic band, where the question "chaotic, periodic or bottoming?" is asked [Hz].
PAPER_BAND_HZ = (3.0, 5.0)
#: The paper's road amplitude [m].
PAPER_AMPLITUDE_M = 0.08
#: Road amplitudes of the maps with stops [m]: from a rough road to twice the paper's.
STOPS_AMPLITUDE_RANGE = (0.02, 0.16)
#: Stop damping c_max of the (damping x amplitude) map [N s/m]: elastic stops to 4x the default.
STOPS_DAMPING_RANGE = (0.0, 8000.0)
#: The controllers of the study with stops: the paper's two, the non-invasive variant and Pyragas.
STOPS_CONTROLLERS = tuple(n for n, d in registry.controllers().items() if "stops" in d.report)


def _with_stops(ctx: Context) -> Config:
    return ctx.cfg.replace({"stops.enabled": True})


def _labels_of(q) -> tuple[list, list, list]:
    """(regime, dynamics, flag names) per point of :func:`ridechaos.studies.maps.point_quantities`."""
    from ..analysis.classify import LABELS
    from ..validity import bits_names

    return ([LABELS[int(c)] for c in q["regime"]], [LABELS[int(c)] for c in q["dynamics"]],
            [bits_names(int(b)) for b in q["validity"]])


def _verdict(regimes: list, flags: list) -> str:
    """One word for a set of points: ``chaotic`` if any point is chaotic with valid motion; otherwise the
    most frequent of ``periodic`` (any period), ``quasi-periodic``, ``unresolved``, ``bottoming`` (flagged,
    bottoming among the flags) and ``non-physical`` (flagged otherwise)."""
    if "chaotic" in regimes:
        return "chaotic"
    kinds = [("bottoming" if "bottoming" in f else "non-physical") if f else
             ("periodic" if r.startswith("periodic") else r) for r, f in zip(regimes, flags)]
    return max(sorted(set(kinds)), key=kinds.count) if kinds else "none"


def stops_sweep(ctx: Context) -> dict:
    """With the default bump and rebound stops: the up/down sweep and its jumps, and the largest exponent
    against frequency with each point's regime and validity flags."""
    from ..analysis.ensemble import ensemble
    from ..studies.maps import point_quantities
    from ..analysis.sweep import sweep as run_sweep
    from ..plots import plot_lle_scan, plot_sweep

    p = ctx.plan
    scfg = _with_stops(ctx)
    upd = {k: v for k, v in (("sweep.num", p.sweep_num), ("sweep.transient_periods", p.sweep_transient),
                             ("sweep.record_periods", p.sweep_record)) if v is not None}
    sw = run_sweep(scfg.replace(upd))
    ctx.netcdf(sw.to_dataset(), "data/stops_sweep.nc", scfg)
    ctx.figure(plot_sweep, sw, "figures/stops_sweep")
    lo, hi = PAPER_BAND_HZ
    inside = [j for j in sw.jumps if j.f_high >= lo and j.f_low <= hi]
    band = (sw.values >= lo) & (sw.values <= hi)
    ch = {nm: sw.channel(nm) for nm in ("x_b", "suspension_deflection_f", "suspension_deflection_r")}
    # the largest up/down difference of max |x_b| in the band, against the motion's size there
    gap = float(np.nanmax(np.abs(ch["x_b"][0, band] - ch["x_b"][1, band]))) if band.any() else math.nan
    for j in inside:
        ctx.log(f"      with stops: hysteresis [{j.f_low:.4g}, {j.f_high:.4g}]" + ("  (flagged)" if j.flagged else ""))
    num = p.sweep_num or ctx.cfg.sweep.num
    f = np.linspace(ctx.cfg.sweep.fmin, ctx.cfg.sweep.fmax, num)
    res = ensemble(scfg, [{"road.frequency": float(x)} for x in f], periods=p.lle_scan_transient + p.lle_scan_periods,
                   lle_periods=p.lle_scan_periods)
    q = point_quantities(scfg, res, p.lle_scan_transient)
    regime, dynamics, flags = _labels_of(q)
    ctx.table("tables/stops_lle_vs_frequency.csv",
              ["frequency_hz", "lle_per_s", "regime", "dynamics", "validity_flags", "max_stop_force_front_n",
               "max_stop_force_rear_n", "stop_fraction_front", "stop_fraction_rear", "liftoff_fraction_front",
               "liftoff_fraction_rear"],
              [[float(f[i]), _f(q["lle"][i]), regime[i], dynamics[i], " ".join(flags[i]),
                _f(q["max_stop_force_f"][i]), _f(q["max_stop_force_r"][i]), _f(q["stop_fraction_f"][i]),
                _f(q["stop_fraction_r"][i]), _f(q["liftoff_fraction_f"][i]), _f(q["liftoff_fraction_r"][i])]
               for i in range(f.size)])
    ctx.figure(plot_lle_scan, (f, q["lle"], regime), "figures/stops_lle_vs_frequency")
    inb = [i for i in range(f.size) if lo <= f[i] <= hi]
    verdict = _verdict([regime[i] for i in inb], [flags[i] for i in inb])
    counts = {lab: [regime[i] for i in inb].count(lab) for lab in sorted({regime[i] for i in inb})}
    ctx.log(f"      with stops, {lo:g}-{hi:g} Hz at A = {ctx.cfg.road.amplitude:g} m: {verdict} ("
            + ", ".join(f"{k} {v}" for k, v in counts.items()) + f"); {len(inside)} jumps")
    fin = np.isfinite(q["lle"][inb]) if inb else np.zeros(0, bool)
    return {"sweep": sw.summary() | {"num": int(sw.values.size)},
            "jumps_in_band": [j.as_dict() for j in inside], "largest_up_down_gap_x_b_m": _f(gap),
            "max_abs_x_b_m": _f(np.nanmax(ch["x_b"][:, band])) if band.any() else None,
            "max_deflection_m": _f(max(np.nanmax(ch["suspension_deflection_f"][:, band]),
                                       np.nanmax(ch["suspension_deflection_r"][:, band]))) if band.any() else None,
            "frequencies_hz": [float(x) for x in f], "lle_per_s": [_f(x) for x in q["lle"]], "regime": regime,
            "dynamics": dynamics, "validity_flags": flags,
            "max_stop_force_n": [[_f(a), _f(b)] for a, b in zip(q["max_stop_force_f"], q["max_stop_force_r"])],
            "band_hz": list(PAPER_BAND_HZ), "band_amplitude_m": scfg.road.amplitude,
            "bottoming_load_factor": scfg.validity.bottoming_load_factor, "band_regime_counts": counts, "band_verdict": verdict,
            "band_max_lle_per_s": _f(np.max(q["lle"][inb][fin])) if fin.any() else None,
            "band_chaotic_valid_hz": [float(f[i]) for i in inb if regime[i] == "chaotic"],
            "band_chaotic_flagged_hz": [float(f[i]) for i in inb if dynamics[i] == "chaotic" and regime[i] != "chaotic"],
            "band_max_stop_force_n": _f(max(max(q["max_stop_force_f"][i], q["max_stop_force_r"][i]) for i in inb))
            if inb else None,
            "static_suspension_load_n": _static_loads(scfg)}


def _static_loads(cfg: Config) -> list:
    from ..models.halfcar import static_equilibrium

    st = static_equilibrium(cfg)
    return [abs(st.suspension_force_f), abs(st.suspension_force_r)]


def _stops_map(ctx: Context, x, y, name: str, cfg: Config) -> dict:
    import warnings

    from ..analysis.classify import LABELS
    from ..studies.maps import parameter_map
    from ..plots import plot_map
    from ..validity import bits_names

    p = ctx.plan
    store = ctx.out / "data" / f"{name}.zarr"
    if store.exists():
        import shutil

        shutil.rmtree(store)
    ctx.path(f"data/{name}.zarr")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        ds = parameter_map(cfg, x, y, quantities=("regime", "dynamics", "validity", "lle", "max_stop_force_f",
                                                  "max_stop_force_r"),
                           store=store, chunk=8, periods=p.map_periods, transient=p.map_transient)
        ds.attrs["quantities"] = "regime,dynamics,validity,lle"
        ctx.figure(plot_map, ds, f"figures/{name}")
        reg, dyn, val, lle = (ds[k].values for k in ("regime", "dynamics", "validity", "lle"))
        fmax = np.fmax(ds["max_stop_force_f"].values, ds["max_stop_force_r"].values)
    X, Y = np.meshgrid(x.values, y.values)

    def pts(mask):
        return [[float(a), float(b)] for a, b in zip(X[mask], Y[mask])]

    chaotic = dyn == LABELS.index("chaotic")
    valid = val == 0
    flag_counts = {}
    for b in np.unique(val[val > 0]):
        flag_counts[" + ".join(bits_names(int(b)))] = int((val == b).sum())
    frac = {LABELS[int(c)]: float((reg == c).mean()) for c in np.unique(reg) if c >= 0}
    bottoming = np.array([[("bottoming" in bits_names(int(b))) for b in row] for row in val], bool)
    # where bottoming begins: the smallest amplitude (y) at each x with a bottoming point
    onset = {}
    for j, xv in enumerate(x.values):
        col = np.nonzero(bottoming[:, j])[0]
        onset[f"{xv:.6g}"] = float(y.values[col[0]]) if col.size else None
    ctx.log(f"      {name} {y.values.size} x {x.values.size}: " + ", ".join(f"{k} {v:.0%}" for k, v in frac.items())
            + f"; chaotic and valid {int((chaotic & valid).sum())}, chaotic but flagged {int((chaotic & ~valid).sum())}")
    return {"x_key": x.key, "y_key": y.key, "x": [float(v) for v in x.values], "y": [float(v) for v in y.values],
            "shape": [int(y.values.size), int(x.values.size)], "regime_fractions": frac,
            "chaotic_valid_points": pts(chaotic & valid), "chaotic_flagged_points": pts(chaotic & ~valid),
            "flag_counts": flag_counts, "valid_fraction": float(valid.mean()), "bottoming_onset_y": onset,
            "max_lle_valid_per_s": _f(np.nanmax(np.where(valid, lle, np.nan))) if (valid & np.isfinite(lle)).any()
            else None, "max_stop_force_n": _f(np.nanmax(fmax)) if np.isfinite(fmax).any() else None,
            "periods": p.map_periods, "transient_periods": p.map_transient}


def stops_maps(ctx: Context) -> dict:
    """With the default stops: the regime map over (frequency, amplitude), and over (stop damping, amplitude)
    at the paper's chaotic frequency."""
    from ..studies.maps import parse_axis

    nx, ny = ctx.plan.map_shape
    scfg = _with_stops(ctx)
    a0, a1 = STOPS_AMPLITUDE_RANGE
    c0, c1 = STOPS_DAMPING_RANGE
    fa = _stops_map(ctx, parse_axis(f"road.frequency={ctx.cfg.sweep.fmin}:{ctx.cfg.sweep.fmax}:{nx}", "--x"),
                    parse_axis(f"road.amplitude={a0}:{a1}:{ny}", "--y"), "stops_map_frequency_amplitude", scfg)
    ca = _stops_map(ctx, parse_axis(f"stops.damping={c0}:{c1}:{max(ny, 2)}", "--x"),
                    parse_axis(f"road.amplitude={a0}:{a1}:{ny}", "--y"), "stops_map_damping_amplitude",
                    scfg.replace({"road.frequency": CHAOTIC_FREQUENCY_HZ}))
    return {"frequency_amplitude": fa, "damping_amplitude": ca | {"frequency_hz": CHAOTIC_FREQUENCY_HZ}}


def stops_control(ctx: Context) -> dict:
    """With the default stops: the paper's controllers at a chaotic point with valid motion if the maps found
    one (nearest the paper's 4.2 Hz, 0.08 m), else at the paper's point; their force and whether the motion
    ends periodic and valid."""
    from ..control.closedloop import simulate_controlled

    p = ctx.plan
    scfg = _with_stops(ctx)
    pts = _get_points(ctx.summary.get("stops_maps", {}))
    if pts:
        f, a = min(pts, key=lambda q: ((q[0] - CHAOTIC_FREQUENCY_HZ) / 2.0) ** 2 + ((q[1] - PAPER_AMPLITUDE_M) / 0.1) ** 2)
        where = "the chaotic point with valid motion nearest the paper's"
    else:
        f, a = CHAOTIC_FREQUENCY_HZ, ctx.cfg.road.amplitude
        where = "the paper's point (the maps found no valid chaotic motion)"
    cfg = scfg.replace({"road.frequency": f, "road.amplitude": a})
    out = {"frequency_hz": f, "amplitude_m": a, "where": where, "controllers": {}}
    for name in STOPS_CONTROLLERS:
        r = simulate_controlled(cfg, name, on_periods=p.control_on, periods=p.control_periods)
        ctx.netcdf(r.to_dataset(), f"data/stops_control_{name}.nc", cfg)
        m = r.metrics
        out["controllers"][name] = {"chaos_removed": m.get("chaos_removed"), "success": bool(r.success),
                                    "force_rms_n": m["force_rms_n"], "force_peak_n": m["force_peak_n"],
                                    "settling_time_s": m.get("settling_time_s"),
                                    "power_eq14_velocity_w": m.get("power_eq14_velocity_w"),
                                    "max_jounce_stop_force_n": m.get("max_jounce_stop_force_n"),
                                    "max_rebound_stop_force_n": m.get("max_rebound_stop_force_n"),
                                    "validity_flags": m.get("validity_flags", [])}
        ctx.log(f"      with stops {name:<22} at {f:.4g} Hz, {a:.4g} m: chaos removed {m.get('chaos_removed')!s:<5} "
                f"force RMS {m['force_rms_n']['front']:7.1f} / {m['force_rms_n']['rear']:7.1f} N")
    return out


def _get_points(maps: dict) -> list:
    return [tuple(q) for q in (maps.get("frequency_amplitude", {}) or {}).get("chaotic_valid_points", [])]


# --------------------------------------------------------------------------- ride

#: The ISO 8608 classes of the ride stage, best to worst.
RIDE_CLASSES = ("A", "B", "C", "D", "E")
#: The speed [km/h] the ride stage's sentence quotes.
RIDE_QUOTED_KMH = 100.0


def ride_stage(ctx: Context) -> dict:
    """Ride of the passive car against speed on ISO 8608 classes A-E: ISO 2631-1 a_w at the seat, VDV, the
    dynamic load coefficients and the travel, mean and 95 % band over seeded realisations."""
    from ..analysis.ride import ride
    from ..plots import plot_ride_classes
    from ..roads import KMH

    p = ctx.plan
    speeds = np.linspace(20.0, 140.0, p.ride_speeds) * KMH
    results = {}
    rows = []
    for c in RIDE_CLASSES:
        cfg = ctx.cfg.replace({"road.kind": "iso8608", "road.iso_class": c})
        r = ride(cfg, speeds, realisations=p.ride_realisations, duration=p.ride_duration,
                 transient=min(10.0, 0.5 * p.ride_duration))
        results[c] = r
        for i, v in enumerate(speeds):
            rows.append([c, float(v / KMH)] + [_f(r.mean(k)[i]) if k in r.values else None for k in
                                                ("a_w_seat_m_s2", "vdv_seat_m_s1_75", "dlc_front", "dlc_rear",
                                                 "travel_rms_front_m", "travel_rms_rear_m")])
        ctx.netcdf(r.to_dataset(), f"data/ride_class_{c}.nc", cfg)
    ctx.table("tables/ride_vs_speed.csv", ["iso8608_class", "speed_kmh", "a_w_seat_m_s2", "vdv_seat_m_s1_75",
                                           "dlc_front", "dlc_rear", "travel_rms_front_m", "travel_rms_rear_m"], rows)
    ctx.figure(plot_ride_classes, results, "figures/ride_vs_speed")
    j = int(np.argmin(np.abs(speeds / KMH - RIDE_QUOTED_KMH)))
    out = {"classes": list(RIDE_CLASSES), "speeds_kmh": [float(v / KMH) for v in speeds],
           "realisations": p.ride_realisations, "duration_s": p.ride_duration, "quoted_speed_kmh": float(speeds[j] / KMH),
           "by_class": {}}
    for c, r in results.items():
        sm = r.summary()
        out["by_class"][c] = {k: sm[k] for k in ("a_w_seat_m_s2", "vdv_seat_m_s1_75", "dlc_front", "dlc_rear",
                                                 "travel_rms_front_m", "travel_rms_rear_m", "travel_peak_fraction_front",
                                                 "travel_peak_fraction_rear") if k in sm}
        out["by_class"][c]["comfort"] = sm["comfort_reaction_of_the_mean_seat_a_w"]
        out["by_class"][c]["failed_runs"] = sm["failed_runs"]
        a = sm.get("a_w_seat_m_s2", {}).get("mean", [None] * speeds.size)[j]
        ctx.log(f"      class {c} at {speeds[j] / KMH:.0f} km/h: a_w seat {a if a is None else format(a, '.3f')} m/s^2, "
                f"{sm['comfort_reaction_of_the_mean_seat_a_w'][j]}")
    out["success"] = all(not r.failed.any() for r in results.values())
    return out


def ride_carpet(ctx: Context) -> dict:
    """The comfort / road-holding trade-off at the paper's chaotic point (4.2 Hz, its amplitude): the passive
    car over spring x damper (x0.5-x2 of Table 1's), and the controllers of the control stage on the same
    axes (their a_w and rear DLC over the second half of the controlled stretch)."""
    import warnings

    import xarray as xr

    from ..studies.maps import parameter_map, parse_axis
    from ..metrics import ride_metrics
    from ..models.halfcar import static_equilibrium
    from ..plots import plot_carpet

    cfg = ctx.chaos_cfg
    v = cfg.vehicle
    n = 5 if ctx.plan.name == "default" else 3
    x = parse_axis(f"vehicle.kf2={0.5 * v.kf2}:{2 * v.kf2}:{n}", "--x")
    y = parse_axis(f"vehicle.cf2={0.5 * v.cf2}:{2 * v.cf2}:{n}", "--y")
    store = ctx.out / "data" / "ride_carpet.zarr"
    if store.exists():
        import shutil

        shutil.rmtree(store)
    ctx.path("data/ride_carpet.zarr")
    rcfg = cfg.replace({"ride.duration": ctx.plan.ride_duration, "ride.transient": min(10.0, 0.5 * ctx.plan.ride_duration)})
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
        ds = parameter_map(rcfg, x, y, quantities=("a_w", "dlc_r"), store=store, chunk=8)
        grid = {"a_w": ds["a_w"].values.tolist(), "dlc_r": ds["dlc_r"].values.tolist()}
    static = static_equilibrium(cfg)
    points = {}
    for name in ctx.summary.get("control", {}).get("controllers", {}):
        path = ctx.out / "data" / f"control_{name}.nc"
        if not path.exists():
            continue
        with xr.open_dataset(path) as run:
            t = run["time"].values
            t_on = float(run.attrs["t_on_s"])
            w = (t_on + 0.5 * (t[-1] - t_on), float(t[-1]))
            m = ride_metrics(t, heave_acc=run["body_acceleration"].values, tire_force_r=run["tire_force_r"].values,
                             static_tire_r=static.tire_force_r, window=w)
        points[name] = {"a_w_m_s2": m["a_w_heave_m_s2"], "dlc_rear": m["dlc_rear"]}
    ctx.figure(plot_carpet, (ds, points), "figures/ride_carpet")
    ctx.log("      " + "; ".join(f"{k}: a_w {p['a_w_m_s2']:.3g} m/s^2, DLC rear {p['dlc_rear']:.3g}"
                                  for k, p in points.items()))
    return {"x_key": x.key, "y_key": y.key, "x": [float(a) for a in x.values], "y": [float(b) for b in y.values],
            "passive_grid": grid, "controllers": points, "frequency_hz": CHAOTIC_FREQUENCY_HZ,
            "amplitude_m": cfg.road.amplitude, "duration_s": ctx.plan.ride_duration}


#: The basin slice of the report: body heave and heave velocity [m, m/s] about the static equilibrium.
BASIN_SLICE = ((-0.3, 0.3), (-3.0, 3.0))
#: The disturbance of the margin: a vertical kick of the front wheel [m/s] (a bump taken at speed), up to this.
MARGIN_DIRECTION, MARGIN_MAX = "v_f", 6.0


def boundaries(ctx: Context) -> dict:
    """The chaos and jump boundaries as curves: the fold and period-doubling curves in (frequency, amplitude)
    of the period-1 orbits, started from the bifurcations of the branch at the configured amplitude over the
    paper's band, followed over the sweep range, drawn over the chaos map."""
    import warnings

    from ..analysis.curves import curves_study
    from ..plots import plot_curves

    cfg = ctx.cfg
    lo, hi = cfg.sweep.fmin, cfg.sweep.fmax
    # the branch over the paper's band (as the sweep stage continues it): below it the body resonance's large,
    # lifting-off motion makes the period map non-smooth, and a branch from fmin stalls there
    a, b = max(PAPER_BAND_HZ[0], lo), min(PAPER_BAND_HZ[1], hi)
    st = curves_study(cfg, x="road.frequency", y="road.amplitude", start=a, stop=b, kinds=("fold", "pd"),
                      x_range=(lo, hi), y_range=(0.01, 0.12), max_points=ctx.plan.curve_points)
    ctx.netcdf(st.to_dataset(), "data/curves.nc")
    over = None
    store = ctx.out / "data" / "chaos_map.zarr"
    if store.exists():
        import xarray as xr

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
            over = xr.open_zarr(store).load()
    ctx.figure(plot_curves, st, "figures/boundaries", over=over)
    curves = []
    for c in st.curves:
        d = c.summary()
        if c.p.shape[0]:
            i = int(np.argmin(c.p[:, 1]))
            d["lowest_amplitude_m"], d["at_frequency_hz"] = float(c.p[i, 1]), float(c.p[i, 0])
        curves.append(d)
    pd_low = [c for c in curves if c["kind"] == "period-doubling" and "lowest_amplitude_m" in c]
    for c in curves:
        ctx.log(f"      {c['kind']} curve: {c['points']} points" + (
            f", lowest at A = {c['lowest_amplitude_m']:.4g} m ({c['at_frequency_hz']:.4g} Hz)"
            if "lowest_amplitude_m" in c else f" ({c['message']})"))
    codim2 = [{"kind": c["kind"], "frequency_hz": c["road.frequency"], "amplitude_m": c["road.amplitude"],
               "curve": c["curve"], "refined": c["refined"]} for c in st.summary()["codim2"]]
    for c in curves:  # keys without dots (the report's value paths are dotted)
        c["range"] = {"frequency_hz": c["range"].get("road.frequency"), "amplitude_m": c["range"].get("road.amplitude")}
        c["codim2"] = [{"kind": q["kind"], "frequency_hz": q["road.frequency"], "amplitude_m": q["road.amplitude"]}
                       for q in c["codim2"]]
    return {"curves": curves, "codim2": codim2, "starts": [{"kind": q["kind"], "frequency_hz": q["road.frequency"],
                                                          "amplitude_m": q["road.amplitude"], "curve": q["curve"]}
                                                         for q in st.summary()["starts"]],
            "over_map": over is not None, "success": st.success or not st.starts,
            "lowest_doubling": min(pd_low, key=lambda c: c["lowest_amplitude_m"]) if pd_low else None}


def basins(ctx: Context) -> dict:
    """The basins at a frequency inside the hysteresis interval of the jump: with the bump stops if their sweep
    has one there, otherwise without (said in the summary), on the body's (x_b, v_b) slice; the fractions,
    entropies and the disturbance margin of the small orbit."""
    import shutil

    from ..analysis.basins import SliceAxis
    from ..plots import plot_basins
    from ..studies.basins import basins_study

    p = ctx.plan
    ss = ctx.summary.get("stops_sweep", {})
    jumps = ss.get("jumps_in_band") or []
    cfg, model = _with_stops(ctx), "with bump stops"
    if not jumps:
        jumps = [j for j in ctx.summary.get("sweep", {}).get("jumps", []) if j["f_high_hz"] >= PAPER_BAND_HZ[0]
                 and j["f_low_hz"] <= PAPER_BAND_HZ[1]]
        cfg, model = ctx.cfg, "without stops (their sweep has no hysteresis in the band)"
    if not jumps:
        return {"success": True, "skipped": "no hysteresis interval in the band"}
    j = jumps[0]
    f = 0.5 * (j["f_low_hz"] + j["f_high_hz"])
    cfg = cfg.replace({"road.frequency": f})
    (xlo, xhi), (ylo, yhi) = BASIN_SLICE
    n = p.basin_side
    ax, ay = SliceAxis("x_b", np.linspace(xlo, xhi, n)), SliceAxis("v_b", np.linspace(ylo, yhi, n))
    store = ctx.out / "data" / "basins.zarr"
    if store.exists():
        shutil.rmtree(store)
    ctx.path("data/basins.zarr")
    sl = basins_study(cfg, ax, ay, store=store, chunk=32, transient=p.basin_transient, record=p.basin_record,
                      box=min(5, n), margin=dict(direction=MARGIN_DIRECTION, phases=p.margin_phases, h_max=MARGIN_MAX))
    ctx.netcdf(sl.to_dataset(), "data/basins.nc", cfg)
    ctx.figure(plot_basins, sl, "figures/basins")
    s = sl.summary()
    fr = sl.fractions()
    ctx.log(f"      basins at {f:.4g} Hz ({model}): " + ", ".join(f"{k} ({v['regime']}) {v['fraction']:.3f}"
                                                          for k, v in fr.items()))
    m = sl.margin
    if "skipped" in m:
        margin = {"direction": MARGIN_DIRECTION, "h_max": MARGIN_MAX, "skipped": m["skipped"], "smallest": None}
    else:
        margin = {"direction": MARGIN_DIRECTION, "h_max": MARGIN_MAX, "phase_rad": [float(x) for x in m["phase"]],
                  "margin": [_f(x) for x in m["margin"]],
                  "smallest": _f(np.nanmin(m["margin"])) if np.isfinite(m["margin"]).any() else None}
    return {"frequency_hz": f, "model": model, "stops": model.startswith("with"), "hysteresis_hz": [j["f_low_hz"], j["f_high_hz"]],
            "slice": {"x": [xlo, xhi], "y": [ylo, yhi], "side": n}, "attractors": s["attractors"],
            "fractions": fr, "entropy": s["entropy"],
            "margin": margin,
            "transient_periods": p.basin_transient, "record_periods": p.basin_record}


def explorer(ctx: Context) -> dict:
    """``explorer.html``: the sweep (its up-sweep stroboscopic samples) to click, the chaos map, and the detail of
    every swept frequency continued from the up sweep's state there (so a point on the large branch shows the
    large motion), in one self-contained page (:mod:`ridechaos.report.explorer`)."""
    import warnings

    import xarray as xr

    from .explorer import explorer_data, write_explorer

    sweep_nc = ctx.out / "data" / "sweep.nc"
    if not sweep_nc.exists():
        return {"success": False, "message": "no data/sweep.nc (the sweep stage did not run)"}
    sw = xr.load_dataset(sweep_nc)
    dim = sw["strobe_x_b"].dims[1]
    f = np.asarray(sw[dim].values, float)
    up = sw["strobe_x_b"].transpose("direction", dim, "sample").values[0]
    states = np.stack([sw[f"strobe_{n}"].transpose("direction", dim, "sample").values[0, :, -1]
                       for n in ("x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r")], axis=1)
    data = explorer_data(ctx.cfg, f, periods=ctx.plan.simulation_periods, y0s=states)
    data["sweep"] = {"key": str(sw.attrs.get("param", "road.frequency")), "quantity": "x_b [m] (stroboscopic, up sweep)",
                     "f": [float(v) for v in f],
                     "samples": [[float(v) for v in row if np.isfinite(v)] for row in up]}
    store = ctx.out / "data" / "chaos_map.zarr"
    data["map"] = None
    if store.exists():
        from ..analysis.classify import LABELS

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
            m = xr.open_zarr(store).load()
        reg = m["regime"].transpose("y", "x").values
        data["map"] = {"xkey": str(m["x"].attrs.get("key", "x")), "ykey": str(m["y"].attrs.get("key", "y")),
                       "x": [float(v) for v in m["x"].values], "y": [float(v) for v in m["y"].values],
                       "regime": [[int(v) if v >= 0 else None for v in row] for row in reg], "labels": list(LABELS)}
    write_explorer(ctx.path("explorer.html"), data, title="ridechaos: the sweep and its runs")
    regimes = [d["regime"] for d in data["details"]]
    ctx.log(f"      explorer.html: {len(regimes)} frequencies")
    return {"frequencies": len(regimes), "with_map": data["map"] is not None, "success": True,
            "bytes": int((ctx.out / "explorer.html").stat().st_size)}


def fmu(ctx: Context) -> dict:
    """``data/halfcar_passive.fmu``: the passive half car of the configuration as an FMI 2.0 co-simulation FMU
    (:mod:`ridechaos.fmu.export`), checked by fmpy's validation."""
    from fmpy.validation import validate_fmu

    from ..fmu.export import export_fmu

    cfg = ctx.cfg if ctx.cfg.road.kind == "sine" else ctx.cfg.replace({"road.kind": "sine"})  # its built-in road
    path = export_fmu(cfg, ctx.path("data/halfcar_passive.fmu"))
    problems = validate_fmu(str(path))
    ctx.log(f"      {path.name}: {path.stat().st_size} bytes, fmpy validation: "
            + ("no problem" if not problems else "; ".join(problems)))
    return {"bytes": int(path.stat().st_size), "fmi": "2.0", "validation_problems": list(problems),
            "success": not problems}


#: (name, title, function, needs a periodic road)
STAGES = (
    ("parameters", "Table 1: parameters", parameters, False),
    ("modes", "Table 2: natural frequencies", modes, False),
    ("simulation", "simulation on the defaults", simulation, False),
    ("sweep", "Figure 2: up/down sweep, jumps, continuation, bifurcation diagram", sweep, True),
    ("lyapunov_scan", "largest exponent against frequency", lyapunov_scan, True),
    ("lyapunov", f"largest exponent at {CHAOTIC_FREQUENCY_HZ} Hz (two methods)", lyapunov_point, True),
    ("sections", "Poincaré sections and spectra", sections, True),
    ("chaos_map", "chaos map (frequency x amplitude)", chaos_map, True),
    ("control", f"chaos control at {CHAOTIC_FREQUENCY_HZ} Hz (Figures 4-6)", control, True),
    ("stability_robustness", "closed-loop stability and robustness", stability_robustness, True),
    ("ride", "ride against speed on ISO 8608 classes A-E (ISO 2631-1, road holding, travel)", ride_stage, False),
    ("ride_carpet", f"comfort against road holding at {CHAOTIC_FREQUENCY_HZ} Hz: the passive designs and the "
                    "controllers", ride_carpet, True),
    ("stops_sweep", "with bump stops: up/down sweep and exponent against frequency", stops_sweep, True),
    ("stops_maps", "with bump stops: regime maps (frequency x amplitude, stop damping x amplitude)", stops_maps, True),
    ("stops_control", "with bump stops: the paper's controllers", stops_control, True),
    ("boundaries", "chaos and jump boundaries: two-parameter curves over the chaos map", boundaries, True),
    ("basins", "basins of attraction inside the hysteresis interval, and the disturbance margin", basins, True),
    ("explorer", "explorer.html: the sweep to click, with every frequency's run", explorer, True),
    ("fmu", "the passive half car as an FMI 2.0 co-simulation FMU (data/halfcar_passive.fmu)", fmu, True),
)
