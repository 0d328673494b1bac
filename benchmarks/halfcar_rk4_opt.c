/*
 * The optimised scalar peer of benchmarks/bench_rk4.py: the same half car, sine road and classical RK4 as
 * halfcar_rk4.c, written the way one writes a fast loop by hand when bit-for-bit agreement with another code
 * is not required:
 *
 *   - FMA contraction allowed (built with -O3 -march=native -ffp-contract=fast);
 *   - the road's sin/cos once per distinct time: RK4 evaluates the right-hand side at t, t + h/2 (twice)
 *     and t + h, and t + h is the next step's t, so two sincos per step; the rear road from the front's by
 *     the angle-addition formulas (sin(wt + a), cos(wt + a) from sin wt, cos wt and the constants cos a,
 *     sin a);
 *   - sincos(theta) once per stage (glibc's sincos: one range reduction for both), so 6 sincos per step in
 *     all against the reference loop's 8 sin/cos pairs;
 *   - reciprocals of the masses and inertia precomputed, the stage loops unrolled by the compiler, the
 *     right-hand side inlined.
 *
 * With -DNEAR_SINCOS the pitch's sincos takes ridechaos's scalar technique (src/ridechaos/integrate/vecmath.py,
 * sincos_near): for |theta| < 0.78 fdlibm's sine and cosine kernels inline on theta itself (no reduction, the
 * polynomials in Estrin's scheme), glibc's sincos beyond: the same technique ported back, the bar beyond the
 * issue's peer.
 *
 * Build (the benchmark does this itself):
 *     gcc -O3 -march=native -ffp-contract=fast -shared -fPIC halfcar_rk4_opt.c -o halfcar_rk4_opt.so -lm
 * The parameter vector p has the layout of halfcar_params.h (bench_rk4.py: C_PARAMS).
 */

#define _GNU_SOURCE
#include <math.h>
#include <stdlib.h>

#include "halfcar_params.h"
#include "near_sincos.h"

#define N 8

typedef struct {
    double kf2, kr2, kf1, kr1, cf2, cr2, cf1, cr1, lf, lr, g;
    double kf2c, kr2c, cf2c, cr2c, kf1c, kr1c, nmin, xsf, xsr, zsf, zsr;
    double amp, omega, cosa, sina, amp_omega;
    double inv_mb, inv_j, inv_mf, inv_mr;
} car_t;

typedef struct {
    double zf, zr, dzf, dzr; /* road displacements [m] and rates [m/s], front and rear */
} road_t;

static inline road_t road_at(const car_t *c, double t)
{
    double s, co;
    sincos(c->omega * t, &s, &co);
    road_t r;
    r.zf = c->amp * s;
    r.zr = c->amp * (s * c->cosa + co * c->sina);
    r.dzf = c->amp_omega * co;
    r.dzr = c->amp_omega * (co * c->cosa - s * c->sina);
    return r;
}

static inline void pitch_sincos(double x, double *s, double *c)
{
#ifdef NEAR_SINCOS
    if (fabs(x) < 0.78) {
        near_sincos_kernels(x, s, c);
        return;
    }
#endif
    sincos(x, s, c);
}

/* dy/dt with the actuator forces uf, ur [N] between body and wheels (rhs: uf = ur = 0). */
static inline void rhs_u(const car_t *restrict c, const road_t *restrict r, const double *restrict y, double uf,
                         double ur, double *restrict out)
{
    double sth, cth;
    pitch_sincos(y[1], &sth, &cth);
    const double xf = c->xsf + y[0] - y[2] - c->lf * sth;
    const double xr = c->xsr + y[0] - y[3] + c->lr * sth;
    const double vf = y[4] - y[6] - c->lf * cth * y[5];
    const double vr = y[4] - y[7] + c->lr * cth * y[5];
    const double ff = (c->kf2 + c->kf2c * xf * xf) * xf + (c->cf2 + c->cf2c * vf * vf) * vf;
    const double fr = (c->kr2 + c->kr2c * xr * xr) * xr + (c->cr2 + c->cr2c * vr * vr) * vr;
    const double zetf = c->zsf + y[2] - r->zf;
    const double zetr = c->zsr + y[3] - r->zr;
    double nf = -((c->kf1 + c->kf1c * zetf * zetf) * zetf + c->cf1 * (y[6] - r->dzf));
    double nr = -((c->kr1 + c->kr1c * zetr * zetr) * zetr + c->cr1 * (y[7] - r->dzr));
    nf = nf >= c->nmin ? nf : c->nmin;
    nr = nr >= c->nmin ? nr : c->nmin;
    out[0] = y[4];
    out[1] = y[5];
    out[2] = y[6];
    out[3] = y[7];
    const double af = ff - uf, ar = fr - ur;
    out[4] = -(af + ar) * c->inv_mb - c->g;
    out[5] = (af * c->lf - ar * c->lr) * cth * c->inv_j;
    out[6] = (af + nf) * c->inv_mf - c->g;
    out[7] = (ar + nr) * c->inv_mr - c->g;
}

