"""Your own vehicle on your own road profile.

The vehicle is a configuration (every key of ``ridechaos config``, SI units); the road here is a CSV of
measured heights at the wheels (columns ``time_s, front_m``; the rear follows after the wheelbase delay
``road.table_delay``).  The same from the command line:
``ridechaos simulate --config van.toml --set road.kind=table --set road.table_file=road.csv``.

Run: python examples/own_road_and_vehicle.py [--out own]
"""

import argparse

import numpy as np

import ridechaos as rc

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", default="own")
args = ap.parse_args()

# a road: a 4 cm pothole at 2 s on a gently undulating surface, sampled at 1 kHz over 8 s
t = np.arange(0.0, 8.0, 1e-3)
z = 0.01 * np.sin(2 * np.pi * 1.3 * t) - 0.04 * np.exp(-(((t - 2.0) / 0.05) ** 2))
np.savetxt(f"{args.out}_road.csv", np.column_stack([t, z]), delimiter=",", header="time_s,front_m", comments="")

# a heavier vehicle with softer rear springs
van = rc.default_config().replace({
    "vehicle.mb": 1800.0, "vehicle.J": 1100.0, "vehicle.kr2": 24000.0,
    "road.kind": "table", "road.table_file": f"{args.out}_road.csv", "road.table_delay": 2.8 / 15.0,
    "solver.method": "dopri5",
})
print("natural frequencies [Hz]:", ", ".join(f"{f:.3f}" for f in rc.modes(van).natural_frequencies_hz))
run = rc.simulate(van, duration=7.5)
print(f"{run.message}; max |x_b| {run.max_abs['x_b']:.4f} m, max |theta| {run.max_abs['theta']:.4f} rad")
run.to_dataset().to_netcdf(f"{args.out}.nc")
print(f"wrote {args.out}.nc")
