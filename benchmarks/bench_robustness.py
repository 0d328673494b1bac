"""The robustness Monte Carlo two ways, in one run: ``robustness(...)`` with a full run per plant on all
cores (``--runs``, the default: per-step settling time and eq.-(14) power per case) and with the plants as one
controlled ensemble (``--ensemble``: SIMD lanes where the controller has a lane form).  The paper's case
(road.frequency = 4.2 Hz, the [control] defaults: 100 periods uncontrolled, 200 controlled), ``--samples``
plants of the +-10 % Monte Carlo, no full car, best of ``--repeats`` after a warm-up, the two interleaved.

``--exact`` adds the ensemble on the scalar kernel (``solver.ensemble = "exact"``) as a third candidate: the
lanes against it in the same run.  All include the nominal and +8 % mass runs (full runs either way).
Correctness: every ensemble's per-case verdicts (success, completed, already periodic) must agree with the
full runs' (exit 1 otherwise).

Run: python benchmarks/bench_robustness.py [--controller fuzzy-sliding-delayed] [--samples 200] [--repeats 3]
[--exact] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numba

import ridechaos as rc
from ridechaos.control.robustness import robustness


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="fuzzy-sliding-delayed")
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--exact", action="store_true", help="also the ensemble on the scalar kernel")
    a = ap.parse_args(argv)
    cfg = rc.default_config().replace({"road.frequency": 4.2})
    modes = {"runs": (False, cfg), "ensemble": (True, cfg)}
    if a.exact:
        modes["exact-ens"] = (True, cfg.replace({"solver.ensemble": "exact"}))
    for ens, c in modes.values():  # warm-up: compile every path
        robustness(c, a.controller, samples=2, fullcar=False, ensemble=ens)
    best, res = {m: float("inf") for m in modes}, {}
    for _ in range(a.repeats):
        for m, (ens, c) in modes.items():
            t0 = time.perf_counter()
            res[m] = robustness(c, a.controller, samples=a.samples, fullcar=False, ensemble=ens)
            best[m] = min(best[m], time.perf_counter() - t0)
    keys = ("success", "run_completed", "uncontrolled_periodic")
    same = all(all(all(x[k] == y[k] for k in keys) for x, y in zip(res["runs"].cases, r.cases))
               for m, r in res.items() if m != "runs")
    out = {"controller": a.controller, "samples": a.samples, "threads": numba.get_num_threads(),
           "kernel": res["ensemble"].kernel, "best_s": best, "speedup": best["runs"] / best["ensemble"],
           "lanes_vs_exact_ensemble": best["exact-ens"] / best["ensemble"] if a.exact else None,
           "success_rate": {m: r.success_rate for m, r in res.items()}, "verdicts_agree": same}
    print(f"{a.controller}, {a.samples} plants, {out['threads']} threads, best of {a.repeats}:")
    for m in modes:
        label = {"runs": "--runs", "ensemble": "--ensemble", "exact-ens": "--ensemble, exact"}[m]
        print(f"  {label:<18} {best[m]:8.3f} s   success rate {res[m].success_rate:.1%}")
    print(f"  ensemble / runs speed: {out['speedup']:.2f}x   ({out['kernel']}); per-case verdicts agree: {same}")
    if a.exact:
        print(f"  ensemble / exact ensemble speed: {out['lanes_vs_exact_ensemble']:.2f}x")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
