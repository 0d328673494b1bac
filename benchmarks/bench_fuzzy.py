"""The fuzzy switching-gain tuner: one Mamdani inference, and the controlled runs it dominates.

1. One inference (``ridechaos.control.fuzzy.infer``, the default tables, 101 output samples), in a compiled
   loop over 200,000 random inputs, against
   * the merge form: the previous implementation (commit 3de38d2), kept here as the baseline: the 101
     samples merged with the clipped terms' corners in one sequential loop, five branching triangle
     evaluations per sample;
   * scikit-fuzzy's control module (``ControlSystemSimulation.compute``), the library a Python user would
     reach for, per call from Python.
   All three agree (the first two to 1e-12, scikit-fuzzy to 1e-9: tests/test_control.py).
2. ``simulate_controlled`` at 4.2 Hz (100 periods off, 200 on, 400 steps a period: 120,000 RK4 steps, 8
   inferences a controlled step) for sliding-delayed (no fuzzy tuning), fuzzy-sliding-delayed (the paper's
   controller, the default ``control.kind``) and fuzzy-sliding-ni; with ``--baseline TREE`` (a checkout of the
   older code, ``git worktree add /tmp/base 3de38d2``) each tree's runs alternate in subprocesses, so that both
   see the same machine load.

3. ``robustness`` of fuzzy-sliding-delayed at 4.2 Hz, the nominal and +8 % mass plants and 20 Monte Carlo
   plants (no full car), on one thread and on two (the cases on threads, the kernels releasing the GIL), and
   the baseline's (one case after another).

Run: python benchmarks/bench_fuzzy.py [--baseline TREE] [--rounds 5] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CONTROLLERS = ("sliding-delayed", "fuzzy-sliding-delayed", "fuzzy-sliding-ni")

_RUNS = """
import json, sys, time
from ridechaos.config import default_config
from ridechaos.control.closedloop import simulate_controlled
cfg = default_config().replace({"road.frequency": 4.2})
out = {}
for name in %r:
    simulate_controlled(cfg, name, metrics=False)
    best, best_m = 1e9, 1e9
    for _ in range(%d):
        t = time.perf_counter(); simulate_controlled(cfg, name, metrics=False); best = min(best, time.perf_counter() - t)
        t = time.perf_counter(); r = simulate_controlled(cfg, name); best_m = min(best_m, time.perf_counter() - t)
    out[name] = {"run_s": best, "with_metrics_s": best_m, "settling_time_s": r.metrics["settling_time_s"],
                 "chaos_removed": r.metrics["chaos_removed"]}
print(json.dumps(out))
"""

_ROBUSTNESS = """
import inspect, json, time
from ridechaos.config import default_config
from ridechaos.control.robustness import robustness
cfg = default_config().replace({"road.frequency": 4.2})
threads = "workers" in inspect.signature(robustness).parameters
kw = [dict(workers=1), dict(workers=2)] if threads else [{}]
robustness(cfg, "fuzzy-sliding-delayed", samples=1, fullcar=False, **kw[0])
out = {}
for k in kw:
    t = time.perf_counter()
    r = robustness(cfg, "fuzzy-sliding-delayed", samples=20, fullcar=False, **k)
    out["workers %d" % k.get("workers", 1)] = {"s": time.perf_counter() - t, "success_rate": r.success_rate}
