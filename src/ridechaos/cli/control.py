"""The control commands: ``control`` (one controller or a comparison), ``design``, ``stability`` and
``robustness``.  Each parses its options, calls one function of :mod:`ridechaos.control` (the verdicts and
the study defaults are decided there: :mod:`ridechaos.control.study`), and prints or writes the result."""

from __future__ import annotations

import math
from pathlib import Path
from typing import List, Optional

import typer

from .. import registry
from ..config import ConfigError
from ..studies.sizes import FIGURE_BYTES, SMALL_BYTES
from .app import app
from .shell import (ConfigOpt, files, JsonOpt, Progress, SetOpt, checkpoint, compiling, echo, fail, info, json_out, load,
                    outputs, save, save_netcdf, write, write_text)

#: The registered controllers (their files' declarations: no compiler is loaded to list them).
_CONTROLLERS = " | ".join(registry.controllers())


def _control_config(config, set_):
    """The configuration with the control studies' defaults (the paper's chaotic case)."""
    from ..control.study import CONTROL_DEFAULTS

    return load(config, set_, defaults=CONTROL_DEFAULTS)


@app.command("control")
def control_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: Optional[str] = typer.Option(None, "--controller", help=f"{_CONTROLLERS} (default: control.kind)."),
    compare: Optional[str] = typer.Option(None, "--compare", help="Comma-separated controllers run on the same "
                                          "case; writes the metrics table (CSV, Markdown) and Figures 4-6."),
    lle: bool = typer.Option(True, "--lle/--no-lle", help="Estimate the closed loop's largest Lyapunov exponent "
                             "(two trajectories; about 2x the run's time). chaos_removed needs it < 0."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file (with --compare: a folder)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure (PNG/SVG/PDF by suffix)."),
    plant: Optional[Path] = typer.Option(None, "--plant", help="An external co-simulation FMU as the car (fmpy; "
                                         "the law sampled at each step, held over it)."),
    plant_map: Optional[Path] = typer.Option(None, "--plant-map", help="TOML naming the FMU's state and actuator "
                                             "variables (default: ridechaos's own names)."),
    json_: bool = JsonOpt,
) -> None:
    """Chaos control on the active suspension: the uncontrolled (default: chaotic, 4.2 Hz) run, the switch-on
    after control.on_periods, the metrics (settling, forces, power by the paper's eq. 14, chattering, ISO 2631).

    With --plant the car is an external FMU (an exported CarSim, Modelica or ridechaos vehicle) and ridechaos's
    law runs in the loop at the FMU's communication step: ridechaos control --plant car.fmu --controller pyragas

    Examples: ridechaos control --controller fuzzy-sliding-delayed --out ctl.nc --plot ctl.png --json
              ridechaos control --compare passive,pyragas,sliding-delayed,fuzzy-sliding-delayed --no-lle --out cmp/
    """
    from ..control.study import controller_names, metrics_row, run_controlled, run_text
    from ..io import write_table
    from ..studies.sizes import control_bytes

    cfg = _control_config(config, set_)
    if plant is not None:
        return _plant_run(cfg, controller, plant, plant_map, compare, plot, out, json_)
    if plant_map is not None:
        raise ConfigError("--plant-map: goes with --plant")
    names = controller_names(cfg, controller, compare)
    files = {n: (out / f"{n}.nc" if compare else out) if out is not None else None for n in names}
    tables = [out / "metrics.csv", out / "metrics.md"] if compare and out is not None else []
    figure = out / "figures_4_6.png" if compare and out is not None else None
    outputs((out, "folder", "--out", 0) if compare else (None, "", "", 0),
            *[(f, "netcdf", "--out", control_bytes(cfg)) for f in files.values()],
            *[(t, "table", "--out", SMALL_BYTES) for t in tables], (figure, "figure", "--out", FIGURE_BYTES),
            (plot, "figure", "--plot", FIGURE_BYTES))
    ckpts = {n: (checkpoint(f), None if f is None else str(f.parent / f".{f.name}.lle.checkpoint.npz"))
             for n, f in files.items()}
    outputs(*[(c, "checkpoint", "--out", 0) for pair in ckpts.values() for c in pair])
    runs = []
    for n in names:
        info(f"running {n} at road.frequency = {cfg.road.frequency:g} Hz ...")
        compiling(f"the closed-loop kernels for {n}", registry.controller(n).compile_s + (5 if lle else 0))
        runs.append(run_controlled(cfg, n, lle=lle, checkpoint=ckpts[n][0], lle_checkpoint=ckpts[n][1]))
    for r in runs:
        if files[r.controller] is not None:
            save_netcdf(r.to_dataset(), files[r.controller])
    if compare:
        from ..plots import plot_control_comparison

        rows = [metrics_row(r.metrics) | {"controller": r.controller} for r in runs]
        for t in tables:
            save(t, lambda p: write_table(rows, p))
        for f in (figure, plot):
            if f is not None:
                save(f, lambda p: plot_control_comparison(runs, p))
    elif plot is not None:
        from ..plots import plot_control

        save(plot, lambda p: plot_control(runs[0], p))
    if json_:
        json_out({"runs": [r.metrics for r in runs], "success": all(r.success for r in runs)} if compare
                 else runs[0].metrics)
    elif compare:
        for r in runs:
            m, f = r.metrics, r.metrics.get("force_rms_n", {})
            echo(f"{r.controller:<24} chaos removed: {m['chaos_removed']!s:<5}  settling "
                 f"{m.get('settling_time_s', float('nan')):7.2f} s  force RMS "
                 f"{f.get('front', float('nan')):8.1f} / {f.get('rear', float('nan')):8.1f} N"
                 + ("" if r.success else f"  FAILED: {r.status.message}"))
    else:
        echo(run_text(runs[0]))
    if not all(r.success for r in runs) or "force_rms_n" not in runs[0].metrics:
        raise fail()


