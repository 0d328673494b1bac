"""A basin slice against the ensemble of the same size and run length (issue 25's bar: a 512 x 512 slice at
most 1.2x the ensemble).

The slice: the default car at 3.9 Hz (inside the jump's hysteresis), ``--side`` x ``--side`` initial states
(x_b, v_b) in [-0.3, 0.3] m x [-3, 3] m/s, ``--transient`` + ``--record`` periods, end to end
(:func:`ridechaos.analysis.basins.basin_slice`: the runs in SIMD lanes, the transient in one call and the
recorded periods one call each, then the attractors by recurrence, fractions and entropies).  The ensemble: the
same members from the same states for the same periods in one lane-kernel call keeping a stroboscopic sample
every period (:func:`ridechaos.integrate.lanes.run_ensemble`, what ``map`` runs).  Both warm, in one process.

Run: python benchmarks/bench_basins.py [--side 512] [--transient 200] [--record 32] [--json FILE] (the defaults are
those of `ridechaos basins`; 512 x 512 takes about an hour on the 2-core reference machine)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=512)
    ap.add_argument("--transient", type=int, default=200)
    ap.add_argument("--record", type=int, default=32)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()

    import ridechaos as rc
    from ridechaos.analysis.basins import CarProblem, SliceAxis, basin_slice, start_states
    from ridechaos.integrate.lanes import run_ensemble
    from ridechaos.models.halfcar import PASSIVE

    cfg = rc.default_config().replace({"road.frequency": 3.9})
    pr = CarProblem(cfg)
    n = args.side
    ax, ay = SliceAxis("x_b", np.linspace(-0.3, 0.3, n)), SliceAxis("v_b", np.linspace(-3, 3, n))
    periods = args.transient + args.record
    spp = pr.steps_per_period
    h = pr.period / spp

    def ensemble(ax, ay):
        Y0, _ = start_states(pr, ax, ay)
        N = Y0.shape[0]
        P = np.broadcast_to(pr.P[0], (N, pr.P.shape[1]))
        RP = np.broadcast_to(pr.RP[0], (N, pr.RP.shape[1]))
        t = time.perf_counter()
        run_ensemble(PASSIVE.tag, P, pr.rtag, RP, np.full(N, h), periods * spp, every=spp, n_strobe=periods + 1,
                     window=(0.75 * periods * pr.period, periods * pr.period), bound=pr.bound, y0=Y0)
        return time.perf_counter() - t

    small = (SliceAxis("x_b", ax.values[:8]), SliceAxis("v_b", ay.values[:8]))
    ensemble(*small)  # warm
    basin_slice(pr, *small, transient=2, record=16)
    te = ensemble(ax, ay)
    t = time.perf_counter()
    sl = basin_slice(pr, ax, ay, transient=args.transient, record=args.record)
    tb = time.perf_counter() - t
    steps = n * n * periods * spp
    row = {"side": n, "members": n * n, "periods": periods, "ensemble_s": te, "basins_s": tb, "ratio": tb / te,
           "target_ratio_max": 1.2, "ensemble_msteps_per_s": steps / te / 1e6, "kernel": pr.kernel,
           "fractions": sl.fractions()}
    print(f"{n} x {n} members, {periods} periods: ensemble {te:.1f} s ({row['ensemble_msteps_per_s']:.1f} M steps/s), "
          f"basin slice {tb:.1f} s; ratio {row['ratio']:.2f} (target <= 1.2: "
          f"{'met' if row['ratio'] <= 1.2 else 'NOT met'}); {pr.kernel}")
    if args.json:
        args.json.write_text(json.dumps(row, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
