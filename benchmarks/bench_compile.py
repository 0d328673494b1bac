"""Compile time: each kernel family in an empty cache, and the default test suite's compilations.

Each family runs in its own new process with empty numba and ridechaos caches (``NUMBA_CACHE_DIR`` and
``RIDECHAOS_CACHE_DIR`` pointing at new temporary folders), so its figure is everything that family
compiles, shared helpers included: the first call (compile + run) minus a second identical call (run
only), and numba's own count of the functions it compiled (``numba:compile`` events, outermost and all).

With ``--baseline TREE`` (a checkout of other code, e.g. ``git worktree add /tmp/base <commit>``) every
family runs alternately on TREE/src and on this tree's src, in the same run, and the table gives the
ratio.  ``--suite`` also runs the default test suite (``python -m pytest -n 0``: in one process, without the
worker processes of the project's pytest options) on this tree in an empty cache with a probe plugin that counts its compilations: specialisations compiled, compile seconds, share of the
suite's wall time.

Run: python benchmarks/bench_compile.py [--baseline TREE] [--families NAME,...] [--suite] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: name -> Python code run twice (cold, then warm) after ``cfg = rc.default_config()`` and the imports.
FAMILIES = {
    "plain run (RK4)": "rc.simulate(cfg, periods=2)",
    "adaptive run (DOPRI5)": "rc.simulate(cfg.replace({'solver.method': 'dopri5'}), periods=2)",
    "largest exponent (8 + 8 variational)": "lyapunov(cfg, transient_periods=1, periods=10)",
    "exponent spectrum (8 + 64 variational)": "lyapunov(cfg, spectrum=True, transient_periods=1, periods=10)",
    "periodic orbit (shooting, monodromy)": "find_periodic_orbit(cfg, from_run_periods=2)",
    **{f"delay loop: {c}": f"simulate_controlled(cfg, {c!r}, on_periods=1, periods=2)"
       for c in ("pyragas", "sliding-delayed", "fuzzy-sliding-delayed", "skyhook", "lqr", "sliding", "ogy",
                 "passive")},
    "ensemble (prange)": "ensemble(cfg, UPD, periods=2)",
    "ensemble with exponents": "ensemble(cfg, UPD, periods=2, lle_periods=2)",
    "controlled ensemble (pyragas)": "controlled_ensemble(cfg, 'pyragas', UPD, on_periods=1, periods=4)",
    "Floquet products (pyragas loop)": "controlled_floquet(cfg.replace({'control.on_periods': 2, "
                                       "'control.periods': 2}), 'pyragas', k=2)",
}

_PRELUDE = """
import json, sys, time
t_import = time.perf_counter()
import ridechaos as rc
from ridechaos._jit import njit  # noqa: F401  (the compiled core's helpers)
from ridechaos.analysis.lyapunov import lyapunov
from ridechaos.analysis.orbits import find_periodic_orbit
from ridechaos.analysis.ensemble import ensemble
from ridechaos.control.ensemble import controlled_ensemble
from ridechaos.control.closedloop import simulate_controlled
from ridechaos.control.floquet import controlled_floquet
t_import = time.perf_counter() - t_import
cfg = rc.default_config()
UPD = [{"road.frequency": f} for f in (3.0, 4.0)]
sys.path.insert(0, BENCH)
from _compile_probe import install
stats = install()
"""


def _family_code(stmt: str) -> str:
    return f"BENCH = {str(HERE)!r}\n" + _PRELUDE + f"""
t = time.perf_counter(); {stmt}; cold = time.perf_counter() - t
first = dict(stats)
t = time.perf_counter(); {stmt}; warm = time.perf_counter() - t
print(json.dumps({{"cold_s": cold, "warm_s": warm, "import_s": t_import, "compile_s": first["compile_s"],
                  "outer": first["outer"], "all": first["all"]}}))