def _plant_run(cfg, controller, plant, plant_map, compare, plot, out, json_) -> None:
    """`control --plant`: the law on an external FMU (:func:`ridechaos.fmu.plant.simulate_plant`)."""
    from ..fmu.plant import read_plant_map, simulate_plant
    from ..studies.sizes import control_bytes

    for given, what in ((compare is not None, "--compare"), (plot is not None, "--plot")):
        if given:
            raise ConfigError(f"{what}: not with --plant")
    mapping = read_plant_map(plant_map) if plant_map is not None else None
    if not plant.exists():
        raise ConfigError(f"--plant: {plant} does not exist")
    outputs((out, "netcdf", "--out", control_bytes(cfg)))
    name = controller or cfg.control.kind
    registry.controller(name)
    info(f"running {name} on the plant {plant} (fmpy, one communication step per {cfg.solver.steps_per_period}-th "
         f"of a period) ...")
    run = simulate_plant(cfg, name, plant, mapping)
    if out is not None:
        save_netcdf(run.to_dataset(), out)
    sm = run.summary()
    if json_:
        json_out(sm)
    else:
        echo(f"{run.controller} on {run.fmu}: {'success' if run.success else 'FAILED'} ({run.message}); "
             f"{sm['steps']} steps, switch-on at {run.t_on:.4g} s; last period max |x_b| = "
             f"{sm['last_period_max_abs']['x_b']:.4g} m, forces {sm['last_period_max_force_n'][0]:.4g} / "
             f"{sm['last_period_max_force_n'][1]:.4g} N; last stroboscopic change {sm['strobe_last_change']:.3g}")
    if not run.success:
        raise fail()


