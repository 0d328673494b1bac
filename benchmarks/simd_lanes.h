/*
 * What the SIMD lane loops of benchmarks/ share (halfcar_rk4_simd.c, the W3 ensemble; halfcar_rk4_simd_pyragas.c,
 * the W3c controlled ensemble): LANES members of a block in SIMD lanes as structure of arrays, the inline sincos
 * with one range reduction for both (src/ridechaos/integrate/vecmath.py's algorithm), the road per lane, the
 * car's derivatives of a lane (CAR_LANE), with -DNEAR_SINCOS the block-wise pitch sincos, and the
 * RK4 step around a right-hand side (stage_arg, rk4_commit) and the block's write-back (store_block).  Each loop is its
 * own translation unit: built in one file, gcc compiled the passive loop 7 % slower (other code generation).
 */

#ifndef SIMD_LANES_H
#define SIMD_LANES_H

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "halfcar_params.h"
#include "near_sincos.h"

#ifndef LANES
#define LANES 8
#endif
#define N 8

typedef struct {
    double s, c;
} sc_t;

static inline sc_t sincos_inline(double x)
{
    const double fn = floor(x * 6.36619772367581382433e-01 + 0.5);
    double r = x - fn * 1.57079632673412561417e+00;
    double t = r, w = fn * 6.07710050630396597660e-11;
    r = t - w;
    w = fn * 2.02226624879595063154e-21 - ((t - r) - w);
    t = r;
    const double w2 = fn * 2.02226624871116645580e-21;
    r = t - w2;
    w = fn * 8.47842766036889956997e-32 - ((t - r) - w2);
    const double y0 = r - w, y1 = (r - y0) - w;
    const double z = y0 * y0, v = z * y0;
    const double ps = 8.33333333332248946124e-03 + z * (-1.98412698298579493134e-04 + z * (2.75573137070700676789e-06
                      + z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)));
    const double s = y0 - ((z * (0.5 * y1 - v * ps) - y1) - v * -1.66666666666666324348e-01);
    const double pc = z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 + z * (2.48015872894767294178e-05
                      + z * (-2.75573143513906633035e-07 + z * (2.08757232129817482790e-09
                      + z * -1.13596475577881948265e-11)))));
    const double hz = 0.5 * z, w1 = 1.0 - hz;
    const double c = w1 + (((1.0 - w1) - hz) + (z * pc - y0 * y1));
    const double q = fn - 4.0 * floor(fn * 0.25);
    sc_t out;
    out.s = q == 0.0 ? s : (q == 1.0 ? c : (q == 2.0 ? -s : -c));
    out.c = q == 0.0 ? c : (q == 1.0 ? -s : (q == 2.0 ? -c : s));
    return out;
}

#ifdef NEAR_SINCOS
static inline sc_t sincos_small(double x) /* |x| < 0.78 only */
{
    sc_t out;
    near_sincos_kernels(x, &out.s, &out.c);
    return out;
}
#endif

typedef struct {
    double kf2[LANES], kr2[LANES], kf1[LANES], kr1[LANES], cf2[LANES], cr2[LANES], cf1[LANES], cr1[LANES];
    double lf[LANES], lr[LANES], g[LANES], kf2c[LANES], kr2c[LANES], cf2c[LANES], cr2c[LANES], kf1c[LANES];
    double kr1c[LANES], nmin[LANES], xsf[LANES], xsr[LANES], zsf[LANES], zsr[LANES], amp[LANES], omega[LANES];
    double cosa[LANES], sina[LANES], ampw[LANES], imb[LANES], ij[LANES], imf[LANES], imr[LANES], h[LANES];
} block_t;

typedef struct {
    double zf[LANES], zr[LANES], dzf[LANES], dzr[LANES];
} road_t;

static inline void road_at(const block_t *restrict b, const double *restrict t, road_t *restrict r)
{
#pragma omp simd
    for (int l = 0; l < LANES; l++) {
        const sc_t sc = sincos_inline(b->omega[l] * t[l]);
        const double s = sc.s, c = sc.c;
        r->zf[l] = b->amp[l] * s;
        r->zr[l] = b->amp[l] * (s * b->cosa[l] + c * b->sina[l]);
        r->dzf[l] = b->ampw[l] * c;
        r->dzr[l] = b->ampw[l] * (c * b->cosa[l] - s * b->sina[l]);
    }
}