"""


def run_family(tree: Path, stmt: str) -> dict:
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, PYTHONPATH=str(tree / "src"), NUMBA_CACHE_DIR=str(Path(d) / "numba"),
                   RIDECHAOS_CACHE_DIR=str(Path(d) / "ridechaos"))
        r = subprocess.run([sys.executable, "-c", _family_code(stmt)], env=env, capture_output=True, text=True,
                           cwd=d)
    if r.returncode != 0:
        return {"error": (r.stderr.strip().splitlines() or ["?"])[-1]}
    return json.loads(r.stdout.strip().splitlines()[-1])


#: The issue's two user-facing figures: whole commands, cold (empty caches) then warm (kernels cached).
COMMANDS = {
    "control --controller pyragas --no-lle": ["control", "--controller", "pyragas", "--no-lle", "--json"],
    "reproduce (defaults)": ["reproduce", "--out", "OUT/report", "--no-cache", "--json"],
}


def run_command(tree: Path, argv: list[str]) -> dict:
    """Wall time of ``ridechaos ARGV`` in an empty cache, then again with the kernels cached."""
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, PYTHONPATH=str(tree / "src"), NUMBA_CACHE_DIR=str(Path(d) / "numba"),
                   RIDECHAOS_CACHE_DIR=str(Path(d) / "ridechaos"))
        argv = [a.replace("OUT", d) for a in argv]
        out = {}
        for label in ("cold_s", "warm_s"):
            t = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "ridechaos.cli", *argv], env=env, capture_output=True,
                               text=True, cwd=d)
            out[label] = time.perf_counter() - t
            if r.returncode not in (0, 1):
                return {"error": (r.stderr.strip().splitlines() or ["?"])[-1]}
            out["said_compiling"] = out.get("said_compiling", "compiling" in r.stderr)
        return out


def run_suite(tree: Path, out_json: Path) -> dict:
    """The default suite in an empty cache with the compile probe (benchmarks/_compile_probe.py)."""
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, PYTHONPATH=f"{tree / 'src'}{os.pathsep}{HERE}", NUMBA_CACHE_DIR=str(Path(d) / "nb"),
                   RIDECHAOS_CACHE_DIR=str(Path(d) / "rc"), RIDECHAOS_COMPILE_PROBE=str(out_json))
        t = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "_compile_probe"], cwd=tree, env=env,
                           capture_output=True, text=True)
        wall = time.perf_counter() - t
    res = json.loads(out_json.read_text()) if out_json.exists() else {}
    res.update(wall_s=wall, exit=r.returncode, tail=r.stdout.strip().splitlines()[-1:] if r.stdout else [])
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, help="a checkout of the code to compare with (its src/ is used)")
    ap.add_argument("--families", help="comma-separated names (substrings) to run; default all")
    ap.add_argument("--suite", action="store_true", help="also the default test suite in an empty cache")
    ap.add_argument("--commands", action="store_true", help="also whole commands (control, reproduce) cold and warm")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    names = list(FAMILIES)
    if args.families:
        want = [w.strip() for w in args.families.split(",")]
        names = [n for n in names if any(w in n for w in want)]
    trees = [("this", ROOT)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    results: dict[str, dict] = {}
    print(f"ridechaos compile benchmark  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}  ({len(names)} families, "
          f"empty caches, new process each)", flush=True)
    for name in names:
        results[name] = {}
        for label, tree in (trees if len(results) % 2 else trees[::-1]):  # alternate the order
            results[name][label] = run_family(tree, FAMILIES[name])
        row = results[name]
        this = row["this"]
        line = f"  {name:<40} "
        if "error" in this:
            line += f"this: failed ({this['error']})"
        else:
            line += f"this {this['cold_s'] - this['warm_s']:7.1f} s ({this['outer']:3d}/{this['all']:3d})"
        if "baseline" in row:
            b = row["baseline"]
            if "error" in b:
                line += f"   baseline: failed ({b['error']})"
            else:
                line += f"   baseline {b['cold_s'] - b['warm_s']:7.1f} s ({b['outer']:3d}/{b['all']:3d})"
                if "error" not in this:
                    line += f"   ratio {(this['cold_s'] - this['warm_s']) / (b['cold_s'] - b['warm_s']):5.2f}"
        print(line, flush=True)
    out = {"families": results}
    for label in [t[0] for t in trees]:
        ok = [r[label] for r in results.values() if "error" not in r[label]]
        out[f"total_{label}_s"] = sum(r["cold_s"] - r["warm_s"] for r in ok)
    print(f"  sum of families: this {out['total_this_s']:.1f} s"
          + (f", baseline {out['total_baseline_s']:.1f} s" if args.baseline else ""))
    print("  (seconds = first call - second call, each family in a new process with empty caches; "
          "(n/m) = outermost / all functions numba compiled)")
    if args.commands:
        out["commands"] = {}
        for name, argv in COMMANDS.items():
            row = {label: run_command(tree, argv) for label, tree in trees}
            out["commands"][name] = row
            line = f"  ridechaos {name:<36}"
            for label, _ in trees:
                r = row[label]
                line += (f" {label}: failed ({r['error']})" if "error" in r else
                         f" {label}: cold {r['cold_s']:6.1f} s, warm {r['warm_s']:6.1f} s;")
            if len(trees) == 2 and all("error" not in row[lb] for lb, _ in trees):
                line += f" cold ratio {row['this']['cold_s'] / row['baseline']['cold_s']:.2f}"
            print(line, flush=True)
    if args.suite:
        with tempfile.TemporaryDirectory() as d:
            s = run_suite(ROOT, Path(d) / "probe.json")
        out["suite"] = s
        if "compile_s" in s:
            print(f"  default test suite, empty cache: {s['wall_s']:.0f} s wall, {s['compile_s']:.0f} s compiling "
                  f"({100 * s['compile_s'] / s['wall_s']:.0f} %), {s['outer']} outermost / {s['all']} functions "
                  f"compiled; pytest: {' '.join(s['tail'])}")
        else:
            print(f"  default test suite failed: exit {s['exit']} {s['tail']}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
