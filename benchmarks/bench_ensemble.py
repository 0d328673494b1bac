"""W3: an ensemble of 1024 trajectories (32 x 32 grid f in [1, 6] Hz, A in [0.01, 0.1] m, 100 periods x 400 RK4
steps, from rest) in one compiled parallel call (numba prange over members), all cores; best of 3 after warm-up.

Run: python benchmarks/bench_ensemble.py [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--side", type=int, default=32)
    args = parser.parse_args()
    import numba

    import ridechaos as rc
    from ridechaos.analysis.ensemble import ensemble, grid_updates

    cfg = rc.default_config()
    ups = grid_updates({"road.frequency": np.linspace(1, 6, args.side), "road.amplitude": np.linspace(0.01, 0.1, args.side)})
    ensemble(cfg, ups[:4], periods=2)  # compile / load
    steps = len(ups) * 100 * cfg.solver.steps_per_period
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        r = ensemble(cfg, ups, periods=100)
        times.append(time.perf_counter() - t0)
    t = min(times)
    ok = int(np.sum(r.success))
    print(f"ridechaos ensemble benchmark  {time.strftime('%Y-%m-%dT%H:%M:%S%z')}  ({numba.get_num_threads()} threads, "
          f"{os.cpu_count()} CPUs)")
    print(f"  W3 {len(ups)} members x 100 periods x 400 RK4 steps: {t:.3f} s, {steps / t / 1e6:.2f} M steps/s total "
          f"({ok} completed; target >= 16 M steps/s on 2 cores)")
    if args.json:
        args.json.write_text(json.dumps({"seconds": t, "steps": steps, "threads": numba.get_num_threads()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
