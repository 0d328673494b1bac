/*
 * The SIMD limit of benchmarks/bench_controlled_ensemble.py (W3c): halfcar_rk4_opt.c's Pyragas loop (tau = L h,
 * the delayed state read from the ring at the grid stages, the cubic Hermite midpoint at the mid stages) with
 * LANES members in lockstep in SIMD lanes, each block keeping its lanes' ring as structure of arrays, with the
 * techniques of halfcar_rk4_simd.c (simd_lanes.h): every lane loop `#pragma omp simd`, the inline sincos, 6 sincos
 * a step, FMA contraction, reciprocals; -DNEAR_SINCOS as there.
 *
 * Build (the benchmark does this itself):
 *     gcc -O3 -march=native -ffp-contract=fast -fno-trapping-math -fopenmp -shared -fPIC halfcar_rk4_simd_pyragas.c -lm
 */

#include "simd_lanes.h"

/* k = f(y) under Pyragas forces u = on K [s(t - tau) - s(t)], s = (x_b, theta, v_b, omega), K (2 x 4) row-major,
 * the delayed state yd per lane. */
static inline void rhs_pyragas(const block_t *restrict b, const road_t *restrict r,
                               const double (*restrict y)[LANES], const double (*restrict yd)[LANES],
                               const double *restrict K, double on, double (*restrict k)[LANES])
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
        const double d0 = yd[0][l] - y[0][l], d1 = yd[1][l] - y[1][l], d2 = yd[4][l] - y[4][l],
                     d3 = yd[5][l] - y[5][l];
        const double uf = on * (K[0] * d0 + K[1] * d1 + K[2] * d2 + K[3] * d3);
        const double ur = on * (K[4] * d0 + K[5] * d1 + K[6] * d2 + K[7] * d3);
        CAR_LANE(b, r, y, l, sth, cth, uf, ur, k);
    }
}

/* The block's delayed states for the step from step h (lane l at its own delay of L[l] steps): yj = y(t - tau)
 * for the first stage, yj1 = y(t + h - tau) for the last, ya = the cubic Hermite midpoint
 * 0.5 (y_j + y_j+1) + h/8 (f_j - f_j+1) for the two mid stages; the initial state before t = 0 (as
 * halfcar_rk4_opt_pyragas).  Lanes on one delay (the usual tau = T) read one ring row with vector loads, others
 * gather per lane. */
static inline void delayed_block(const block_t *restrict b, const double (*restrict ybuf)[N][LANES],
                                 const double (*restrict fbuf)[N][LANES], const double (*restrict y0)[LANES],
                                 long step, const long *restrict L, int uniform, long mask,
                                 double (*restrict yj)[LANES], double (*restrict yj1)[LANES],
                                 double (*restrict ya)[LANES])
{
    if (uniform) {
        const long j = step - L[0];
        if (j >= 0) {
            const long i0 = j & mask, i1 = (j + 1) & mask;
            for (int m = 0; m < N; m++)
#pragma omp simd
                for (int l = 0; l < LANES; l++) {
                    yj[m][l] = ybuf[i0][m][l];
                    yj1[m][l] = ybuf[i1][m][l];
                    ya[m][l] = 0.5 * (ybuf[i0][m][l] + ybuf[i1][m][l])
                               + (0.125 * b->h[l]) * (fbuf[i0][m][l] - fbuf[i1][m][l]);
                }
        } else {
            const long i1 = (j + 1) & mask;
            for (int m = 0; m < N; m++)
#pragma omp simd
                for (int l = 0; l < LANES; l++) {
                    yj[m][l] = y0[m][l];
                    yj1[m][l] = j + 1 >= 0 ? ybuf[i1][m][l] : y0[m][l];
                    ya[m][l] = y0[m][l];
                }
        }
        return;
    }
    for (int l = 0; l < LANES; l++) {
        const long j = step - L[l], i0 = j & mask, i1 = (j + 1) & mask;
        for (int m = 0; m < N; m++) {
            yj[m][l] = j >= 0 ? ybuf[i0][m][l] : y0[m][l];
            yj1[m][l] = j + 1 >= 0 ? ybuf[i1][m][l] : y0[m][l];
            ya[m][l] = j >= 0 ? 0.5 * (ybuf[i0][m][l] + ybuf[i1][m][l])
                                    + (0.125 * b->h[l]) * (fbuf[i0][m][l] - fbuf[i1][m][l])
                              : y0[m][l];
        }
    }
}

