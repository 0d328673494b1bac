"""Peak memory of a large map: ``--side`` x ``--side`` points (default 1000 x 1000 = 10^6 runs) of the passive
car over road frequency and amplitude, regime, period and max |x_b|, into a Zarr store in a temporary
folder.  Nothing but each chunk's reductions is kept, so the peak resident memory (``ru_maxrss``) stays
far below the 2 GB target whatever the grid.  Each point is short (``--periods`` periods of ``--spp``
steps) since only memory is measured here; the speed of maps is W3's.

Run: python benchmarks/bench_memory.py [--side 1000] [--chunk 100] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
import warnings
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=1000)
    ap.add_argument("--chunk", type=int, default=100)
    ap.add_argument("--periods", type=int, default=16)
    ap.add_argument("--spp", type=int, default=40)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    import ridechaos as rc
    from ridechaos.studies.maps import parameter_map, parse_axis

    warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
    cfg = rc.default_config().replace({"solver.steps_per_period": args.spp})
    x = parse_axis(f"road.frequency=1:6:{args.side}", "--x")
    y = parse_axis(f"road.amplitude=0.01:0.1:{args.side}", "--y")
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        ds = parameter_map(cfg, x, y, quantities=("regime", "period", "max_abs_x_b"), store=Path(d) / "m.zarr",
                           chunk=args.chunk, periods=args.periods, transient=0)
        seconds = time.perf_counter() - t0
        done = float(ds["done"].values.mean())
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB (Linux)
    print(f"map {args.side} x {args.side} ({args.side**2} points, {args.periods} periods x {args.spp} steps): "
          f"{seconds:.0f} s, peak resident memory {peak:.0f} MiB (after imports {base:.0f} MiB), done {done:.0%}; "
          "target < 2 GB")
    if args.json:
        args.json.write_text(json.dumps({"seconds": seconds, "peak_rss_mib": peak, "import_rss_mib": base,
                                         "points": args.side**2, "done_fraction": done}, indent=2))
    return 0 if done == 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
