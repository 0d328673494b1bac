"""A two-parameter curve against the 1-parameter branch over the same range (issue 25's bar: a fold or
period-doubling curve of 200 points at most 20x the cost of the branch).

The curve: the default car's period-doubling curve of the period-1 orbit in (road.frequency, road.amplitude),
started at the doubling near 4.10 Hz that ``continue`` finds at A = 0.08 m, 100 points each way (200 in all;
its codimension-2 tests included).  The branch: ``continue`` over the curve's frequency range at A = 0.08 m
(the defaults: ds_max 0.05).  Both warm (kernels compiled first), best of ``--repeats``.

Run: python benchmarks/bench_curves.py [--repeats 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    import ridechaos as rc
    from ridechaos.analysis.continuation import continue_orbits
    from ridechaos.analysis.curves import curves_study

    cfg = rc.default_config()
    br0 = continue_orbits(cfg, start=3.9, stop=4.3)
    pd = [b for b in br0.bifurcations if b.kind == "period-doubling"]
    if not pd:
        raise SystemExit("bench_curves: no period doubling near 4.1 Hz")
    from ridechaos.analysis.continuation import Branch

    start = Branch(br0.param, br0.k, br0.p, br0.x, br0.multipliers, br0.stable, br0.amplitude, pd[:1])
    best_c = best_b = float("inf")
    for _ in range(max(1, args.repeats)):
        t = time.perf_counter()
        st = curves_study(cfg, from_branch=start, kinds=("pd",), max_points=100, x_range=(1.0, 8.0),
                          y_range=(0.001, 1.0), ds_max=0.02)
        best_c = min(best_c, time.perf_counter() - t)
        c = st.curves[0]
        lo, hi = float(c.p[:, 0].min()), float(c.p[:, 0].max())
        t = time.perf_counter()
        br = continue_orbits(cfg, start=lo, stop=hi)
        best_b = min(best_b, time.perf_counter() - t)
    row = {"curve_points": int(c.p.shape[0]), "curve_s": best_c, "curve_message": c.message,
           "frequency_range_hz": [lo, hi], "branch_points": int(br.p.size), "branch_s": best_b,
           "ratio": best_c / best_b, "target_ratio_max": 20.0,
           "per_point_ms": {"curve": 1e3 * best_c / c.p.shape[0], "branch": 1e3 * best_b / br.p.size}}
    print(f"period-doubling curve: {row['curve_points']} points in {best_c:.2f} s "
          f"({row['per_point_ms']['curve']:.1f} ms/point), f in [{lo:.3f}, {hi:.3f}] Hz")
    print(f"1-parameter branch over that range: {row['branch_points']} points in {best_b:.2f} s "
          f"({row['per_point_ms']['branch']:.1f} ms/point)")
    print(f"ratio curve / branch = {row['ratio']:.2f} (target <= 20: {'met' if row['ratio'] <= 20 else 'NOT met'})")
    if args.json:
        args.json.write_text(json.dumps(row, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