/* The SIMD limit of bench_controlled_ensemble.py (W3c): halfcar_rk4_opt_pyragas_ensemble's controlled ensemble
 * (member i: parameters P[i], step H[i], delay L[i] steps, tau = L h; the gains K shared; control off for the
 * first n_on steps; from t = 0, the history before it the initial state) with LANES members in lockstep in SIMD
 * lanes, each block keeping its lanes' ring of step-start states and derivatives (nbuf rows, a power of two
 * >= max L + 2).  Y, YMAX and steps as halfcar_rk4_simd_ensemble (a lane whose state became non-finite is
 * frozen); steps[i] = -1 where the ring could not be allocated. */
void halfcar_rk4_simd_pyragas_ensemble(const double *restrict P, const double *restrict K, double *restrict Y,
                                       const double *restrict H, long nsteps, long n_on, const long *restrict Ld,
                                       long nbuf, long n, double *restrict YMAX, long *restrict steps)
{
    const long nblocks = (n + LANES - 1) / LANES;
    const long mask = nbuf - 1;
#pragma omp parallel for schedule(dynamic, 1)
    for (long blk = 0; blk < nblocks; blk++) {
        const long first = blk * LANES, count = n - first < LANES ? n - first : LANES;
        block_t b;
        road_t r0, rm, r1;
        double y[N][LANES], y0[N][LANES], yt[N][LANES], k1[N][LANES], k2[N][LANES], k3[N][LANES], k4[N][LANES];
        double ym[N][LANES], yj[N][LANES], yj1[N][LANES], ya[N][LANES];
        double t[LANES], live[LANES];
        long done[LANES], L[LANES];
        double (*ybuf)[N][LANES] = malloc(2 * (size_t)nbuf * sizeof *ybuf);
        if (!ybuf) {
            for (long l = 0; l < count; l++)
                steps[first + l] = -1;
            continue;
        }
        double (*fbuf)[N][LANES] = ybuf + nbuf;
        load_block(P, H, first, count, &b);
        int uniform = 1;
        for (int l = 0; l < LANES; l++) {
            L[l] = Ld[first + (l < count ? l : count - 1)];
            uniform &= L[l] == L[0];
        }
        /* one delay of two steps or more: every row the step reads is stored before it, so one read does */
        const int direct = uniform && L[0] > 1;
        for (int m = 0; m < N; m++)
            for (int l = 0; l < LANES; l++) {
                y[m][l] = y0[m][l] = Y[(first + (l < count ? l : count - 1)) * N + m];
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
            const double on = step >= n_on ? 1.0 : 0.0;
#pragma omp simd
            for (int l = 0; l < LANES; l++) {
                tm[l] = (double)step * b.h[l] + 0.5 * b.h[l];
                t1[l] = (double)(step + 1) * b.h[l];
            }
            road_at(&b, tm, &rm);
            road_at(&b, t1, &r1);
            delayed_block(&b, (const double(*)[N][LANES])ybuf, (const double(*)[N][LANES])fbuf,
                          (const double(*)[LANES])y0, step, L, direct, mask, yj, yj1, ya);
            rhs_pyragas(&b, &r0, (const double(*)[LANES])y, (const double(*)[LANES])yj, K, on, k1);
            const long row = step & mask;
            for (int m = 0; m < N; m++)
#pragma omp simd
                for (int l = 0; l < LANES; l++) {
                    ybuf[row][m][l] = y[m][l];
                    fbuf[row][m][l] = k1[m][l];
                }
            if (!direct)  /* yj was in the ring; yj1 and ya may read the row just stored (a delay of one step) */
                delayed_block(&b, (const double(*)[N][LANES])ybuf, (const double(*)[N][LANES])fbuf,
                              (const double(*)[LANES])y0, step, L, 0, mask, yj, yj1, ya);
            stage_arg(&b, (const double(*)[LANES])y, (const double(*)[LANES])k1, 0.5, yt);
            rhs_pyragas(&b, &rm, (const double(*)[LANES])yt, (const double(*)[LANES])ya, K, on, k2);
            stage_arg(&b, (const double(*)[LANES])y, (const double(*)[LANES])k2, 0.5, yt);
            rhs_pyragas(&b, &rm, (const double(*)[LANES])yt, (const double(*)[LANES])ya, K, on, k3);
            stage_arg(&b, (const double(*)[LANES])y, (const double(*)[LANES])k3, 1.0, yt);
            rhs_pyragas(&b, &r1, (const double(*)[LANES])yt, (const double(*)[LANES])yj1, K, on, k4);
            if (!rk4_commit(&b, y, (const double(*)[LANES])k1, (const double(*)[LANES])k2,
                            (const double(*)[LANES])k3, (const double(*)[LANES])k4, live, done, step, ym))
                break;
            memcpy(&r0, &r1, sizeof r0);
        }
        store_block(first, count, (const double(*)[LANES])y, (const double(*)[LANES])ym, done, Y, YMAX, steps);
        free(ybuf);
    }
}