print(json.dumps(out))
"""


def merge_form():
    """The previous inference (3de38d2's ``fuzzy.infer``), for the per-call baseline."""
    from numba import njit

    from ridechaos.control.fuzzy import F_N, F_OUT, F_RULES, _tri

    @njit
    def infer_merge(x1, x2, F, off, extra):
        x1 = min(max(x1, 0.0), 1.0)
        x2 = min(max(x2, 0.0), 1.0)
        m1_0 = _tri(x1, F[off + 0], F[off + 1], F[off + 2])
        m1_1 = _tri(x1, F[off + 3], F[off + 4], F[off + 5])
        m1_2 = _tri(x1, F[off + 6], F[off + 7], F[off + 8])
        m2_0 = _tri(x2, F[off + 9], F[off + 10], F[off + 11])
        m2_1 = _tri(x2, F[off + 12], F[off + 13], F[off + 14])
        m2_2 = _tri(x2, F[off + 15], F[off + 16], F[off + 17])
        # strength of each output label: max over its rules of min(m1_i, m2_j)
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        w3 = 0.0
        w4 = 0.0
        for i in range(3):
            a = m1_0 if i == 0 else (m1_1 if i == 1 else m1_2)
            for j in range(3):
                b = m2_0 if j == 0 else (m2_1 if j == 1 else m2_2)
                w = min(a, b)
                r = int(F[off + F_RULES + 3 * i + j])
                if r == 0:
                    w0 = max(w0, w)
                elif r == 1:
                    w1 = max(w1, w)
                elif r == 2:
                    w2 = max(w2, w)
                elif r == 3:
                    w3 = max(w3, w)
                else:
                    w4 = max(w4, w)
        n = int(F[off + F_N])
        o = off + F_OUT
        # the sample points of [0, 1] plus, per output term, the two points where it reaches its rule
        # strength (the corners of the clipped triangle), merged in order
        ne = 0
        for q in range(5):
            wq = w0 if q == 0 else (w1 if q == 1 else (w2 if q == 2 else (w3 if q == 3 else w4)))
            a = F[o + 3 * q]
            b = F[o + 3 * q + 1]
            c = F[o + 3 * q + 2]
            if 0.0 < wq < 1.0:
                if b > a:
                    extra[ne] = a + wq * (b - a)
                    ne += 1
                if c > b:
                    extra[ne] = c - wq * (c - b)
                    ne += 1
        for i in range(1, ne):  # insertion sort of at most 10 values
            v = extra[i]
            j = i - 1
            while j >= 0 and extra[j] > v:
                extra[j + 1] = extra[j]
                j -= 1
            extra[j + 1] = v
        du = 1.0 / (n - 1)
        area = 0.0
        moment = 0.0
        yp = 0.0
        up = -1.0
        k = 0
        e = 0
        while k < n or e < ne:
            uk = k * du if k < n else 2.0
            if e < ne and extra[e] < uk:
                u = extra[e]
                e += 1
            else:
                u = uk
                k += 1
                if e < ne and extra[e] == u:
                    e += 1
            y = min(w0, _tri(u, F[o], F[o + 1], F[o + 2]))
            y = max(y, min(w1, _tri(u, F[o + 3], F[o + 4], F[o + 5])))
            y = max(y, min(w2, _tri(u, F[o + 6], F[o + 7], F[o + 8])))
            y = max(y, min(w3, _tri(u, F[o + 9], F[o + 10], F[o + 11])))
            y = max(y, min(w4, _tri(u, F[o + 12], F[o + 13], F[o + 14])))
            if up >= 0.0 and u > up:  # exact integrals of the linear interpolant on [up, u]
                d = u - up
                area += 0.5 * d * (yp + y)
                moment += d / 6.0 * (up * (2.0 * yp + y) + u * (yp + 2.0 * y))
            yp = y
            up = u
        if area <= 0.0:
            return 0.0
        return moment / area

    return infer_merge


def per_call(rounds: int) -> dict:
    from numba import njit

    import ridechaos as rc
    from ridechaos.control import fuzzy
    from ridechaos.control.sliding_delayed import fuzzy_system, fuzzy_tables

    F = fuzzy_system(rc.default_config())
    merge = merge_form()

    def looped(fn):
        @njit
        def loop(F, xs, ex):
            s = 0.0
            for i in range(xs.shape[0]):
                s += fn(xs[i, 0], xs[i, 1], F, 0, ex)
            return s
        return loop

    xs = np.random.default_rng(0).uniform(0, 1.2, (200_000, 2))
    ex = np.empty(10)
    out = {}
    sums = {}
    for name, fn in (("table form (ridechaos)", looped(fuzzy.infer)), ("merge form (3de38d2)", looped(merge))):
        fn(F, xs[:10], ex)
        best = 1e9
        for _ in range(rounds):
            t = time.perf_counter()
            sums[name] = fn(F, xs, ex)
            best = min(best, time.perf_counter() - t)
        out[name] = best / xs.shape[0] * 1e9
    try:
        sim = fuzzy.to_scikit_fuzzy(*fuzzy_tables(rc.default_config()))
    except ImportError:
        sim = None
    if sim is not None:
        m = 300
        t = time.perf_counter()
        for x1, x2 in np.minimum(xs[:m], 1.0):
            sim.input["s"], sim.input["sd"] = x1, x2
            sim.compute()
        out["scikit-fuzzy 0.5 ControlSystemSimulation"] = (time.perf_counter() - t) / m * 1e9
    rel = abs(sums["table form (ridechaos)"] - sums["merge form (3de38d2)"]) / abs(sums["merge form (3de38d2)"])
    return {"ns_per_call": out, "sum_relative_difference": rel}


def runs(tree: Path | None, rounds: int) -> dict:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree / "src")
    r = subprocess.run([sys.executable, "-c", _RUNS % (CONTROLLERS, rounds)], env=env, capture_output=True,
                       text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def robustness_times(tree: Path | None) -> dict:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree / "src")
    r = subprocess.run([sys.executable, "-c", _ROBUSTNESS], env=env, capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, help="a checkout of the older code, timed alternately")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    res = {"per_call": per_call(a.rounds)}
    print("one inference (ns a call):")
    for k, v in res["per_call"]["ns_per_call"].items():
        print(f"  {k:<44} {v:10.0f}")
    print(f"  sums of the two compiled forms over 200,000 inputs differ by {res['per_call']['sum_relative_difference']:.1e}"
          " (relative)")
    trees = [("this", None)] + ([("baseline", a.baseline)] if a.baseline else [])
    best = {}
    for rnd in range(2):  # alternate: this, baseline, baseline, this
        for label, tree in (trees if rnd == 0 else trees[::-1]):
            r = runs(tree, max(1, a.rounds // 2))
            for name, v in r.items():
                b = best.setdefault(label, {}).setdefault(name, v)
                if v["run_s"] < b["run_s"]:
                    b["run_s"] = v["run_s"]
                b["with_metrics_s"] = min(b["with_metrics_s"], v["with_metrics_s"])
    res["simulate_controlled"] = best
    print("simulate_controlled at 4.2 Hz, 120,000 RK4 steps (best; s):")
    for name in CONTROLLERS:
        row = f"  {name:<24}"
        for label, _ in trees:
            v = best[label][name]
            row += f" {label}: run {v['run_s']:.3f}, with metrics {v['with_metrics_s']:.3f} (settling {v['settling_time_s']:.2f} s)"
        if a.baseline:
            row += f"  baseline / this: {best['baseline'][name]['run_s'] / best['this'][name]['run_s']:.2f}x"
        print(row)
    rob = {label: robustness_times(tree) for label, tree in trees}
    res["robustness_20"] = rob
    print("robustness, fuzzy-sliding-delayed, 22 half-car cases (s):")
    for label, r in rob.items():
        print(f"  {label}: " + ", ".join(f"{k} {v['s']:.2f} (success {v['success_rate']:.0%})" for k, v in r.items()))
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