@app.command("design")
def design_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: str = typer.Option(..., "--controller", help="pyragas | fuzzy-sliding-ni | sliding-delayed | "
                                   "fuzzy-sliding-delayed"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="TOML file of the design ([control] keys)."),
    json_: bool = JsonOpt,
) -> None:
    """Design a controller from the plant and its orbit: the gains whose controlled orbit has the smallest
    largest Floquet multiplier (Pyragas, the non-invasive sliding law), or the switching gain meeting the
    paper's bound (13) along its own run (the paper's laws).  Prints the design and writes the TOML.

    Example: ridechaos design --controller fuzzy-sliding-ni --out ni.toml; ridechaos control --config ni.toml
    """
    from ..control.design import DESIGNABLE, design

    cfg = _control_config(config, set_)
    if controller not in DESIGNABLE:
        raise ConfigError(f"--controller: design knows {', '.join(DESIGNABLE)}, not {controller!r}")
    outputs((out, "toml", "--out", SMALL_BYTES))
    with Progress("design") as bar:
        d = design(cfg, controller, progress=bar)
    if out is not None:
        write_text(out, d.to_toml())
    if json_:
        return json_out(d.summary())
    echo(f"{controller}: {d.criterion}")
    for k, v in d.values.items():
        echo(f"  {k} = {v:.6g}")
    if math.isfinite(d.max_abs_multiplier):
        echo(f"  largest |Floquet multiplier| of the controlled orbit: {d.max_abs_multiplier:.4f}")


@app.command("stability")
def stability_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: Optional[str] = typer.Option(None, "--controller", help="Controller (default: control.kind)."),
    kv_heave: Optional[str] = typer.Option(None, "--kv-heave", help="Pyragas gain map: heave velocity gains "
                                           "START:STOP:COUNT [N s/m] (with --kv-pitch)."),
    kv_pitch: Optional[str] = typer.Option(None, "--kv-pitch", help="Pyragas gain map: pitch rate gains "
                                           "START:STOP:COUNT [N m s/rad]."),
    tau: Optional[str] = typer.Option(None, "--tau", help="Pyragas delay map: tau in forcing periods "
                                      "START:STOP:COUNT, against --kv-pitch (each point runs the loop to its orbit)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file of the gain map."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the gain map."),
    json_: bool = JsonOpt,
) -> None:
    """Closed-loop stability: the sliding design's error eigenvalues beside the paper's, the Floquet multipliers of
    the controlled orbit (discretised monodromy of the delay loop), and optionally the map of Pyragas gains that
    stabilise the period-1 UPO (max |multiplier| < 1).

    Examples: ridechaos stability --controller pyragas --json
              ridechaos stability --kv-heave 0:6000:13 --kv-pitch 0:3000:13 --plot gains.png --out gains.nc
    """
    from ..analysis.orbits import RunFailed
    from ..control.study import check_stability, stability
    from ..studies.maps import parse_range
    from ..studies.sizes import stability_bytes

    cfg = _control_config(config, set_)
    name = controller or cfg.control.kind
    registry.controller(name)
    grids = {k: parse_range(v, f"--{k.replace('_', '-')}") if v else None
             for k, v in (("tau", tau), ("kv_heave", kv_heave), ("kv_pitch", kv_pitch))}
    taus, gh, gp = grids["tau"], grids["kv_heave"], grids["kv_pitch"]
    n_map = check_stability(cfg, name, kv_heave=gh, kv_pitch=gp, tau_periods=taus)
    for opt, what, path in (("--out", "file holds", out), ("--plot", "figure shows", plot)):
        if path is not None and n_map == 0:
            raise ConfigError(f"{opt}: the {what} a gain or delay map; give --kv-heave/--kv-pitch or --tau/--kv-pitch")
    files(out, plot, stability_bytes(n_map))
    info(f"{name}: controlled orbit at road.frequency = {cfg.road.frequency:g} Hz ...")
    try:
        with Progress("Pyragas gain map" if gh is not None else "Pyragas delay map", enabled=n_map > 0) as bar:
            res = stability(cfg, name, kv_heave=gh, kv_pitch=gp, tau_periods=taus, progress=bar)
    except RunFailed as exc:
        raise fail(str(exc)) from None
    if res.dataset is not None:
        from ..plots import plot_delay_map, plot_gain_map

        if out is not None:
            save_netcdf(res.dataset, out)
        if plot is not None:
            save(plot, lambda p: (plot_gain_map if gh is not None else plot_delay_map)(res.dataset, p))
    if json_:
        return json_out(res.summary)
    echo(res.text(name))