/* Lane l's derivatives into k[.][l] for sin, cos of its pitch and the actuator forces uf, ur [N] (between body
 * and wheel, as halfcar_rk4_opt.c's rhs_u; the passive loop passes 0.0, which the compiler folds away).  A macro,
 * expanded in the lane loop: as an inline function the passive loop compiled 7 % slower (other register use). */
#define CAR_LANE(b, r, y, l, sth, cth, uf, ur, k)                                                                  \
    do {                                                                                                           \
        const double xf = b->xsf[l] + y[0][l] - y[2][l] - b->lf[l] * sth;                                          \
        const double xr = b->xsr[l] + y[0][l] - y[3][l] + b->lr[l] * sth;                                          \
        const double vf = y[4][l] - y[6][l] - b->lf[l] * cth * y[5][l];                                            \
        const double vr = y[4][l] - y[7][l] + b->lr[l] * cth * y[5][l];                                            \
        const double ff = (b->kf2[l] + b->kf2c[l] * xf * xf) * xf + (b->cf2[l] + b->cf2c[l] * vf * vf) * vf - (uf); \
        const double fr = (b->kr2[l] + b->kr2c[l] * xr * xr) * xr + (b->cr2[l] + b->cr2c[l] * vr * vr) * vr - (ur); \
        const double zetf = b->zsf[l] + y[2][l] - r->zf[l];                                                        \
        const double zetr = b->zsr[l] + y[3][l] - r->zr[l];                                                        \
        double nf = -((b->kf1[l] + b->kf1c[l] * zetf * zetf) * zetf + b->cf1[l] * (y[6][l] - r->dzf[l]));          \
        double nr = -((b->kr1[l] + b->kr1c[l] * zetr * zetr) * zetr + b->cr1[l] * (y[7][l] - r->dzr[l]));          \
        nf = nf >= b->nmin[l] ? nf : b->nmin[l];                                                                   \
        nr = nr >= b->nmin[l] ? nr : b->nmin[l];                                                                   \
        k[0][l] = y[4][l];                                                                                         \
        k[1][l] = y[5][l];                                                                                         \
        k[2][l] = y[6][l];                                                                                         \
        k[3][l] = y[7][l];                                                                                         \
        k[4][l] = -(ff + fr) * b->imb[l] - b->g[l];                                                                \
        k[5][l] = (ff * b->lf[l] - fr * b->lr[l]) * cth * b->ij[l];                                                \
        k[6][l] = (ff + nf) * b->imf[l] - b->g[l];                                                                 \
        k[7][l] = (fr + nr) * b->imr[l] - b->g[l];                                                                 \
    } while (0)

#ifdef NEAR_SINCOS
/* sin and cos of the block's pitches: one test, then one straight-line vector loop of either form. */
static inline void pitch_block(const double (*restrict y)[LANES], double *restrict st, double *restrict ct)
{
    double big = 0.0;
#pragma omp simd reduction(max : big)
    for (int l = 0; l < LANES; l++)
        big = fmax(big, fabs(y[1][l]));
    if (big < 0.78) {
#pragma omp simd
        for (int l = 0; l < LANES; l++) {
            const sc_t sc = sincos_small(y[1][l]);
            st[l] = sc.s;
            ct[l] = sc.c;
        }
    } else {
#pragma omp simd
        for (int l = 0; l < LANES; l++) {
            const sc_t sc = sincos_inline(y[1][l]);
            st[l] = sc.s;
            ct[l] = sc.c;
        }
    }
}
#endif


