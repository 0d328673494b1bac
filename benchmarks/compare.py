"""This tree against another checkout, timed alternately in one run: W1-W5 of run.py, new / old.

A refactoring must not slow the kernels down.  Give a checkout of the older code (``git worktree add
/tmp/base <commit>``); every round runs bench_rk4.py, bench_analysis.py, bench_ensemble.py and
bench_control.py (this folder's scripts, the same harness for both) once on TREE/src and once on this tree's
src, the order alternating from round to round, so that both see the same machine load.  The table gives,
per workload, the best time of each tree over the rounds and the ratio this / baseline (> 1: slower), and
every round's ratio, from which the noise of the machine can be read.

Run: python benchmarks/compare.py --baseline /tmp/base [--this TREE] [--rounds 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
THIS = HERE.parent

#: workload -> (script, extractor of its time [s] from the script's JSON)
WORKLOADS = {
    "W1 kernel, 80k RK4 steps": ("bench_rk4.py",
                                 lambda d: next(r["best_s"] for r in d["results"] if r["name"] == "ridechaos kernel")),
    "W1 simulate() kernel": ("bench_rk4.py", lambda d: next(r["best_s"] for r in d["results"]
                                                            if r["name"] == "ridechaos simulate() kernel")),
    "W2 up/down sweep": ("bench_analysis.py", lambda d: d["sweep_s"]["best"]),
    "W3 ensemble 1024 members": ("bench_ensemble.py", lambda d: d["seconds"]),
    "W4 Pyragas delay loop": ("bench_control.py", lambda d: d["pyragas_rk4_s"]),
    "W5 largest exponent": ("bench_analysis.py", lambda d: d["lle_s"]["best"]),
}


def _run(script: str, tree: Path, out: Path) -> dict | None:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    r = subprocess.run([sys.executable, str(HERE / script), "--json", str(out)], env=env, text=True,
                       capture_output=True)
    if r.returncode != 0 or not out.exists():
        print(f"  {script} on {tree} failed (exit {r.returncode}): {r.stderr.strip().splitlines()[-1:]}")
        return None
    return json.loads(out.read_text())


def _which(tree: Path) -> str:
    """The ridechaos the subprocesses import from ``tree`` (checked: PYTHONPATH must win over an install)."""
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    return subprocess.run([sys.executable, "-c", "import ridechaos; print(ridechaos.__file__)"], env=env,
                          text=True, capture_output=True).stdout.strip()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True, help="a checkout of the older code")
    ap.add_argument("--this", type=Path, default=THIS, help="the newer checkout (default: this one)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    trees = {"baseline": args.baseline.resolve(), "this": args.this.resolve()}
    for label, tree in trees.items():
        got = _which(tree)
        if not got.startswith(str(tree / "src")):
            print(f"error: {label} tree {tree}: ridechaos is imported from {got}, not from its src/")
            return 2
    scripts = sorted({s for s, _ in WORKLOADS.values()})
    times = {label: {w: [] for w in WORKLOADS} for label in trees}
    with tempfile.TemporaryDirectory() as d:
        for r in range(args.rounds):
            order = list(trees.items()) if r % 2 == 0 else list(trees.items())[::-1]
            for label, tree in order:
                print(f"round {r + 1}/{args.rounds}: {label} ({tree})", flush=True)
                for script in scripts:
                    data = _run(script, tree, Path(d) / f"{label}-{r}-{script}.json")
                    for w, (s, get) in WORKLOADS.items():
                        if s == script and data is not None:
                            times[label][w].append(get(data))
    rows = []
    print(f"\n{'workload':<28} {'baseline':>10} {'this':>10} {'this/base':>10}   per round")
    for w in WORKLOADS:
        b, t = times["baseline"][w], times["this"][w]
        if not b or not t:
            continue
        per = [y / x for x, y in zip(b, t)]
        rows.append({"workload": w, "baseline_s": min(b), "this_s": min(t), "ratio": min(t) / min(b),
                     "round_ratios": per, "baseline_all_s": b, "this_all_s": t})
        print(f"{w:<28} {min(b):9.4f}s {min(t):9.4f}s {min(t) / min(b):9.3f}x   "
              + " ".join(f"{x:.3f}" for x in per))
    if args.json:
        args.json.write_text(json.dumps({"baseline": str(trees["baseline"]), "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
