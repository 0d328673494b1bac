/*
 * The SIMD limit of benchmarks/bench_ensemble.py: the W3 ensemble (the half car of halfcar_rk4.c, classical
 * RK4, each member its own parameters and step) with LANES members stepping in lockstep in SIMD lanes,
 * structure of arrays, blocks of lanes shared among threads by OpenMP.
 *
 *   - every lane loop is `#pragma omp simd` over straight-line code;
 *   - sin and cos come from an inline sincos with one range reduction for both (the algorithm of
 *     src/ridechaos/integrate/vecmath.py: fdlibm's Cody-Waite reduction against a 151-bit pi/2 and its
 *     kernels, within 1 ulp for |x| <= 2^20 pi/2, which every argument here is), so the loop has no call;
 *   - the road's sincos once per distinct time (two per step) and the rear road by angle addition,
 *     sincos(theta) once per stage: 6 per step as halfcar_rk4_opt.c; FMA contraction on, reciprocals
 *     precomputed;
 *   - a lane whose state became non-finite is frozen (its state kept, its step count recorded) while the
 *     block goes on.
 *
 * With -DNEAR_SINCOS the pitch's sincos takes ridechaos's lane technique (src/ridechaos/integrate/vecmath.py,
 * sincos_rows): a block whose pitches are all below 0.78 rad in magnitude gets fdlibm's kernels on theta
 * itself (no reduction, the polynomials in Estrin's scheme), any other block the reduced form; one test per
 * block, one straight-line vector loop per case: the same technique ported back, the limit beyond the first.
 *
 * Build (the benchmark does this itself):
 *     gcc -O3 -march=native -ffp-contract=fast -fno-trapping-math -fopenmp -shared -fPIC halfcar_rk4_simd.c ... -lm
 * (-fno-trapping-math: without it gcc does not vectorise floor(); NaN and inf keep their IEEE meaning).
 * The parameter vector of each member has the layout of halfcar_params.h (bench_rk4.py: C_PARAMS).
 */


#include "simd_lanes.h"

/* k = f(y) per lane; y and k are [N][LANES] */
static inline void rhs(const block_t *restrict b, const road_t *restrict r, const double (*restrict y)[LANES],
                       double (*restrict k)[LANES])
{
#ifdef NEAR_SINCOS
    double st[LANES], ct[LANES];
    pitch_block(y, st, ct);
#endif
#pragma omp simd
    for (int l = 0; l < LANES; l++) {
#ifdef NEAR_SINCOS
        const double sth = st[l], cth = ct[l];
#else
        const sc_t sc = sincos_inline(y[1][l]);
        const double sth = sc.s, cth = sc.c;
#endif
        CAR_LANE(b, r, y, l, sth, cth, 0.0, 0.0, k);
    }
}

/* As halfcar_rk4_ensemble in halfcar_rk4.c: n members, parameters P + i P_COUNT, state Y + 8 i (in: start,
 * out: final), step H[i], nsteps steps from t = 0; YMAX + 8 i the max |y_m| over the step ends; steps[i] the
 * steps taken (fewer when the member's state became non-finite: that lane is frozen). */
void halfcar_rk4_simd_ensemble(const double *restrict P, double *restrict Y, const double *restrict H, long nsteps,
                               long n, double *restrict YMAX, long *restrict steps)
{
    const long nblocks = (n + LANES - 1) / LANES;
#pragma omp parallel for schedule(dynamic, 1)
    for (long blk = 0; blk < nblocks; blk++) {
        const long first = blk * LANES, count = n - first < LANES ? n - first : LANES;
        block_t b;
        road_t r0, rm, r1;
        double y[N][LANES], yt[N][LANES], k1[N][LANES], k2[N][LANES], k3[N][LANES], k4[N][LANES], ym[N][LANES];
        double t[LANES], live[LANES];
        long done[LANES];
        load_block(P, H, first, count, &b);
        for (int m = 0; m < N; m++)
            for (int l = 0; l < LANES; l++) {
                y[m][l] = Y[(first + (l < count ? l : count - 1)) * N + m];
                ym[m][l] = 0.0;
            }
        for (int l = 0; l < LANES; l++) {
            t[l] = 0.0;
            live[l] = 1.0;
            done[l] = nsteps;
        }
        road_at(&b, t, &r0);
        for (long step = 0; step < nsteps; step++) {
            double tm[LANES], t1[LANES];
#pragma omp simd
            for (int l = 0; l < LANES; l++) {
                tm[l] = (double)step * b.h[l] + 0.5 * b.h[l];
                t1[l] = (double)(step + 1) * b.h[l];
            }
            road_at(&b, tm, &rm);
            road_at(&b, t1, &r1);
            rhs(&b, &r0, (const double(*)[LANES])y, k1);
            stage_arg(&b, (const double(*)[LANES])y, (const double(*)[LANES])k1, 0.5, yt);
            rhs(&b, &rm, (const double(*)[LANES])yt, k2);
            stage_arg(&b, (const double(*)[LANES])y, (const double(*)[LANES])k2, 0.5, yt);
            rhs(&b, &rm, (const double(*)[LANES])yt, k3);
            stage_arg(&b, (const double(*)[LANES])y, (const double(*)[LANES])k3, 1.0, yt);
            rhs(&b, &r1, (const double(*)[LANES])yt, k4);
            if (!rk4_commit(&b, y, (const double(*)[LANES])k1, (const double(*)[LANES])k2,
                            (const double(*)[LANES])k3, (const double(*)[LANES])k4, live, done, step, ym))
                break;
            memcpy(&r0, &r1, sizeof r0);
        }
        store_block(first, count, (const double(*)[LANES])y, (const double(*)[LANES])ym, done, Y, YMAX, steps);
    }
}