static void load_block(const double *P, const double *H, long first, long count, block_t *b)
{
    for (int l = 0; l < LANES; l++) {
        const double *p = P + (first + (l < count ? l : count - 1)) * P_COUNT; /* pad with the last member */
        b->kf2[l] = p[P_KF2]; b->kr2[l] = p[P_KR2]; b->kf1[l] = p[P_KF1]; b->kr1[l] = p[P_KR1];
        b->cf2[l] = p[P_CF2]; b->cr2[l] = p[P_CR2]; b->cf1[l] = p[P_CF1]; b->cr1[l] = p[P_CR1];
        b->lf[l] = p[P_LF]; b->lr[l] = p[P_LR]; b->g[l] = p[P_G];
        b->kf2c[l] = p[P_KF2C]; b->kr2c[l] = p[P_KR2C]; b->cf2c[l] = p[P_CF2C]; b->cr2c[l] = p[P_CR2C];
        b->kf1c[l] = p[P_KF1C]; b->kr1c[l] = p[P_KR1C]; b->nmin[l] = p[P_NMIN];
        b->xsf[l] = p[P_XSF]; b->xsr[l] = p[P_XSR]; b->zsf[l] = p[P_ZSF]; b->zsr[l] = p[P_ZSR];
        b->amp[l] = p[P_AMP]; b->omega[l] = p[P_OMEGA]; b->cosa[l] = p[P_COSA]; b->sina[l] = p[P_SINA];
        b->ampw[l] = p[P_AMP] * p[P_OMEGA];
        b->imb[l] = 1.0 / p[P_MB]; b->ij[l] = 1.0 / p[P_J]; b->imf[l] = 1.0 / p[P_MF]; b->imr[l] = 1.0 / p[P_MR];
        b->h[l] = H[first + (l < count ? l : count - 1)];
    }
}

/* yt = y + (c h) k in every lane: the argument of an RK4 stage */
static inline void stage_arg(const block_t *restrict b, const double (*restrict y)[LANES],
                             const double (*restrict k)[LANES], double c, double (*restrict yt)[LANES])
{
    for (int m = 0; m < N; m++)
#pragma omp simd
        for (int l = 0; l < LANES; l++)
            yt[m][l] = y[m][l] + c * b->h[l] * k[m][l];
}

/* The RK4 update of the live lanes (a frozen lane keeps its state), with max |y| kept in ym; a lane whose new
 * state is not finite is frozen, its steps done[l] = step + 1.  Returns whether a lane is still live. */
static inline int rk4_commit(const block_t *restrict b, double (*restrict y)[LANES], const double (*restrict k1)[LANES],
                             const double (*restrict k2)[LANES], const double (*restrict k3)[LANES],
                             const double (*restrict k4)[LANES], double *restrict live, long *restrict done, long step,
                             double (*restrict ym)[LANES])
{
    double total[LANES];
#pragma omp simd
    for (int l = 0; l < LANES; l++)
        total[l] = 0.0;
    for (int m = 0; m < N; m++)
#pragma omp simd
        for (int l = 0; l < LANES; l++) {
            const double ynew = y[m][l] + (b->h[l] * (1.0 / 6.0)) * (k1[m][l] + k4[m][l])
                                + (b->h[l] * (1.0 / 3.0)) * (k2[m][l] + k3[m][l]);
            y[m][l] = live[l] != 0.0 ? ynew : y[m][l];
            total[l] += ynew;
            const double a = fabs(y[m][l]);
            ym[m][l] = a > ym[m][l] ? a : ym[m][l];
        }
    int any_live = 0;
    for (int l = 0; l < LANES; l++) {
        if (live[l] != 0.0 && !isfinite(total[l])) {
            live[l] = 0.0;
            done[l] = step + 1;
        }
        any_live |= live[l] != 0.0;
    }
    return any_live;
}

/* The block's final states, their max |.| and steps back into the members' rows. */
static inline void store_block(long first, long count, const double (*restrict y)[LANES],
                               const double (*restrict ym)[LANES], const long *restrict done, double *restrict Y,
                               double *restrict YMAX, long *restrict steps)
{
    for (int l = 0; l < count; l++) {
        for (int m = 0; m < N; m++) {
            Y[(first + l) * N + m] = y[m][l];
            YMAX[(first + l) * N + m] = ym[m][l];
        }
        steps[first + l] = done[l];
    }
}

#endif
