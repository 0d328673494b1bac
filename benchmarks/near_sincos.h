/*
 * The near-zero sine and cosine of ridechaos's pitch (src/ridechaos/integrate/vecmath.py, sincos_small and
 * sincos_near), shared by halfcar_rk4_opt.c and halfcar_rk4_simd.c under -DNEAR_SINCOS: fdlibm's
 * __kernel_sin(x, 0, 0) and __kernel_cos(x, 0) (Sun Microsystems 1993) on x itself, the polynomials in
 * Estrin's order; valid for |x| < 0.78 only (no range reduction: the caller checks).
 */
#ifndef NEAR_SINCOS_H
#define NEAR_SINCOS_H

static inline void near_sincos_kernels(double x, double *s, double *c)
{
    const double z = x * x, z2 = z * z, v = z * x;
    const double ps = (8.33333333332248946124e-03 + z * -1.98412698298579493134e-04)
                      + z2 * ((2.75573137070700676789e-06 + z * -2.50507602534068634195e-08)
                              + z2 * 1.58969099521155010221e-10);
    const double pc = z * ((4.16666666666666019037e-02 + z * -1.38888888888741095749e-03)
                           + z2 * ((2.48015872894767294178e-05 + z * -2.75573143513906633035e-07)
                                   + z2 * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)));
    const double hz = 0.5 * z, w1 = 1.0 - hz;
    *s = x + v * (-1.66666666666666324348e-01 + z * ps);
    *c = w1 + (((1.0 - w1) - hz) + z * pc);
}

#endif
