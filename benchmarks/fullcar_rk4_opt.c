/*
 * The optimised scalar peer of the full-car ensemble (bench_fullcar_ensemble.py): the passive 7-DOF full car of
 * src/ridechaos/models/fullcar.py (the half car's laws at four corners, each half an axle; body heave, pitch,
 * roll; the right track the left one shifted by `shift` seconds) on the sine road, classical RK4, written as
 * one writes a fast loop by hand, with halfcar_rk4_opt.c's techniques:
 *
 *   - FMA contraction allowed (-O3 -march=native -ffp-contract=fast);
 *   - the road's sincos once per distinct time (2 per step), the rear road and the whole right track from it by
 *     angle addition (the constants cos/sin of the rear phase and of omega * shift precomputed);
 *   - sincos of pitch and of roll once per stage (glibc's sincos), 10 sincos per step in all;
 *   - reciprocals of the masses and inertias precomputed, the right-hand side inlined.
 *
 * No bump stops (the benchmark's configuration has them off).  The parameter vector: halfcar_params.h's layout,
 * then FC_BF, FC_BR (half tracks [m]), FC_IX (roll inertia [kg m^2]), FC_SHIFT (right-track shift [s]).
 *
 * Build (the benchmark does this itself):
 *     gcc -O3 -march=native -ffp-contract=fast -fopenmp -shared -fPIC fullcar_rk4_opt.c -o fullcar_rk4_opt.so -lm
 */

#define _GNU_SOURCE
#include <math.h>

#include "halfcar_params.h"

enum { FC_BF = P_COUNT, FC_BR, FC_IX, FC_SHIFT, FC_COUNT };

#define N 14

typedef struct {
    double kf2, kr2, kf1, kr1, cf2, cr2, cf1, cr1, lf, lr, g;
    double kf2c, kr2c, cf2c, cr2c, kf1c, kr1c, nmin, xsf, xsr, zsf, zsr;
    double amp, omega, cosa, sina, amp_omega, cosd, sind, bf, br;
    double inv_mb, inv_j, inv_ix, inv_mwf, inv_mwr;
} car_t;

typedef struct {
    double z[4], dz[4]; /* under each corner: fl, fr, rl, rr [m, m/s] */
} road_t;

static inline void track(const car_t *c, double s, double co, double *z, double *dz, int off)
{
    z[off] = c->amp * s; /* front */
    dz[off] = c->amp_omega * co;
    z[off + 2] = c->amp * (s * c->cosa + co * c->sina); /* rear */
    dz[off + 2] = c->amp_omega * (co * c->cosa - s * c->sina);
}

static inline road_t road_at(const car_t *c, double t)
{
    double s, co;
    sincos(c->omega * t, &s, &co);
    road_t r;
    track(c, s, co, r.z, r.dz, 0);
    /* the right track at t - shift: sin(wt - wd), cos(wt - wd) by angle addition */
    track(c, s * c->cosd - co * c->sind, co * c->cosd + s * c->sind, r.z, r.dz, 1);
    return r;
}

static inline double corner(const car_t *restrict c, const double *restrict y, int w, double arm, double sb,
                            double k, double k3, double cc, double c3, double kt, double kt3, double ct, double xs,
                            double zs, double zr, double dzr, double sth, double cth, double sph, double cph,
                            double *restrict n)
{
    const double x = xs + y[0] - y[w] - arm * sth + sb * sph;
    const double v = y[7] - y[w + 7] - arm * cth * y[8] + sb * cph * y[9];
    const double zeta = zs + y[w] - zr;
    const double nn = -0.5 * ((kt + kt3 * zeta * zeta) * zeta + ct * (y[w + 7] - dzr));
    *n = nn >= c->nmin ? nn : c->nmin;
    return 0.5 * ((k + k3 * x * x) * x + (cc + c3 * v * v) * v);
}

