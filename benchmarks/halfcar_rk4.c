/*
 * Hand-written reference loop for benchmarks/bench_rk4.py: classical RK4 on
 * the nonlinear 4-DOF half car of ridechaos (src/ridechaos/models/halfcar.py)
 * with the sine road (src/ridechaos/roads/sine.py), passive (u = 0).
 *
 * Build (the benchmark does this itself):
 *     gcc -O3 -march=native -ffp-contract=off -shared -fPIC halfcar_rk4.c -o halfcar_rk4.so -lm
 * and, for the informational "rhs inlined" variant, the same with -DHALFCAR_INLINE_RHS.
 *
 * -ffp-contract=off keeps a*b + c as two rounded operations, as numba (LLVM
 * without fastmath) does, so this loop reproduces ridechaos's kernel to the
 * last bit and the cross-check in the benchmark can be strict.
 *
 * Every parameter comes in through `p` (the order is the P_* enum below,
 * which the benchmark fills by name); the only literals are the RK4
 * coefficients.  Floating-point operations are written in the same order as
 * the Python source (_forces, rhs_actuated, road_eval, fixed_kernel) so that
 * the results agree bit for bit.  Per right-hand-side evaluation the loop
 * calls sin and cos of omega t and sin and cos of theta, like the numba
 * kernel; there is no heap allocation.
 *
 * The right-hand side is kept out of line by default, as in the numba kernel
 * (which calls its rhs plug-in once per stage).  Inlined, gcc merges the road's
 * sin/cos of stages 2 and 3 (both at t + h/2) and evaluates 7 instead of 8
 * sincos per step, a saving that a generic stage loop over a tableau cannot
 * make; -DHALFCAR_INLINE_RHS builds that variant for comparison.
 */

#include <math.h>

#include "halfcar_params.h"

#define N 8

#ifdef HALFCAR_INLINE_RHS
#define RHS_LINKAGE static inline
#else
#define RHS_LINKAGE __attribute__((noinline)) static
#endif

/* dy/dt of the half car with actuator forces uf, ur [N] (ridechaos's rhs_actuated: a_f = F_f - u_f). */
static inline void rhs_u(double t, const double *restrict y, const double *restrict p, double uf, double ur,
                         double *restrict out)
{
    const double wt = p[P_OMEGA] * t;
    const double s = sin(wt);
    const double c = cos(wt);
    const double amp = p[P_AMP];
    const double zf = amp * s;
    const double zr = amp * (s * p[P_COSA] + c * p[P_SINA]);
    const double dzf = amp * p[P_OMEGA] * c;
    const double dzr = amp * p[P_OMEGA] * (c * p[P_COSA] - s * p[P_SINA]);
    const double sth = sin(y[1]);
    const double cth = cos(y[1]);
    const double lf = p[P_LF];
    const double lr = p[P_LR];
    const double xf = p[P_XSF] + y[0] - y[2] - lf * sth;
    const double xr = p[P_XSR] + y[0] - y[3] + lr * sth;
    const double vf = y[4] - y[6] - lf * cth * y[5];
    const double vr = y[4] - y[7] + lr * cth * y[5];
    const double ff = (p[P_KF2] + p[P_KF2C] * xf * xf) * xf + (p[P_CF2] + p[P_CF2C] * vf * vf) * vf;
    const double fr = (p[P_KR2] + p[P_KR2C] * xr * xr) * xr + (p[P_CR2] + p[P_CR2C] * vr * vr) * vr;
    const double zetf = p[P_ZSF] + y[2] - zf;
    const double zetr = p[P_ZSR] + y[3] - zr;
    double nf = -((p[P_KF1] + p[P_KF1C] * zetf * zetf) * zetf + p[P_CF1] * (y[6] - dzf));
    double nr = -((p[P_KR1] + p[P_KR1C] * zetr * zetr) * zetr + p[P_CR1] * (y[7] - dzr));
    nf = nf >= p[P_NMIN] ? nf : p[P_NMIN];
    nr = nr >= p[P_NMIN] ? nr : p[P_NMIN];
    const double g = p[P_G];
    const double af = ff - uf;
    const double ar = fr - ur;
    out[0] = y[4];
    out[1] = y[5];
    out[2] = y[6];
    out[3] = y[7];
    out[4] = -(af + ar) / p[P_MB] - g;
    out[5] = (af * lf - ar * lr) * cth / p[P_J];
    out[6] = (af + nf) / p[P_MF] - g;
    out[7] = (ar + nr) / p[P_MR] - g;
}

/* dy/dt of the passive half car at (t, y) into out: rhs_u with u = 0 (F - 0 is F exactly, so the
 * operations and their rounding are those of the numba rhs). */
RHS_LINKAGE void rhs(double t, const double *restrict y, const double *restrict p, double *restrict out)
{
    rhs_u(t, y, p, 0.0, 0.0, out);
}

/*
 * nsteps RK4 steps of size h from t0; y (8) is the initial state on entry and
 * the final state on return.  ymax (8) receives max |y_m| over the step ends
 * (the work an observer does; it also keeps the loop from being optimised
 * away).  Returns the number of steps taken: fewer than nsteps when the state
 * became non-finite (the check ridechaos's kernel makes every step).
 */
