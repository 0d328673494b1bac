"""``sliding-delayed``: the nonlinear delayed-feedback sliding-mode controller of Salarieh & Alasty (2009),
as the source paper writes it in its eqs. (7)-(13), derived for the half car's body heave and pitch.

Channels q = (x_b, theta), each of second order (n = 2): q'' = f(t, y) + B(theta) u with the
actuator map B (``common.forces_for``).  Per channel, with the delayed state y~ = y(t - T):

    e = q - q~,  e_1 = e,  e_2 = e'                            (tracking error of the T-periodic orbit)
    e^_1 = int_{t_on}^t e ds,  e^_2 = e - e(t_on),  e^_3 = e' - e'(t_on)         (the paper's e^_i, eq. 11)
    S = a_1 e^_1 + a_2 e^_2 + a_3 e^_3                          (eq. 11; S = 0 at the switch-on)
    dS/dt = a_1 e + a_2 e' + a_3 (q'' - q~'')

and the commanded body acceleration (eq. 12, with the paper's alpha_n read as the highest
coefficient a_3 and g_m = 1 after the nominal inversion of B):

    a = M [f^(t - T, y~) - f^(t, y)] - (a_1 e + a_2 e' + K sign(S)) / a_3 - R s~,

mapped to (u_f, u_r) through the nominal B (then the actuator: ``common.actuate``).  On S = 0
the error obeys a_3 e'' + a_2 e' + a_1 e = 0: the default coefficients put its roots at the paper's
closed-loop eigenvalues, -0.56 and -7.87 (heave) and -4.6 +- 0.343j (pitch).  Two departures from
the printed law, both measured on this car (docs/paper-notes.md):

* M (``control.model_terms``, default 0.3) weights the model terms; M = 1 (the paper) diverges,
  because f contains the unactuated wheel states;
* s~ = K~ sign(S~) / a_3 is the law's own switching term one period ago, read from the history's
  auxiliary outputs; R = 1 (``control.delayed_switching``) cancels it.  The paper's eq. (12) omits
  the delayed input and its bound (13) treats it as a disturbance K must dominate, which is
  self-referential since u~ contains K~ sign(S~) (R = 0 reproduces the printed law):

    K >= (g_M / g_m - 1) |a_1 e + a_2 e' + a_3 M (f^ - f^~)| + a_3 (F + F~) + a_3 g_M |a~_s| + eta,

with g_M / g_m the spread of the input gain (mass uncertainty ``control.uncertainty``), F the
model-error bound and a~_s the smooth part of the delayed commanded acceleration;
:func:`ridechaos.metrics.gain_bound` evaluates it along a run.

H. Salarieh, A. Alasty, "Chaos control in uncertain dynamical systems using nonlinear delayed
feedback", Chaos Solitons Fractals 41 (2009) 67-71, doi:10.1016/j.chaos.2007.11.012.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from . import fuzzy
from .common import C_ACTIVE, C_TAU, O_SWITCHING, W_AUX, W_FZ, W_T1, W_T2, W_U, W_YD, forces_for, nominal_accel
from .history import hist_aux_eval, hist_eval

CONTROLLER = {
    "name": "sliding-delayed", "order": 20, "road_free": True,
    "doc": "sliding-mode delayed feedback, fixed switching gain (Salarieh & Alasty 2009)",
    "hooks": ["switch_on", "lane_system"], "keeps_force_history": True, "fullcar": True, "report": ["comparison", "stops"],
    "metrics": ["gain_bound_eq13"], "compile_s": 20,
    # the error integrals e^_1 (heave, pitch) and the dS/dt filter states (heave, pitch)
    "states": [["error_integral_heave", "m s"], ["error_integral_pitch", "rad s"], ["sdot_filter_heave", "m/s"],
               ["sdot_filter_pitch", "rad/s"]],
    "keys": [
        ('alpha1_heave', 'float', 4.4072000000000005, '1/s^2',
         "sliding surface a_1 (heave); default: error roots -0.56, -7.87 (the paper's eigenvalues)", 'positive'),
        ('alpha2_heave', 'float', 8.43, '1/s', 'sliding surface a_2 (heave)', 'positive'),
        ('alpha3_heave', 'float', 1.0, '-', 'sliding surface a_3 (heave)', 'positive'),
        ('alpha1_pitch', 'float', 21.277648999999997, '1/s^2',
         "sliding surface a_1 (pitch); default: error roots -4.6 +- 0.343j (the paper's eigenvalues)", 'positive'),
        ('alpha2_pitch', 'float', 9.2, '1/s', 'sliding surface a_2 (pitch)', 'positive'),
        ('alpha3_pitch', 'float', 1.0, '-', 'sliding surface a_3 (pitch)', 'positive'),
        ('switching_gain_heave', 'float', 2.0, 'm/s^2', 'switching gain K (heave), the fuzzy K_max', 'nonnegative'),
        ('switching_gain_pitch', 'float', 2.0, 'rad/s^2', 'switching gain K (pitch), the fuzzy K_max',
         'nonnegative'),
        ('boundary_layer_heave', 'float', 0.0, 'm/s', 'sat(S / phi) instead of sign(S) when > 0 (heave)',
         'nonnegative'),
        ('boundary_layer_pitch', 'float', 0.0, 'rad/s', 'the same, pitch', 'nonnegative'),
        ('delayed_switching', 'float', 1.0, '-',
         "sliding: share of the known delayed switching term K~ sign(S~) cancelled (0: the paper's eq. 12)",
         'unit_interval'),
        ('model_terms', 'float', 0.3, '-',
         "sliding: weight of the model terms f^(t - T, y~) - f^(t, y) in the law (1: the paper's eq. 12, unstable on this car; docs/paper-notes.md)",
         'unit_interval'),
        ('uncertainty', 'float', 0.1, '-',
         'eq. (13): relative uncertainty of the body mass and inertia (g_M / g_m = (1 + u) / (1 - u))',
         'tolerance'),
        ('model_error_heave', 'float', 0.0, 'm/s^2', 'eq. (13): model-error bound F (heave)', 'nonnegative'),
        ('model_error_pitch', 'float', 0.0, 'rad/s^2', 'eq. (13): model-error bound F (pitch)', 'nonnegative'),
        ('reaching_margin', 'float', 0.0, 'm/s^2', 'eq. (13): the margin theta (eta)', 'nonnegative'),
        ('fuzzy_filter_tau', 'float', 0.005, 's', 'fuzzy: time constant of the dS/dt filter', 'positive'),
        ('fuzzy_gain_min_fraction', 'float', 0.0, '-', 'fuzzy: K_min / K_max', 'nonnegative'),
        ('fuzzy_s_ref_heave', 'float', 1.0, 'm/s', "fuzzy: |S| at which the input is 'large' (heave)", 'positive'),
        ('fuzzy_s_ref_pitch', 'float', 1.0, 'rad/s', 'fuzzy: the same, pitch', 'positive'),
        ('fuzzy_sdot_ref_heave', 'float', 20.0, 'm/s^2', "fuzzy: |dS/dt| at which the input is 'large'",
         'positive'),
        ('fuzzy_sdot_ref_pitch', 'float', 20.0, 'rad/s^2', 'fuzzy: the same, pitch', 'positive'),
        ('fuzzy_input_mf', 'str', '0 0 0.5; 0 0.5 1; 0.5 1 1', '',
         "fuzzy: triangles 'a b c' of Z, M, L on the normalised inputs"),
        ('fuzzy_output_mf', 'str', '0 0 0.25; 0 0.25 0.5; 0.25 0.5 0.75; 0.5 0.75 1; 0.75 1 1', '',
         'fuzzy: triangles of VS, S, M, L, VL on the normalised gain'),
        ('fuzzy_rules', 'str', 'VS S M; S M L; M L VL', '',
         'fuzzy: output label per (|S| row Z M L, |dS/dt| column Z M L)'),
        ('fuzzy_universe', 'int', 101, '-', 'fuzzy: samples of the output universe (centroid)', 'at_least 2'),
    ],
}
# the parameters' layout (cp) lives in sliding_layout, which the lane form reads too
from .sliding_layout import (CP_ALPHA, CP_EON, CP_FUZZY, CP_K, CP_KMIN, CP_MODE, CP_MODEL, CP_PHI,  # noqa: E402
                             CP_SDREF, CP_SREF, CP_TAUF, CP_UDELAY, CP_WASH, MODE_FUZZY, MODE_LAYER, MODE_SIGN)


@njit
def law(t, y, system, dz):
    """Forces into w[W_U:W_U+2], S and K into w[W_AUX:W_AUX+4], internal-state derivatives into dz (4)."""
    rp, cp, H, w, pn = system.rp, system.cp, system.H, system.w, system.pn
    for m in range(8):
        w[W_U + m] = 0.0
    for m in range(4):
        dz[m] = 0.0
    if cp[C_ACTIVE] == 0.0:
        return
    tau = cp[C_TAU]
    yd = w[W_YD:W_YD + 8]
    hist_eval(H, t - tau, yd, 0, 8)
    fh, fp = nominal_accel(t, y, pn, rp, w[W_T1:W_T1 + 8])
    fhd, fpd = nominal_accel(t - tau, yd, pn, rp, w[W_T2:W_T2 + 8])
    R = cp[CP_UDELAY]
    sd = w[W_T2:W_T2 + 2]  # the switching terms K~ sign(S~) / a_3 of one period ago
    if R != 0.0:
        hist_aux_eval(H, t - tau, sd, O_SWITCHING, O_SWITCHING + 2)
    acc0 = 0.0
    acc1 = 0.0
    for c in range(2):
        a1 = cp[CP_ALPHA + 3 * c]
        a2 = cp[CP_ALPHA + 3 * c + 1]
        a3 = cp[CP_ALPHA + 3 * c + 2]
        e = y[c] - yd[c]
        ed = y[c + 4] - yd[c + 4]
        S = a1 * y[8 + c] + a2 * (e - cp[CP_EON + 2 * c]) + a3 * (ed - cp[CP_EON + 2 * c + 1])
        mode = cp[CP_MODE]
        K = cp[CP_K + c]
        if mode == MODE_FUZZY:
            tf = cp[CP_TAUF]
            sdot = (S - y[10 + c]) / tf
            dz[2 + c] = sdot
            x1 = abs(S) / cp[CP_SREF + c]
            x2 = abs(sdot) / cp[CP_SDREF + c]
            kmin = cp[CP_KMIN + c]
            K = kmin + (K - kmin) * fuzzy.infer(x1, x2, cp, CP_FUZZY, w[W_FZ:W_FZ + 10])
            if cp[CP_PHI + c] > 0.0:  # the non-invasive variant: continuous in S, 0 on S = 0
                sw = min(max(S / cp[CP_PHI + c], -1.0), 1.0)
            else:
                sw = 1.0 if S > 0.0 else (-1.0 if S < 0.0 else 0.0)
        elif mode == MODE_LAYER and cp[CP_PHI + c] > 0.0:
            sw = min(max(S / cp[CP_PHI + c], -1.0), 1.0)
        else:
            sw = 1.0 if S > 0.0 else (-1.0 if S < 0.0 else 0.0)
        dz[c] = e - cp[CP_WASH] * y[8 + c]  # e^_1' = e (the paper), or the washed-out e - lambda e^_1
        f_now = fh if c == 0 else fp
        f_del = fhd if c == 0 else fpd
        a = cp[CP_MODEL] * (f_del - f_now) - (a1 * e + a2 * ed + K * sw) / a3
        if R != 0.0:  # cancel the delayed switching term: it reaches this error through q~''
            a -= R * sd[c]
        if c == 0:
            acc0 = a
        else:
            acc1 = a
        w[W_AUX + c] = S
        w[W_AUX + 2 + c] = K
        w[W_AUX + 4 + c] = K * sw / a3
    forces_for(acc0, acc1, y, pn, w[W_U:W_U + 2])


def parameters(config, model, mode: float = MODE_SIGN, *, non_invasive: bool = False) -> np.ndarray:
    c = config.control
    fz = fuzzy_system(config)
    cp = np.zeros(CP_FUZZY + fz.size)
    cp[CP_ALPHA:CP_ALPHA + 6] = [c.alpha1_heave, c.alpha2_heave, c.alpha3_heave,
                                 c.alpha1_pitch, c.alpha2_pitch, c.alpha3_pitch]
    cp[CP_K:CP_K + 2] = [c.switching_gain_heave, c.switching_gain_pitch]
    if mode == MODE_SIGN and (c.boundary_layer_heave > 0 or c.boundary_layer_pitch > 0):
        mode = MODE_LAYER
    cp[CP_MODE] = mode
    cp[CP_PHI:CP_PHI + 2] = [c.boundary_layer_heave, c.boundary_layer_pitch]
    cp[CP_TAUF] = c.fuzzy_filter_tau
    cp[CP_KMIN:CP_KMIN + 2] = [c.fuzzy_gain_min_fraction * c.switching_gain_heave,
                               c.fuzzy_gain_min_fraction * c.switching_gain_pitch]
    cp[CP_SREF:CP_SREF + 2] = [c.fuzzy_s_ref_heave, c.fuzzy_s_ref_pitch]
    cp[CP_SDREF:CP_SDREF + 2] = [c.fuzzy_sdot_ref_heave, c.fuzzy_sdot_ref_pitch]
    cp[CP_UDELAY] = c.delayed_switching
    cp[CP_MODEL] = c.model_terms
    cp[CP_FUZZY:] = fz
    if non_invasive:
        cp[CP_WASH] = c.ni_washout
        cp[CP_PHI:CP_PHI + 2] = [c.ni_layer_heave, c.ni_layer_pitch]
        if not mode == MODE_FUZZY:
            cp[CP_MODE] = MODE_LAYER
    else:
        cp[CP_PHI:CP_PHI + 2] = [c.boundary_layer_heave, c.boundary_layer_pitch] if mode != MODE_FUZZY else [0, 0]
    return cp


def fuzzy_tables(config) -> tuple:
    """The configured tuner's tables (|S| and |dS/dt| input triangles, output triangles, rules, universe
    samples): the arguments of :func:`fuzzy.pack` and of :func:`fuzzy.to_scikit_fuzzy`."""
    c = config.control
    inputs = fuzzy.parse_mf(c.fuzzy_input_mf, 3, "control.fuzzy_input_mf")
    return (inputs, inputs, fuzzy.parse_mf(c.fuzzy_output_mf, 5, "control.fuzzy_output_mf"),
            fuzzy.parse_rules(c.fuzzy_rules), c.fuzzy_universe)


def fuzzy_system(config) -> np.ndarray:
    return fuzzy.pack(*fuzzy_tables(config))


def lane_system(system):
    """The closed loop in SIMD lanes (:mod:`ridechaos.control.sliding_lanes`), imported on first use."""
    from .sliding_lanes import lane_system as register

    return register(system)


def switch_on(cp: np.ndarray, y: np.ndarray, y_delayed: np.ndarray) -> None:
    """Record e(t_on), e'(t_on) so that S(t_on) = 0 (the paper's eq. 11; the non-invasive variant keeps no
    offsets: its S vanishes on the orbit itself)."""
    if cp[CP_WASH] > 0.0:
        return
    for c in range(2):
        cp[CP_EON + 2 * c] = y[c] - y_delayed[c]
        cp[CP_EON + 2 * c + 1] = y[c + 4] - y_delayed[c + 4]


#: The source paper's closed-loop eigenvalues of its design [1/s] (Sec. 4).
PAPER_EIGENVALUES = (-0.56, -7.87, complex(-4.6, 0.343), complex(-4.6, -0.343))


def error_eigenvalues(config) -> dict:
    """Eigenvalues [1/s] of the linearised error dynamics on the sliding surface S = 0, per channel: the roots
    of a_3 s^2 + a_2 s + a_1 (differentiate S = a_1 int e + a_2 e + a_3 e' = 0 once)."""
    c = config.control
    out = {}
    for ch in ("heave", "pitch"):
        a1, a2, a3 = (getattr(c, f"alpha{i}_{ch}") for i in (1, 2, 3))
        r = np.roots([a3, a2, a1])
        out[ch] = sorted((complex(z) for z in r), key=lambda z: (z.real, z.imag))
    return out
