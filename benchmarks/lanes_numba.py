"""A measurement for issue 24's lane kernel: can numba put ensemble members in SIMD lanes on this machine?

The W3 ensemble of bench_ensemble.py (1024 members, 100 periods x 400 RK4 steps) integrated by a hand-written
numba loop with LANES members per block in structure-of-arrays layout, the inline sincos of
ridechaos.integrate.vecmath (no libm call in the lane loops), the road's sincos twice per step and
sincos(theta) once per stage, reciprocals of the masses precomputed, blocks shared among threads by prange; compared in one run with the SIMD C lane
loop (halfcar_rk4_simd.c) and the optimised scalar C loop with OpenMP.  It is a probe of the technique for
several lane counts, not the package's kernel: the half car is written out here, not taken from the plug-in
system.

Run: python benchmarks/lanes_numba.py [--lanes 4 8 16 32] [--repeats 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

PERIODS = 100


def make_kernel(L: int):
    from ridechaos.integrate.vecmath import sincos_reduced

    # parameter rows of the C layout (bench_rk4.C_PARAMS)
    (MB, J, MF, MR, KF2, KR2, KF1, KR1, CF2, CR2, CF1, CR1, LF, LR, G, KF2C, KR2C, CF2C, CR2C, KF1C, KR1C, NMIN,
     XSF, XSR, ZSF, ZSR, AMP, OMEGA, COSA, SINA) = range(30)

    @numba.njit(inline="always", fastmath={"contract"})
    def road(Q, t, zf, zr, dzf, dzr):
        for l in range(L):
            s, c = sincos_reduced(Q[OMEGA, l] * t[l])
            zf[l] = Q[AMP, l] * s
            zr[l] = Q[AMP, l] * (s * Q[COSA, l] + c * Q[SINA, l])
            dzf[l] = Q[AMP, l] * Q[OMEGA, l] * c
            dzr[l] = Q[AMP, l] * Q[OMEGA, l] * (c * Q[COSA, l] - s * Q[SINA, l])

    @numba.njit(inline="always", fastmath={"contract"})
    def rhs(Q, R, y, k):
        for l in range(L):
            sth, cth = sincos_reduced(y[1, l])
            xf = Q[XSF, l] + y[0, l] - y[2, l] - Q[LF, l] * sth
            xr = Q[XSR, l] + y[0, l] - y[3, l] + Q[LR, l] * sth
            vf = y[4, l] - y[6, l] - Q[LF, l] * cth * y[5, l]
            vr = y[4, l] - y[7, l] + Q[LR, l] * cth * y[5, l]
            ff = (Q[KF2, l] + Q[KF2C, l] * xf * xf) * xf + (Q[CF2, l] + Q[CF2C, l] * vf * vf) * vf
            fr = (Q[KR2, l] + Q[KR2C, l] * xr * xr) * xr + (Q[CR2, l] + Q[CR2C, l] * vr * vr) * vr
            zetf = Q[ZSF, l] + y[2, l] - R[0, l]
            zetr = Q[ZSR, l] + y[3, l] - R[1, l]
            nf = -((Q[KF1, l] + Q[KF1C, l] * zetf * zetf) * zetf + Q[CF1, l] * (y[6, l] - R[2, l]))
            nr = -((Q[KR1, l] + Q[KR1C, l] * zetr * zetr) * zetr + Q[CR1, l] * (y[7, l] - R[3, l]))
            nf = nf if nf >= Q[NMIN, l] else Q[NMIN, l]
            nr = nr if nr >= Q[NMIN, l] else Q[NMIN, l]
            k[0, l] = y[4, l]
            k[1, l] = y[5, l]
            k[2, l] = y[6, l]
            k[3, l] = y[7, l]
            k[4, l] = -(ff + fr) * Q[MB, l] - Q[G, l]  # rows MB, J, MF, MR hold the reciprocals
            k[5, l] = (ff * Q[LF, l] - fr * Q[LR, l]) * cth * Q[J, l]
            k[6, l] = (ff + nf) * Q[MF, l] - Q[G, l]
            k[7, l] = (fr + nr) * Q[MR, l] - Q[G, l]

    @numba.njit(parallel=True, fastmath={"contract"})
    def run(P, Y, H, nsteps):
        n = P.shape[0]
        nb = (n + L - 1) // L
        for b in numba.prange(nb):
            Q = np.empty((30, L))
            h, h6, h3 = np.empty(L), np.empty(L), np.empty(L)
            y = np.zeros((8, L))
            yt = np.empty((8, L))
            k1, k2, k3, k4 = np.empty((8, L)), np.empty((8, L)), np.empty((8, L)), np.empty((8, L))
            R0, Rm, R1 = np.empty((4, L)), np.empty((4, L)), np.empty((4, L))
            tm, t1 = np.empty(L), np.empty(L)
            for l in range(L):
                i = min(b * L + l, n - 1)
                for j in range(30):
                    Q[j, l] = P[i, j]
                for j in (MB, J, MF, MR):  # reciprocals: a division costs several multiplications
                    Q[j, l] = 1.0 / P[i, j]
                h[l] = H[i]
                h6[l] = H[i] / 6.0
                h3[l] = H[i] / 3.0
                tm[l] = 0.0
            road(Q, tm, R0[0], R0[1], R0[2], R0[3])
            for step in range(nsteps):
                for l in range(L):
                    tm[l] = step * h[l] + 0.5 * h[l]
                    t1[l] = (step + 1) * h[l]
                road(Q, tm, Rm[0], Rm[1], Rm[2], Rm[3])
                road(Q, t1, R1[0], R1[1], R1[2], R1[3])
                rhs(Q, R0, y, k1)
                for m in range(8):
                    for l in range(L):
                        yt[m, l] = y[m, l] + 0.5 * h[l] * k1[m, l]
                rhs(Q, Rm, yt, k2)
                for m in range(8):
                    for l in range(L):
                        yt[m, l] = y[m, l] + 0.5 * h[l] * k2[m, l]
                rhs(Q, Rm, yt, k3)
                for m in range(8):
                    for l in range(L):
                        yt[m, l] = y[m, l] + h[l] * k3[m, l]
                rhs(Q, R1, yt, k4)
                for m in range(8):
                    for l in range(L):
                        y[m, l] += h6[l] * (k1[m, l] + k4[m, l]) + h3[l] * (k2[m, l] + k3[m, l])
                R0[:, :] = R1
            for l in range(L):
                i = b * L + l
                if i < n:
                    for m in range(8):
                        Y[i, m] = y[m, l]

    return run


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lanes", type=int, nargs="+", default=[4, 8, 16, 32])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import bench_ensemble
    import bench_rk4
    import ridechaos as rc
    from ridechaos.analysis.ensemble import grid_updates

    cfg = rc.default_config()
    spp = cfg.solver.steps_per_period
    ups = grid_updates({"road.frequency": np.linspace(1, 6, 32), "road.amplitude": np.linspace(0.01, 0.1, 32)})
    N, nsteps = len(ups), PERIODS * spp
    P = np.ascontiguousarray(np.stack([bench_rk4.pack_c_parameters(cfg.replace(u)) for u in ups]))
    H = np.array([1.0 / u["road.frequency"] / spp for u in ups])
    cands = {}
    for L in args.lanes:
        k = make_kernel(L)
        k(P[:L], np.zeros((L, 8)), H[:L], 2)  # compile
        cands[f"numba lanes L={L}"] = (lambda k: lambda Y: k(P, Y, H, nsteps))(k)
    YM, ST = np.zeros((N, 8)), np.zeros(N, dtype=np.int64)  # kept alive: ctypes takes their addresses
    for name, dll in (("optimised C, OpenMP", bench_ensemble.compile_c_ensemble(True, optimised=True)),
                      ("SIMD C lanes, OpenMP", bench_ensemble.compile_c_simd())):
        cands[name] = (lambda d: lambda Y: d.halfcar_rk4_ensemble(P.ctypes.data, Y.ctypes.data, H.ctypes.data,
                                                                 nsteps, N, YM.ctypes.data, ST.ctypes.data))(dll)
    times, finals = {k: [] for k in cands}, {}
    for _ in range(args.repeats):
        for name, f in cands.items():
            Y = np.zeros((N, 8))
            t0 = time.perf_counter()
            f(Y)
            times[name].append(time.perf_counter() - t0)
            finals[name] = Y
    ref = finals["SIMD C lanes, OpenMP"]
    scale = np.maximum(np.nanmax(np.abs(ref), axis=0), 1e-300)
    opt = min(times["optimised C, OpenMP"])
    print(f"W3: {N} members x {nsteps} RK4 steps, {numba.get_num_threads()} threads; best of {args.repeats}")
    print(f"  {'candidate':<22} {'best s':>8} {'M steps/s':>10} {'vs opt. C':>10} {'members within 1e-7 of SIMD C':>30}")
    for name, ts in times.items():
        b = min(ts)
        within = np.mean(np.max(np.abs(finals[name] - ref) / scale, axis=1) <= 1e-7)
        print(f"  {name:<22} {b:8.3f} {N * nsteps / b / 1e6:10.2f} {opt / b:9.2f}x {within:29.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
