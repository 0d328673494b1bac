"""All benchmarks in one run, then one summary table of the ratios measured in that run.

Runs, each as a subprocess writing JSON: bench_rk4.py (W1: one trajectory against the hand-written C loop
and scipy), bench_analysis.py (W2: the up/down sweep against the C loop for the same steps; W5: the largest
exponent against a plain run), bench_ensemble.py (W3: 1024 members, all cores, against C with OpenMP and a
plain numba prange loop), bench_controlled_ensemble.py (W3c: the same members under Pyragas, the lanes against
an optimised scalar C loop with delay), bench_fullcar_ensemble.py (W3f: 512 rolling full cars in lanes against an
optimised scalar C full car with OpenMP), bench_control.py (W4: the delay loop against the ODE kernel, a hand-written C
loop with delay and jitcdde), bench_ride.py (``ridechaos ride``: 13 speeds x 8 realisations x 60 s);
bench_curves.py (a 200-point period-doubling curve against the branch over the same range), bench_basins.py
--side 64 (a basin slice against the lane ensemble of the same members; 128 and 512 by hand);
bench_memory.py (a 1000 x 1000 map's peak memory) only with --memory (minutes).  jitcode is a W1 peer when
installed (``pip install ".[bench]"``).  Not here: jax/diffrax (not installed on the reference machine).

Run: python benchmarks/run.py [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _run(script: str, out: Path, *extra: str) -> dict | None:
    cmd = [sys.executable, str(HERE / script), "--json", str(out), *extra]
    print(f"$ {' '.join(cmd[1:])}", flush=True)
    r = subprocess.run(cmd, text=True)
    if r.returncode != 0 or not out.exists():
        print(f"  {script} failed (exit {r.returncode})")
        return None
    return json.loads(out.read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--memory", action="store_true", help="also the 1000 x 1000 map's peak memory (minutes)")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        rk4 = _run("bench_rk4.py", d / "rk4.json")
        ana = _run("bench_analysis.py", d / "analysis.json")
        ens = _run("bench_ensemble.py", d / "ensemble.json")
        cen = _run("bench_controlled_ensemble.py", d / "controlled.json")
        fce = _run("bench_fullcar_ensemble.py", d / "fullcar.json")
        ctl = _run("bench_control.py", d / "control.json")
        rd = _run("bench_ride.py", d / "ride.json")
        cur = _run("bench_curves.py", d / "curves.json")
        bas = _run("bench_basins.py", d / "basins.json", "--side", "64")
        mem = _run("bench_memory.py", d / "memory.json") if args.memory else None
    if rk4:
        by = {r["name"]: r for r in rk4["results"]}
        k = by.get("ridechaos kernel")
        c = next((r for n, r in by.items() if n.startswith("C loop")), None)  # the reference C build
        if k and c:
            c = by.get("C loop (gcc -O3)", c)  # bench_rk4's reference build
            rows.append(("W1 one trajectory (80k RK4 steps)", k["best_s"], "C loop (gcc -O3)", c["best_s"],
                         ">= 0.80x C", k["speed_vs_c"] >= 0.8))
            opt = by.get("C loop, optimised (FMA, 6 sincos)")
            if opt:  # issue 24's bar: >= 0.9x the optimised scalar C loop
                rows.append(("W1 vs optimised scalar C", k["best_s"], "C loop, optimised", opt["best_s"],
                             ">= 0.90x opt. C", opt["best_s"] / k["best_s"] >= 0.9))
                for name, label in (("ridechaos fast kernel (registers)", "W1 fast kernel (registers)"),
                                    ("ridechaos simulate() fast", "W1 simulate() fast, end to end")):
                    f = by.get(name)
                    if f:  # solver.trajectory = "fast"
                        rows.append((label, f["best_s"], "C loop, optimised", opt["best_s"], ">= 0.90x opt. C",
                                     opt["best_s"] / f["best_s"] >= 0.9))
                near = by.get("C loop, optimised + inline near-zero pitch sincos")
                f = by.get("ridechaos fast kernel (registers)")
                if near and f:  # beyond the peer: the C with the register kernel's sincos technique
                    rows.append(("W1 fast kernel vs C + its sincos", f["best_s"], "C opt. + near sincos",
                                 near["best_s"], "-", None))
            for n, r in by.items():
                if n.startswith("C loop") and r is not c and r is not opt and "near-zero" not in n:
                    rows.append(("W1 vs " + n, k["best_s"], n[:20], r["best_s"], "-", None))
        for name, r in by.items():
            if name.startswith(("scipy", "jitcode")) and k:
                rows.append(("W1 vs " + name, k["best_s"], name, r["best_s"], "-", None))
    if ana:
        sw = ana.get("sweep_s", {}).get("best")
        c = ana.get("c_loop_same_steps_s", {}).get("best")
        if sw:
            rows.append(("W2 up/down sweep (8.04 M steps)", sw, "C loop, same steps", c, "< 2.5 s", sw < 2.5))
        lle, plain = ana.get("lle_s", {}).get("best"), ana.get("plain_run_s", {}).get("best")
        if lle and plain:
            rows.append(("W5 largest exponent, 200 periods", lle, "plain run", plain, "<= 3x plain", lle / plain <= 3))
    if ens:
        rate = ens["steps"] / ens["seconds"] / 1e6
        rows.append((f"W3 ensemble 1024 x 100 periods ({rate:.1f} M steps/s)", ens["seconds"], "-", None,
                     ">= 16 M steps/s", rate >= 16))
        by = {r["name"]: r for r in ens.get("results", [])}
        if "C loop, OpenMP" in by:
            c = by["C loop, OpenMP"]["best_s"]
            # the 16 M against its C-with-OpenMP 21 M: the same ratio on this machine
            rows.append(("W3 vs C loop, OpenMP", ens["seconds"], "C loop, OpenMP", c, ">= 0.76x C (16/21)",
                         c / ens["seconds"] >= 16 / 21))
        if "optimised C, OpenMP" in by:  # issue 24's bar for the lane kernel: >= 5x this
            c = by["optimised C, OpenMP"]["best_s"]
            rows.append(("W3 vs optimised C, OpenMP", ens["seconds"], "optimised C, OpenMP", c, ">= 5x opt. C",
                         c / ens["seconds"] >= 5))
        if "SIMD C lanes, OpenMP" in by:
            rows.append(("W3 vs SIMD C lanes (the limit)", ens["seconds"], "SIMD C lanes, OpenMP",
                         by["SIMD C lanes, OpenMP"]["best_s"], "-", None))
        if "SIMD C + near sincos" in by:  # the lanes' block-wise pitch sincos ported back to the SIMD C loop
            rows.append(("W3 vs SIMD C + its near sincos", ens["seconds"], "SIMD C + near sincos",
                         by["SIMD C + near sincos"]["best_s"], "-", None))
        for name in ("ridechaos exact", "C loop, 1 thread", "plain numba prange"):
            if name in by:
                rows.append((f"W3 vs {name}", ens["seconds"], name, by[name]["best_s"], "-", None))
    if cen:
        by = {r["name"]: r for r in cen["results"]}
        lanes = by["ridechaos lanes"]
        rate = lanes["steps_per_s"] / 1e6
        if "optimised C, OpenMP" in by:  # issue 24's bar for the controlled lanes: >= 4x this
            c = by["optimised C, OpenMP"]["best_s"]
            rows.append((f"W3c Pyragas ensemble ({rate:.1f} M steps/s)", lanes["best_s"], "optimised C, OpenMP", c,
                         ">= 4x opt. C", c / lanes["best_s"] >= 4))
        for name, label in (("SIMD C lanes, OpenMP", "W3c vs SIMD C lanes with delay (the limit)"),
                            ("SIMD C + near sincos", "W3c vs SIMD C with delay + near sincos")):
            if name in by:
                rows.append((label, lanes["best_s"], name, by[name]["best_s"], "-", None))
        rows.append(("W3c vs ridechaos exact", lanes["best_s"], "ridechaos exact", by["ridechaos exact"]["best_s"],
                     "-", None))
    if fce:
        by = {r["name"]: r for r in fce["results"]}
        lanes = by["ridechaos full car"]
        rate = lanes["steps_per_s"] / 1e6
        rows.append((f"W3f full-car ensemble ({rate:.1f} M steps/s)", lanes["best_s"], "optimised C, OpenMP",
                     by["optimised C, OpenMP"]["best_s"], "-", None))
        rows.append(("W3f vs ridechaos exact", lanes["best_s"], "ridechaos exact", by["ridechaos full car exact"]["best_s"],
                     "-", None))
    if ctl:
        rows.append(("W4 Pyragas delay loop (80k steps)", ctl["pyragas_rk4_s"], "ODE kernel", ctl["passive_rk4_s"],
                     "< 15 ms", ctl["pyragas_rk4_s"] < 0.015))
        if "c_pyragas_rk4_s" in ctl:  # the 6 M against about 10 M steps/s for C: 0.6
            rows.append(("W4", ctl["pyragas_rk4_s"], "C loop with delay", ctl["c_pyragas_rk4_s"], ">= 0.6x C",
                         ctl["c_pyragas_rk4_s"] / ctl["pyragas_rk4_s"] >= 0.6))
        if ctl.get("c_opt_pyragas_rk4_s"):  # issue 24's bar: >= 0.9x the optimised C loop with delay
            for key, label in (("pyragas_rk4_s", "W4 exact vs optimised C"),
                               ("pyragas_rk4_fast_s", "W4 fast (registers)")):
                if ctl.get(key):
                    rows.append((label, ctl[key], "optimised C with delay", ctl["c_opt_pyragas_rk4_s"],
                                 ">= 0.90x opt. C", ctl["c_opt_pyragas_rk4_s"] / ctl[key] >= 0.9))
        if ctl.get("c_near_pyragas_rk4_s") and ctl.get("pyragas_rk4_fast_s"):  # beyond the peer
            rows.append(("W4 fast vs C + its sincos", ctl["pyragas_rk4_fast_s"], "C opt. + near sincos",
                         ctl["c_near_pyragas_rk4_s"], "-", None))
        if "jitcdde_s" in ctl:
            rows.append(("W4 vs jitcdde", ctl["pyragas_rk4_s"], "jitcdde", ctl["jitcdde_s"], "-", None))
    if rd:
        rows.append((f"ride {rd['runs']} runs x 60 s (ISO 8608)", rd["wall_s"], "-", None, "<= 30 s warm",
                     rd["wall_s"] <= rd["bar_s"]))
    if cur:
        rows.append((f"curve, {cur['curve_points']} points (period doubling)", cur["curve_s"], "branch, same range",
                     cur["branch_s"], "<= 20x branch", cur["ratio"] <= 20))
    if bas:
        rows.append((f"basin slice {bas['side']} x {bas['side']}, {bas['periods']} periods", bas["basins_s"],
                     "lane ensemble, same", bas["ensemble_s"], "<= 1.2x ensemble", bas["ratio"] <= 1.2))
    if mem:
        rows.append((f"map 1000 x 1000 peak memory ({mem['peak_rss_mib']:.0f} MiB)", mem["seconds"], "-", None,
                     "< 2 GB", mem["peak_rss_mib"] * 2**20 < 2e9))
    print(f"\nridechaos benchmarks  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}  (ratio = peer time / ridechaos time)")
    print(f"  {'workload':<48} {'ridechaos':>11} {'peer':<20} {'peer time':>10} {'ratio':>7}  target")
    for name, t, peer, tp, target, met in rows:
        ratio = f"{tp / t:6.2f}x" if tp else "      -"
        tps = f"{tp:9.4f}s" if tp else "         -"
        verdict = "" if met is None else ("met" if met else "NOT met")
        print(f"  {name:<48} {t:10.4f}s {peer:<20} {tps} {ratio}  {target} {verdict}")
    if args.json:
        args.json.write_text(json.dumps([dict(zip(("workload", "ridechaos_s", "peer", "peer_s", "target", "met"), r))
                                         for r in rows], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