@app.command("robustness")
def robustness_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: Optional[str] = typer.Option(None, "--controller", help="Controller (default: control.kind)."),
    samples: Optional[int] = typer.Option(None, "--samples", "-n", help="Monte Carlo plants (default: "
                                          "robustness.samples = 200)."),
    lle: bool = typer.Option(False, "--lle/--no-lle", help="Also require a negative closed-loop Lyapunov "
                             "exponent per case (about 3x the time)."),
    fullcar: bool = typer.Option(True, "--fullcar/--no-fullcar", help="Also drive the 7-DOF full car at the "
                                 "track phases robustness.fullcar_phases (unmodeled dynamics)."),
    ensemble: bool = typer.Option(False, "--ensemble/--runs", help="Run the Monte Carlo plants as one controlled "
                                  "ensemble (SIMD lanes where the controller has a lane form): the same verdicts, "
                                  "a stroboscopic settling time, no power."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="NetCDF file of the per-case factors and verdicts."),
    plant: Optional[Path] = typer.Option(None, "--plant", help="An external co-simulation FMU as the plant (fmpy); "
                                         "its parameters are scaled in the FMU."),
    plant_map: Optional[Path] = typer.Option(None, "--plant-map", help="TOML naming the FMU's states, inputs and, "
                                             "under [perturb], the parameter of each key it scales."),
    json_: bool = JsonOpt,
) -> None:
    """Robustness to plant uncertainty, the controller designed on the nominal car: the paper's test (body mass
    and pitch inertia +8 %), the 7-DOF full car at several left/right track phases (unmodeled dynamics), then a
    Monte Carlo over every vehicle parameter (+-10 %, seeded).

    With --plant the plant is an external FMU (its parameters scaled in it, the same factors for the same seed);
    the full car's track phases do not apply.

    With --ensemble the Monte Carlo plants run as one controlled ensemble, in SIMD lanes where the controller has
    a lane form: the full runs' verdicts, a settling time at the stroboscopic resolution and the forces' RMS over
    the last quarter; no per-step settling time, power or --lle.  The nominal and +8 % mass cases stay full runs.

    Examples: ridechaos robustness --controller fuzzy-sliding-delayed --json
              ridechaos robustness --controller pyragas -n 50 --set robustness.spread=0.2 --out mc.nc
              ridechaos robustness --controller pyragas --plant car.fmu -n 20 --set road.frequency=4.2
              ridechaos robustness --controller fuzzy-sliding-delayed -n 1000 --ensemble --no-fullcar
    """
    from ..control.robustness import robustness
    from ..studies.sizes import robustness_bytes

    cfg = _control_config(config, set_)
    name = controller or cfg.control.kind
    registry.controller(name)
    if plant_map is not None and plant is None:
        raise ConfigError("--plant-map: goes with --plant")
    if plant is not None:
        from ..fmu.plant import read_plant_map, robustness_plant

        if lle:
            raise ConfigError("--lle: not with --plant (the exponent needs the model's own loop)")
        if ensemble:
            raise ConfigError("--ensemble: not with --plant (an FMU plant runs case by case)")
        mapping = read_plant_map(plant_map) if plant_map is not None else None
    if ensemble and plant is None:
        from ..control.robustness import check_ensemble

        check_ensemble(cfg, lle)
    files(out, None, robustness_bytes(cfg, samples))  # robustness() refuses a negative --samples
    with Progress(f"{name}: nominal, mass x{cfg.robustness.mass_factor:g}, Monte Carlo") as bar:
        if plant is not None:
            res = robustness_plant(cfg, name, plant, mapping, samples=samples, progress=bar)
        else:
            res = robustness(cfg, name, samples=samples, lle=lle, fullcar=fullcar, progress=bar, ensemble=ensemble)
    write(res, out, None, None)
    if json_:
        json_out(res.summary())
    else:
        echo(f"{name} at road.frequency = {cfg.road.frequency:g} Hz\n{res.text()}")
    if not res.completed:
        raise fail()
