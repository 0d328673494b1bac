"""The commands about outputs and the installation: ``info`` (an output's provenance), ``cache`` (the
compiled-kernel cache) and ``warmup`` (compile ahead of time)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from .. import registry
from ..config import ConfigError
from .app import app
from .shell import EXIT_FAILED, ConfigOpt, JsonOpt, SetOpt, echo, info, json_out, state


@app.command("info")
def info_cmd(
    file: Path = typer.Argument(..., help="A NetCDF file, a map's Zarr store or a report folder."),
    show_config: bool = typer.Option(True, "--show-config/--no-show-config", help="Also print the full configuration."),
    json_: bool = JsonOpt,
) -> None:
    """The provenance of an output: the package version that wrote it, the command line, the configuration
    hash and the full configuration.

    Example: ridechaos info run.nc;  ridechaos info report/ --no-show-config --json
    """
    from ..io import read_provenance

    prov = read_provenance(file)
    if not show_config:
        prov.pop("config_toml", None)
    if json_:
        return json_out(prov)
    for k in ("ridechaos_version", "code_digest", "command_line", "config_digest"):
        echo(f"{k + ':':<20}{prov.get(k, '(not recorded)')}")
    if "ensemble_kernel" in prov:
        echo(f"{'ensemble_kernel:':<20}{prov['ensemble_kernel']}")
    if show_config:
        echo("configuration:" if "config_toml" in prov else "configuration:      (not recorded)")
        if "config_toml" in prov:
            echo(prov["config_toml"].rstrip())


cache_app = typer.Typer(help="The compiled-kernel cache: where it is, what it holds; clear it.", no_args_is_help=True,
                        add_completion=False, rich_markup_mode=None)
app.add_typer(cache_app, name="cache")


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024


@cache_app.command("info")
def cache_info_cmd(json_: bool = JsonOpt) -> None:
    """Where the compiled kernels are kept ($RIDECHAOS_CACHE_DIR or the user cache folder), the key of this
    installation (compiled sources, numba/llvmlite/numpy versions, CPU), its size and entries, and the other
    keys' folders (other versions or sources: `ridechaos cache clear --stale` removes them).

    Example: ridechaos cache info --json
    """
    from .. import _cache

    got = _cache.info()
    if json_:
        return json_out(got)
    echo(f"{'root:':<18}{got['root']}")
    echo(f"{'key:':<18}{got['key']}" + ("" if got["numba_supported"] else
         f"  (numba {got['key_parts']['numba']} untested: numba's own cache is used instead)"))
    echo(f"{'entries:':<18}{got['entries']} compiled kernels, {_size(got['bytes'])} in {got['folder']}")
    for k, v in got["key_parts"].items():
        echo(f"  {k + ':':<16}{v if len(v) < 80 else v[:77] + '...'}")
    if got["other_keys"]:
        echo(f"{'other keys:':<18}{len(got['other_keys'])} folders, "
             f"{_size(sum(o['bytes'] for o in got['other_keys']))} (stale for this installation)")


@cache_app.command("clear")
def cache_clear_cmd(stale: bool = typer.Option(False, "--stale", help="Only the other keys' folders.")) -> None:
    """Remove the compiled kernels (every key's folder, or with --stale all but this installation's); the next
    run compiles again.

    Example: ridechaos cache clear
    """
    from .. import _cache

    freed = _cache.clear(stale_only=stale)
    echo(f"removed {_size(freed)} from {_cache.cache_root()}")


def warmup_runs() -> dict[str, list[list[str]]]:
    """Each command's kernels, compiled by running it on a tiny case (same types as a full run: only the
    sizes differ).  OUT stands for a temporary folder."""
    few = ["--transient", "1", "--periods", "20"]
    sweep = ["--set", "sweep.num=2", "--set", "sweep.transient_periods=1", "--set", "sweep.record_periods=2"]
    ctl = ["--set", "control.on_periods=2", "--set", "control.periods=2"]
    return {
        "simulate": [["simulate", "--periods", "2"], ["simulate", "--periods", "2", "--out", "OUT/s.nc"],
                     ["simulate", "--periods", "2", "--set", "solver.method=dopri5"]],
        "sweep": [["sweep", *sweep]],
        "lyapunov": [["lyapunov", "--transient", "1", "--periods", "10"],
                     ["lyapunov", "--transient", "1", "--periods", "10", "--spectrum"]],
        "poincare": [["poincare", "--transient", "1", "--periods", "2"],
                     ["poincare", "--transient", "1", "--periods", "2", "--plane", "v_b=0"]],
        "bifurcation": [["bifurcation", *sweep]],
        "spectrum": [["spectrum", *few]],
        "classify": [["classify", *few]],
        "upo": [["upo", "--max-period", "1", "--transient", "1", "--periods", "20"]],
        "continue": [["continue", "--start", "2.0", "--stop", "2.1"]],
        "basins": [["basins", "--x", "x_b=-0.1:0.1:2", "--y", "v_b=-1:1:2", "--transient", "1", "--record", "16",
                    "--box", "2", "--store", "OUT/b.zarr"]],
        "curves": [["curves", "--start", "4.05", "--stop", "4.15", "--kind", "pd", "--max-points", "2"]],
        "control": [["control", "--controller", c, *ctl] for c in registry.controllers()],
        "stability": [["stability", "--controller", "pyragas", *ctl]],
        "robustness": [["robustness", "--controller", "pyragas", "--samples", "2", "--no-fullcar", *ctl]],
        "ride": [["ride", "--set", "road.kind=iso8608", "--set", "road.length=300", "--speeds-kmh", "20:20:1",
                  "--duration", "12", "--transient", "10"]],
        "map": [["map", "--x", "road.frequency=3:4:2", "--y", "road.amplitude=0.05:0.08:2", "--periods", "16",
                 "--transient", "1", "--store", "OUT/m.zarr", "--quantity", "regime,max_abs_x_b,lle"],
                ["map", "--x", "road.frequency=3:4:2", "--y", "road.amplitude=0.05:0.08:2", "--periods", "16",
                 "--transient", "1", "--store", "OUT/c.zarr", "--controller", "pyragas",
                 "--quantity", "control_success,regime"],
                ["map", "--model", "fullcar", "--x", "road.frequency=3:4:2", "--y", "road.amplitude=0.05:0.08:2",
                 "--periods", "16", "--transient", "1", "--store", "OUT/f.zarr", "--quantity",
                 "regime,max_abs_phi,lle"]],
    }


@app.command("warmup")
def warmup_cmd(
    commands: Optional[List[str]] = typer.Argument(None, help="Commands whose kernels to compile (default: all)."),
    all_: bool = typer.Option(False, "--all", help="Every command's kernels (what `reproduce` needs and more)."),
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
) -> None:
    """Compile ahead of time: run each command on a tiny case so that its kernels are in the cache (for
    container images and cluster nodes; the dask workers of `map --scheduler` share the same cache).
    Kernels depend on the model's kinds (road kind, solver method), so give the --config you will run.

    Example: ridechaos warmup control map;  ridechaos warmup --all
    """
    import contextlib
    import io
    import tempfile
    import time

    from .._cache import cache_dir

    runs = warmup_runs()
    names = list(runs) if (all_ or not commands) else list(commands)
    for n in names:
        if n not in runs:
            raise ConfigError(f"warmup: {n!r} is not one of {', '.join(runs)}")
    common = (["--config", str(config)] if config else []) + [a for s in (set_ or []) for a in ("--set", s)]
    t0 = time.perf_counter()
    quiet = state["quiet"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in names:
            t = time.perf_counter()
            info(f"warmup {n} ...")
            for argv in runs[n]:
                argv = [a.replace("OUT", tmp) for a in argv] + common
                state["quiet"] = True
                try:
                    with contextlib.redirect_stdout(io.StringIO()):
                        rc = app(args=["--quiet", *argv], prog_name="ridechaos", standalone_mode=False)
                except typer.Exit as exc:
                    rc = exc.exit_code
                finally:
                    state["quiet"] = quiet
                if rc not in (None, 0, EXIT_FAILED):  # a tiny case may "fail" (e.g. not settled): compiled all the same
                    raise ConfigError(f"warmup {n}: `ridechaos {' '.join(argv)}` ended with exit code {rc}")
            info(f"warmup {n}: {time.perf_counter() - t:.1f} s")
    info(f"warmup done in {time.perf_counter() - t0:.1f} s; kernels in {cache_dir()}")


fmu_app = typer.Typer(help="FMI: the half car (or the full car) as a co-simulation FMU for Simulink, Modelica, "
                           "CarSim or fmpy.",
                      no_args_is_help=True, add_completion=False, rich_markup_mode=None)
app.add_typer(fmu_app, name="fmu")


@fmu_app.command("export")
def fmu_export_cmd(
    config: Optional[Path] = ConfigOpt,
    set_: Optional[List[str]] = SetOpt,
    controller: str = typer.Option("passive", "--controller", help="passive (the actuator forces are inputs), "
                                   "skyhook, groundhook or pyragas (the law inside, on from control.t_on)."),
    fmi: str = typer.Option("2", "--fmi", help="FMI version: 2 (Simulink's FMU Import, OpenModelica) or 3."),
    model: str = typer.Option("halfcar", "--model", help="halfcar (4 DOF) or fullcar (7 DOF, [fullcar] keys; "
                                                         "passive: the four corner forces are inputs)."),
    out: Path = typer.Option(..., "--out", "-o", help="The .fmu file to write."),
) -> None:
    """Write a self-contained FMI 2.0 (or 3.0) co-simulation FMU of the half car (or the full car): compiled C (RK4
    inside doStep), every model key a parameter, the C sources and a CMakeLists.txt inside for other platforms.

    Examples: ridechaos fmu export --set road.frequency=4.2 --out car.fmu

    ridechaos fmu export --model fullcar --set fullcar.track_phase=0.5 --out fullcar.fmu
    """
    from ..fmu.export import export_fmu
    from .shell import load

    cfg = load(config, set_)
    if fmi not in ("2", "3"):
        raise ConfigError(f"--fmi: 2 or 3, got {fmi!r}")
    if out.suffix != ".fmu":
        raise ConfigError(f"--out: an FMU file ends in .fmu, got {out.name!r}")
    from ..analysis.orbits import RunFailed
    from .shell import fail

    try:
        path = export_fmu(cfg, out, controller=controller, fmi=fmi, model=model)
    except RunFailed as exc:  # the compiler failed: flagged, exit 1 (the input was valid)
        raise fail(str(exc)) from None
    info(f"wrote {path}")
