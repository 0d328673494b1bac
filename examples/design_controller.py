"""Design a Pyragas delayed-feedback controller from Floquet multipliers, then check it in simulation.

1. Find the unstable period-1 orbit (UPO) at the chaotic frequency.
2. Map the largest |Floquet multiplier| of the delay loop on that orbit over the two body-velocity gains;
   the gains where it is below 1 stabilise the orbit (the controlled orbit is the UPO itself: the
   control is non-invasive).
3. Run the closed loop with the most stable gains: chaos, switch-on, and the metrics.

Run: python examples/design_controller.py [--n 4]
"""

import argparse

import numpy as np

import ridechaos as rc
from ridechaos.analysis.orbits import find_periodic_orbit
from ridechaos.control.closedloop import simulate_controlled
from ridechaos.control.floquet import pyragas_gain_map

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--n", type=int, default=4, help="gains per axis")
args = ap.parse_args()

cfg = rc.default_config().replace({"road.frequency": 4.2})
guess = simulate_controlled(cfg, "pyragas", metrics=False).strobe_y[-1, :8]
upo = find_periodic_orbit(cfg, guess=guess)
print(f"UPO: max |multiplier| {np.max(np.abs(upo.multipliers)):.3f} (unstable > 1)")
kh = np.linspace(1000.0, 6000.0, args.n)
kp = np.linspace(500.0, 3000.0, args.n)
m = pyragas_gain_map(cfg, upo.x0, kh, kp)
i, j = np.unravel_index(np.nanargmin(m), m.shape)
print(f"most stable gains: kv_heave {kh[i]:.0f} N s/m, kv_pitch {kp[j]:.0f} N m s/rad, max |mu| {m[i, j]:.3f}")
best = cfg.replace({"control.pyragas_kv_heave": float(kh[i]), "control.pyragas_kv_pitch": float(kp[j])})
run = simulate_controlled(best, "pyragas")
mt = run.metrics
print(f"chaos removed: {mt['chaos_removed']}; settling {mt['settling_time_s']:.2f} s; "
      f"force RMS {mt['force_rms_n']['front']:.1f} / {mt['force_rms_n']['rear']:.1f} N")