static inline void rhs(const car_t *restrict c, const road_t *restrict r, const double *restrict y,
                       double *restrict out)
{
    double sth, cth, sph, cph, n0, n1, n2, n3;
    sincos(y[1], &sth, &cth);
    sincos(y[2], &sph, &cph);
    const double f0 = corner(c, y, 3, c->lf, c->bf, c->kf2, c->kf2c, c->cf2, c->cf2c, c->kf1, c->kf1c, c->cf1,
                             c->xsf, c->zsf, r->z[0], r->dz[0], sth, cth, sph, cph, &n0);
    const double f1 = corner(c, y, 4, c->lf, -c->bf, c->kf2, c->kf2c, c->cf2, c->cf2c, c->kf1, c->kf1c, c->cf1,
                             c->xsf, c->zsf, r->z[1], r->dz[1], sth, cth, sph, cph, &n1);
    const double f2 = corner(c, y, 5, -c->lr, c->br, c->kr2, c->kr2c, c->cr2, c->cr2c, c->kr1, c->kr1c, c->cr1,
                             c->xsr, c->zsr, r->z[2], r->dz[2], sth, cth, sph, cph, &n2);
    const double f3 = corner(c, y, 6, -c->lr, -c->br, c->kr2, c->kr2c, c->cr2, c->cr2c, c->kr1, c->kr1c, c->cr1,
                             c->xsr, c->zsr, r->z[3], r->dz[3], sth, cth, sph, cph, &n3);
    for (int m = 0; m < 7; m++)
        out[m] = y[m + 7];
    out[7] = -(f0 + f1 + f2 + f3) * c->inv_mb - c->g;
    out[8] = ((f0 + f1) * c->lf - (f2 + f3) * c->lr) * cth * c->inv_j;
    out[9] = -((f0 - f1) * c->bf + (f2 - f3) * c->br) * cph * c->inv_ix;
    out[10] = (f0 + n0) * c->inv_mwf - c->g;
    out[11] = (f1 + n1) * c->inv_mwf - c->g;
    out[12] = (f2 + n2) * c->inv_mwr - c->g;
    out[13] = (f3 + n3) * c->inv_mwr - c->g;
}

static car_t unpack(const double *p)
{
    car_t c = {p[P_KF2], p[P_KR2], p[P_KF1], p[P_KR1], p[P_CF2], p[P_CR2], p[P_CF1], p[P_CR1], p[P_LF], p[P_LR],
               p[P_G], p[P_KF2C], p[P_KR2C], p[P_CF2C], p[P_CR2C], p[P_KF1C], p[P_KR1C], p[P_NMIN], p[P_XSF],
               p[P_XSR], p[P_ZSF], p[P_ZSR], p[P_AMP], p[P_OMEGA], p[P_COSA], p[P_SINA], p[P_AMP] * p[P_OMEGA],
               cos(p[P_OMEGA] * p[FC_SHIFT]), sin(p[P_OMEGA] * p[FC_SHIFT]), p[FC_BF], p[FC_BR],
               1.0 / p[P_MB], 1.0 / p[P_J], 1.0 / p[FC_IX], 2.0 / p[P_MF], 2.0 / p[P_MR]};
    return c;
}

/* nsteps RK4 steps of h from t = 0, y in/out; ymax = max |y_m| over the step ends; returns the steps taken
 * (fewer when the state became non-finite). */
long fullcar_rk4_opt(const double *restrict p, double *restrict y, double h, long nsteps, double *restrict ymax)
{
    const car_t c = unpack(p);
    double k1[N], k2[N], k3[N], k4[N], yt[N];
    const double h2 = 0.5 * h, h6 = h / 6.0, h3 = h / 3.0;
    for (int m = 0; m < N; m++)
        ymax[m] = 0.0;
    road_t r0 = road_at(&c, 0.0);
    for (long step = 0; step < nsteps; step++) {
        const double t = (double)step * h;
        const road_t rm = road_at(&c, t + h2);
        const road_t r1 = road_at(&c, (double)(step + 1) * h);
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

/* The ensemble: member i has parameters P[i] (FC_COUNT values) and step H[i]; members shared among threads. */
void fullcar_rk4_opt_ensemble(const double *restrict P, double *restrict Y, const double *restrict H, long nsteps,
                              long n, double *restrict YMAX, long *restrict steps)
{
#pragma omp parallel for schedule(dynamic, 4)
    for (long i = 0; i < n; i++)
        steps[i] = fullcar_rk4_opt(P + i * FC_COUNT, Y + i * N, H[i], nsteps, YMAX + i * N);
}
