/* The parameter vector p of the benchmarks' C loops (halfcar_rk4.c, halfcar_rk4_opt.c, halfcar_rk4_simd.c):
 * one member's values in the order of bench_rk4.py's C_PARAMS, which fills it by name. */
#ifndef HALFCAR_PARAMS_H
#define HALFCAR_PARAMS_H

enum {
    P_MB, P_J, P_MF, P_MR,          /* masses [kg], pitch inertia [kg m^2] */
    P_KF2, P_KR2, P_KF1, P_KR1,     /* linear suspension / tire stiffness [N/m] */
    P_CF2, P_CR2, P_CF1, P_CR1,     /* linear suspension / tire damping [N s/m] */
    P_LF, P_LR, P_G,                /* CG to axles [m], gravity [m/s^2] */
    P_KF2C, P_KR2C, P_CF2C, P_CR2C, /* cubic suspension stiffness [N/m^3], damping [N s^3/m^3] */
    P_KF1C, P_KR1C,                 /* cubic tire stiffness [N/m^3] */
    P_NMIN,                         /* contact force floor: 0 unilateral, -inf bilateral */
    P_XSF, P_XSR, P_ZSF, P_ZSR,     /* static suspension / tire deflections [m] */
    P_AMP, P_OMEGA, P_COSA, P_SINA, /* road: amplitude [m], omega [rad/s], cos/sin of rear phase */
    P_COUNT
};

#endif