static inline void rhs(const car_t *restrict c, const road_t *restrict r, const double *restrict y,
                       double *restrict out)
{
    rhs_u(c, r, y, 0.0, 0.0, out);
}

static car_t unpack(const double *p)
{
    car_t c = {p[P_KF2], p[P_KR2], p[P_KF1], p[P_KR1], p[P_CF2], p[P_CR2], p[P_CF1], p[P_CR1], p[P_LF], p[P_LR],
               p[P_G], p[P_KF2C], p[P_KR2C], p[P_CF2C], p[P_CR2C], p[P_KF1C], p[P_KR1C], p[P_NMIN], p[P_XSF],
               p[P_XSR], p[P_ZSF], p[P_ZSR], p[P_AMP], p[P_OMEGA], p[P_COSA], p[P_SINA], p[P_AMP] * p[P_OMEGA],
               1.0 / p[P_MB], 1.0 / p[P_J], 1.0 / p[P_MF], 1.0 / p[P_MR]};
    return c;
}

/* As halfcar_rk4 in halfcar_rk4.c: nsteps steps of h from t0, y in/out, ymax = max |y_m| over the step ends;
 * returns the steps taken (fewer when the state became non-finite). */
long halfcar_rk4_opt(const double *restrict p, double *restrict y, double t0, double h, long nsteps,
                     double *restrict ymax)
{
    const car_t c = unpack(p);
    double k1[N], k2[N], k3[N], k4[N], yt[N];
    const double h2 = 0.5 * h, h6 = h / 6.0, h3 = h / 3.0;
    for (int m = 0; m < N; m++)
        ymax[m] = 0.0;
    road_t r0 = road_at(&c, t0);
    for (long step = 0; step < nsteps; step++) {
        const double t = t0 + (double)step * h;
        const road_t rm = road_at(&c, t + h2);
        const road_t r1 = road_at(&c, t0 + (double)(step + 1) * h);
        rhs(&c, &r0, y, k1);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h2 * k1[m];
        rhs(&c, &rm, yt, k2);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h2 * k2[m];
        rhs(&c, &rm, yt, k3);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h * k3[m];
        rhs(&c, &r1, yt, k4);
        double total = 0.0;
        for (int m = 0; m < N; m++) {
            y[m] += h6 * (k1[m] + k4[m]) + h3 * (k2[m] + k3[m]);
            total += y[m];
            const double a = fabs(y[m]);
            ymax[m] = a > ymax[m] ? a : ymax[m];
        }
        if (!isfinite(total))
            return step + 1;
        r0 = r1;
    }
    return nsteps;
}

/* The W3 ensemble with this loop (bench_ensemble.py): as halfcar_rk4_ensemble in halfcar_rk4.c. */
void halfcar_rk4_opt_ensemble(const double *restrict P, double *restrict Y, const double *restrict H, long nsteps,
                              long n, double *restrict YMAX, long *restrict steps)
{
#pragma omp parallel for schedule(dynamic, 4)
    for (long i = 0; i < n; i++)
        steps[i] = halfcar_rk4_opt(P + i * P_COUNT, Y + i * N, 0.0, H[i], nsteps, YMAX + i * N);
}

/* Pyragas forces u = on K [s(t - tau) - s(t)], s = (x_b, theta, v_b, omega), K (2 x 4) row-major. */
static inline void pyragas_u(const double *restrict K, const double *restrict y, const double *restrict yd,
                             double on, double *uf, double *ur)
{
    const double d0 = yd[0] - y[0], d1 = yd[1] - y[1], d2 = yd[4] - y[4], d3 = yd[5] - y[5];
    *uf = on * (K[0] * d0 + K[1] * d1 + K[2] * d2 + K[3] * d3);
    *ur = on * (K[4] * d0 + K[5] * d1 + K[6] * d2 + K[7] * d3);
}

