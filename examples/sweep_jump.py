"""Up/down forcing-frequency sweep: where the response jumps (the paper's Figure 2).

The car is swept up and then down in frequency, each value starting from the previous value's final
state, so the two branches differ where two attractors coexist (hysteresis).  Prints the intervals and
writes the figure and the data.

Run: python examples/sweep_jump.py [--fmin 3] [--fmax 5] [--num 41] [--out sweep]
"""

import argparse

import ridechaos as rc
from ridechaos.analysis.sweep import sweep
from ridechaos.plots import plot_sweep

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--fmin", type=float, default=3.0)
ap.add_argument("--fmax", type=float, default=5.0)
ap.add_argument("--num", type=int, default=41)
ap.add_argument("--out", default="sweep")
args = ap.parse_args()

cfg = rc.default_config().replace({"sweep.fmin": args.fmin, "sweep.fmax": args.fmax, "sweep.num": args.num})
result = sweep(cfg)
for j in result.jumps:
    print(f"hysteresis between {j.f_low:.3f} and {j.f_high:.3f} Hz")
if not result.jumps:
    print("no hysteresis interval")
result.to_dataset().to_netcdf(f"{args.out}.nc")
plot_sweep(result, f"{args.out}.png")
print(f"wrote {args.out}.nc and {args.out}.png")
