"""A map of the largest Lyapunov exponent and the regime over road frequency and amplitude.

Every chunk of the grid is one batched compiled ensemble on all cores, written as one region of a Zarr
store; rerunning with the same store resumes an interrupted map.  The same as
``ridechaos map --x road.frequency=... --y road.amplitude=... --quantity lle,regime``.

Run: python examples/lyapunov_map.py [--nx 12] [--ny 6] [--periods 100] [--transient 200] [--store lle_map.zarr]
"""

import argparse
import warnings

import numpy as np

import ridechaos as rc
from ridechaos.analysis.classify import LABELS
from ridechaos.studies.maps import parameter_map, parse_axis
from ridechaos.plots import plot_map

warnings.filterwarnings("ignore", message=".*Consolidated metadata.*")
ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--nx", type=int, default=12)
ap.add_argument("--ny", type=int, default=6)
ap.add_argument("--periods", type=int, default=100)
ap.add_argument("--transient", type=int, default=200)
ap.add_argument("--store", default="lle_map.zarr")
args = ap.parse_args()

x = parse_axis(f"road.frequency=3:5:{args.nx}", "--x")
y = parse_axis(f"road.amplitude=0.04:0.1:{args.ny}", "--y")
ds = parameter_map(rc.default_config(), x, y, quantities=("lle", "regime"), store=args.store, chunk=8,
                   periods=args.periods, transient=args.transient)
lle = ds["lle"].values
print(f"largest exponent over the map: {np.nanmax(lle):+.3f} 1/s")
codes, counts = np.unique(ds["regime"].values, return_counts=True)
print("regimes:", ", ".join(f"{LABELS[c]} {n}" for c, n in zip(codes, counts)))
plot_map(ds, args.store.replace(".zarr", ".png"))