/*
 * The optimised scalar peer of the controlled ensemble (bench_controlled_ensemble.py): the Pyragas loop of
 * halfcar_rk4.c's halfcar_rk4_pyragas (tau = L h: the delayed state read directly at the grid stages, the
 * cubic Hermite midpoint 0.5 (y_j + y_j+1) + h/8 (f_j - f_j+1) at the mid stages; before t = 0 the history is
 * the initial state) with this file's techniques (FMA, 6 sincos per step, reciprocals).  The control is off
 * for the first n_on steps (the history then holds the uncontrolled motion).  From t = 0; ymax and the return
 * value as halfcar_rk4_opt; ybuf, fbuf: nbuf x 8 (nbuf a power of two >= L + 2).
 */
long halfcar_rk4_opt_pyragas(const double *restrict p, const double *restrict K, double *restrict y, double h,
                             long nsteps, long n_on, long L, double *restrict ybuf, double *restrict fbuf, long nbuf,
                             double *restrict ymax)
{
    const car_t c = unpack(p);
    double k1[N], k2[N], k3[N], k4[N], yt[N], y0[N], ya[N];
    const long mask = nbuf - 1;
    const double h2 = 0.5 * h, h8 = 0.125 * h, h6 = h / 6.0, h3 = h / 3.0;
    double uf, ur;
    for (int m = 0; m < N; m++) {
        y0[m] = y[m];
        ymax[m] = 0.0;
    }
    road_t r0 = road_at(&c, 0.0);
    for (long n = 0; n < nsteps; n++) {
        const double t = (double)n * h;
        const road_t rm = road_at(&c, t + h2);
        const road_t r1 = road_at(&c, (double)(n + 1) * h);
        const double on = n >= n_on ? 1.0 : 0.0;
        const long j = n - L;
        const double *yj = j >= 0 ? ybuf + (j & mask) * N : y0;
        const double *yj1 = j + 1 >= 0 ? ybuf + ((j + 1) & mask) * N : y0;
        pyragas_u(K, y, yj, on, &uf, &ur);
        rhs_u(&c, &r0, y, uf, ur, k1);
        for (int m = 0; m < N; m++) {
            ybuf[(n & mask) * N + m] = y[m];
            fbuf[(n & mask) * N + m] = k1[m];
        }
        if (j >= 0) {
            const double *fj = fbuf + (j & mask) * N, *fj1 = fbuf + ((j + 1) & mask) * N;
            for (int m = 0; m < N; m++)
                ya[m] = 0.5 * (yj[m] + yj1[m]) + h8 * (fj[m] - fj1[m]);
        } else {
            for (int m = 0; m < N; m++)
                ya[m] = y0[m];
        }
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h2 * k1[m];
        pyragas_u(K, yt, ya, on, &uf, &ur);
        rhs_u(&c, &rm, yt, uf, ur, k2);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h2 * k2[m];
        pyragas_u(K, yt, ya, on, &uf, &ur);
        rhs_u(&c, &rm, yt, uf, ur, k3);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h * k3[m];
        pyragas_u(K, yt, yj1, on, &uf, &ur);
        rhs_u(&c, &r1, yt, uf, ur, k4);
        double total = 0.0;
        for (int m = 0; m < N; m++) {
            y[m] += h6 * (k1[m] + k4[m]) + h3 * (k2[m] + k3[m]);
            total += y[m];
            const double a = fabs(y[m]);
            ymax[m] = a > ymax[m] ? a : ymax[m];
        }
        if (!isfinite(total))
            return n + 1;
        r0 = r1;
    }
    return nsteps;
}

/* The controlled ensemble with this loop: member i has parameters P[i], steps H[i] and delay L[i] steps, the
 * gains K shared; each member's ring is its own (allocated here). */
void halfcar_rk4_opt_pyragas_ensemble(const double *restrict P, const double *restrict K, double *restrict Y,
                                      const double *restrict H, long nsteps, long n_on, const long *restrict L,
                                      long nbuf, long n, double *restrict YMAX, long *restrict steps)
{
#pragma omp parallel for schedule(dynamic, 4)
    for (long i = 0; i < n; i++) {
        double *buf = malloc(2 * (size_t)nbuf * N * sizeof(double));
        steps[i] = buf ? halfcar_rk4_opt_pyragas(P + i * P_COUNT, K, Y + i * N, H[i], nsteps, n_on, L[i], buf,
                                                 buf + nbuf * N, nbuf, YMAX + i * N)
                       : -1;
        free(buf);
    }
}