long halfcar_rk4(const double *restrict p, double *restrict y, double t0, double h, long nsteps,
                 double *restrict ymax)
{
    double k1[N], k2[N], k3[N], k4[N], yt[N];
    const double h2 = h * 0.5;                 /* the kernel's w = h * A[i, j] */
    const double w1 = h * (1.0 / 6.0);        /* and w = h * b[j] */
    const double w2 = h * (1.0 / 3.0);
    for (int m = 0; m < N; m++)
        ymax[m] = 0.0;
    for (long step = 0; step < nsteps; step++) {
        const double t = t0 + (double)step * h;
        rhs(t, y, p, k1);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h2 * k1[m];
        rhs(t + 0.5 * h, yt, p, k2);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h2 * k2[m];
        rhs(t + 0.5 * h, yt, p, k3);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h * k3[m];
        rhs(t0 + (double)(step + 1) * h, yt, p, k4); /* the step end, as the kernel */
        double total = 0.0;
        for (int m = 0; m < N; m++) {
            y[m] = y[m] + w1 * k1[m] + w2 * k2[m] + w2 * k3[m] + w1 * k4[m];
            total += y[m];
            const double a = fabs(y[m]);
            ymax[m] = a > ymax[m] ? a : ymax[m];
        }
        if (!isfinite(total))
            return step + 1;
    }
    return nsteps;
}

/*
 * The W3 ensemble (benchmarks/bench_ensemble.py): n independent members, member i with parameters
 * P + i * P_COUNT, state Y + 8 i (from rest in, final out), step H[i], nsteps steps from t = 0.
 * Built with -fopenmp the members are shared among the threads (dynamic schedule: members differ in
 * cost only through their sin/cos arguments); without it the loop is serial.  steps[i] as halfcar_rk4.
 */
void halfcar_rk4_ensemble(const double *restrict P, double *restrict Y, const double *restrict H, long nsteps,
                          long n, double *restrict YMAX, long *restrict steps)
{
#pragma omp parallel for schedule(dynamic, 4)
    for (long i = 0; i < n; i++)
        steps[i] = halfcar_rk4(P + i * P_COUNT, Y + i * N, 0.0, H[i], nsteps, YMAX + i * N);
}

/* Pyragas forces u = K [s(t - tau) - s(t)], s = (x_b, theta, v_b, omega), K (2 x 4) row-major. */
static inline void pyragas_rhs(double t, const double *restrict y, const double *restrict yd,
                               const double *restrict p, const double *restrict K, double *restrict out)
{
    const double d0 = yd[0] - y[0], d1 = yd[1] - y[1], d2 = yd[4] - y[4], d3 = yd[5] - y[5];
    const double uf = K[0] * d0 + K[1] * d1 + K[2] * d2 + K[3] * d3;
    const double ur = K[4] * d0 + K[5] * d1 + K[6] * d2 + K[7] * d3;
    rhs_u(t, y, p, uf, ur, out);
}

/*
 * The W4 reference (benchmarks/bench_control.py): the Pyragas-controlled car, RK4 with a delay of exactly
 * L steps (tau = L h), the way one writes it by hand for that special case: a ring of the step-end states
 * y_j and derivatives f_j (nbuf entries, a power of two >= L + 2), the delayed state read directly at the
 * grid stages and by the cubic Hermite midpoint 0.5 (y_j + y_j+1) + h/8 (f_j - f_j+1) at the two
 * mid-step stages; before t0 the history is the initial state.  ymax and the return value as halfcar_rk4.
 */
long halfcar_rk4_pyragas(const double *restrict p, const double *restrict K, double *restrict y, double t0,
                         double h, long nsteps, long L, double *restrict ybuf, double *restrict fbuf, long nbuf,
                         double *restrict ymax)
{
    double k1[N], k2[N], k3[N], k4[N], yt[N], y0[N], ya[N], yb[N];
    const long mask = nbuf - 1;
    const double h2 = h * 0.5, h8 = h * 0.125;
    const double w1 = h * (1.0 / 6.0), w2 = h * (1.0 / 3.0);
    for (int m = 0; m < N; m++) {
        y0[m] = y[m];
        ymax[m] = 0.0;
    }
    for (long n = 0; n < nsteps; n++) {
        const double t = t0 + (double)n * h;
        const long j = n - L; /* the delayed step: t_j = t - tau */
        const double *yj = j >= 0 ? ybuf + (j & mask) * N : y0;
        const double *yj1 = j + 1 >= 0 ? ybuf + ((j + 1) & mask) * N : y0;
        pyragas_rhs(t, y, yj, p, K, k1);
        for (int m = 0; m < N; m++) {
            ybuf[(n & mask) * N + m] = y[m];
            fbuf[(n & mask) * N + m] = k1[m];
        }
        if (j >= 0) { /* Hermite midpoint on [t_j, t_j+1] */
            const double *fj = fbuf + (j & mask) * N, *fj1 = fbuf + ((j + 1) & mask) * N;
            for (int m = 0; m < N; m++)
                ya[m] = 0.5 * (yj[m] + yj1[m]) + h8 * (fj[m] - fj1[m]);
        } else {
            for (int m = 0; m < N; m++)
                ya[m] = y0[m];
        }
        for (int m = 0; m < N; m++)
            yb[m] = yj1[m];
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h2 * k1[m];
        pyragas_rhs(t + 0.5 * h, yt, ya, p, K, k2);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h2 * k2[m];
        pyragas_rhs(t + 0.5 * h, yt, ya, p, K, k3);
        for (int m = 0; m < N; m++)
            yt[m] = y[m] + h * k3[m];
        pyragas_rhs(t0 + (double)(n + 1) * h, yt, yb, p, K, k4);
        double total = 0.0;
        for (int m = 0; m < N; m++) {
            y[m] = y[m] + w1 * k1[m] + w2 * k2[m] + w2 * k3[m] + w1 * k4[m];
            total += y[m];
            const double a = fabs(y[m]);
            ymax[m] = a > ymax[m] ? a : ymax[m];
        }
        if (!isfinite(total))
            return n + 1;
    }
    return nsteps;
}
