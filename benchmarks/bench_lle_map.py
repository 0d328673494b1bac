"""An exponent map at the map command's defaults: (frequency, amplitude) grid, 200 transient periods, 200
periods kept, the largest exponent over 200 more by the twin pairs (``ridechaos map --quantity regime,lle``),
in process on all cores; the SIMD lanes (the default kernel) against the scalar reference kernel in the same
run.

Issue 24's bar is a 200 x 100 map in <= 20 s on 2 cores.  The full grid takes minutes on this machine, so by
default a ``--nx`` x ``--ny`` subgrid of the same ranges is run and the full map's time is extrapolated from the
time per point (the map's cost is linear in its points: one ensemble per chunk); ``--nx 200 --ny 100``
measures the map itself.  The time is end to end (``parameter_map``: packing, ensembles, classification,
Zarr writes).

Run: python benchmarks/bench_lle_map.py [--nx 20] [--ny 10] [--json FILE] [--no-exact]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

FULL = (200, 100)


def run_map(cfg, nx: int, ny: int, folder: Path, tag: str) -> tuple[float, object]:
    from ridechaos.studies.maps import parameter_map, parse_axis

    x = parse_axis(f"road.frequency=1:6:{nx}", "--x")
    y = parse_axis(f"road.amplitude=0.01:0.1:{ny}", "--y")
    store = folder / f"{tag}.zarr"
    t0 = time.perf_counter()
    ds = parameter_map(cfg, x, y, quantities=("regime", "lle"), store=store, periods=200, transient=200)
    return time.perf_counter() - t0, ds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=20)
    ap.add_argument("--ny", type=int, default=10)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--no-exact", action="store_true", help="skip the scalar reference kernel")
    args = ap.parse_args()
    import numba
    import numpy as np

    import ridechaos as rc

    cfg = rc.default_config()
    folder = Path(tempfile.mkdtemp())
    try:
        rows = {}
        kernels = [("lanes", cfg.replace({"solver.ensemble": "lanes"}))]
        if not args.no_exact:
            kernels.append(("exact", cfg.replace({"solver.ensemble": "exact"})))
        for name, c in kernels:  # compile / load each kernel's code outside the timed maps
            run_map(c, 2, 2, folder, f"warm_{name}")
        results = {}
        for name, c in kernels:
            dt, ds = run_map(c, args.nx, args.ny, folder, name)
            points = args.nx * args.ny
            full = dt / points * FULL[0] * FULL[1]
            rows[name] = {"seconds": dt, "points": points, "s_per_point": dt / points, "full_map_s": full,
                          "kernel": ds.attrs.get("ensemble_kernel")}
            results[name] = ds
        if "exact" in results:
            a, b = results["lanes"], results["exact"]
            rows["regime_agreement"] = float(np.mean(a["regime"].values == b["regime"].values))
        print(f"exponent map, defaults (200 + 200 periods, exponent over 200), {args.nx} x {args.ny} points, "
              f"{numba.get_num_threads()} threads, {time.strftime('%Y-%m-%dT%H:%M:%S%z')}")
        for name in (k for k, _ in kernels):
            r = rows[name]
            print(f"  {name:<6} {r['seconds']:8.2f} s  {1e3 * r['s_per_point']:8.2f} ms/point  "
                  f"200 x 100 map: {r['full_map_s']:7.1f} s{' (measured)' if (args.nx, args.ny) == FULL else ' (extrapolated)'}"
                  f"  [{r['kernel']}]")
        if "regime_agreement" in rows:
            print(f"  regime labels equal on {rows['regime_agreement']:.1%} of the points")
        print("  bar (issue 24): a 200 x 100 exponent map <= 20 s on 2 cores")
        if args.json:
            args.json.write_text(json.dumps(rows, indent=2))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
