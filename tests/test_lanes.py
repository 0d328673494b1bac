"""The SIMD-lane ensemble kernel (ridechaos.integrate.lanes) against the scalar reference kernel.

The contract (issue 24): on every regular member (a periodic, quasi-periodic or unresolved regime; a member
outside the model's validity, whose tire lifts off, is labelled non-physical and its contact switching
amplifies rounding like chaos does) the lanes
equal the scalar kernel to 1e-12 relative per state over the run; a chaotic or non-physical member gets the
same regime label and an exponent within the two estimates' bands; results do not depend on the lane count,
the block a member falls in, or the thread count.
"""

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.analysis.classify import LABELS
from ridechaos.analysis.ensemble import _pair_lle, ensemble, grid_updates, pack_members
from ridechaos.integrate import lanes
from ridechaos.integrate.rk import STATUS_DIVERGED, STATUS_NONFINITE
from ridechaos.models.halfcar import PASSIVE
from ridechaos.studies.maps import point_quantities

CFG = rc.default_config()
LANES = CFG.replace({"solver.ensemble": "lanes"})
EXACT = CFG.replace({"solver.ensemble": "exact"})
#: the regimes whose trajectories do not amplify rounding: the 1e-12 contract applies to them
REGULAR = [i for i, name in enumerate(LABELS) if name.startswith("periodic") or name in ("quasi-periodic",
                                                                                           "unresolved")]
#: the W3 grid of benchmarks/bench_ensemble.py
W3 = {"road.frequency": np.linspace(1, 6, 32), "road.amplitude": np.linspace(0.01, 0.1, 32)}


def _relative_error(a, b):
    """Per member: max over states of max over samples |a - b| / max |b| (the state's scale over the run)."""
    scale = np.maximum(np.nanmax(np.abs(b), axis=1), 1e-300)
    return (np.nanmax(np.abs(a - b), axis=1) / scale).max(axis=1)


def _contract(axes, periods, lle_periods):
    ups = grid_updates(axes)
    a = ensemble(LANES, ups, periods=periods, lle_periods=lle_periods)
    b = ensemble(EXACT, ups, periods=periods, lle_periods=lle_periods)
    assert a.kernel.startswith("lanes=") and b.kernel == "exact"
    assert np.array_equal(a.codes, b.codes)
    transient = periods // 2
    qa, qb = point_quantities(CFG, a, transient), point_quantities(CFG, b, transient)
    for q in ("regime", "validity"):
        assert np.array_equal(qa[q], qb[q]), f"a member changed its {q} label"
    # the dynamics behind a non-physical label (wheels off the road) may part: at most 1 % of those members
    nonphys = qb["regime"] == LABELS.index("non-physical")
    assert np.array_equal(qa["dynamics"][~nonphys], qb["dynamics"][~nonphys])
    assert np.sum(qa["dynamics"] != qb["dynamics"]) <= max(1, 0.01 * nonphys.sum())
    regular = np.isin(qb["regime"], REGULAR)  # the physically valid regular members
    assert regular.sum() > 0.5 * len(ups)
    err = _relative_error(a.strobe, b.strobe)
    assert err[regular].max() <= 1e-12, f"lanes vs exact on a regular member: {err[regular].max():.3g}"
    for q in ("max_abs", "rms"):  # the window statistics of the regular members, states and outputs
        x, y = getattr(a, q)[regular], getattr(b, q)[regular]
        scale = np.nanmax(np.abs(y), axis=0)  # per channel
        assert np.all(np.abs(x - y) <= 1e-11 * np.abs(y) + 1e-12 * scale), q
    return ups, a, b, regular


@pytest.mark.slow  # 40 s cold; the default suite keeps the lanes' other contract cases
def test_lanes_match_the_scalar_kernel_on_a_coarse_w3_grid():
    """An 8 x 8 subgrid of W3 (1-6 Hz, 0.01-0.1 m), 60 periods, exponents over 60 more: the contract."""
    axes = {k: v[::4] + (v[1] - v[0]) * 0.5 for k, v in W3.items()}
    ups, a, b, regular = _contract(axes, 60, 60)
    # regular members' exponents: the twins start 1e-8 apart, so they agree to about 1e-8 / 1e-16 of the
    # separation's rounding (measured 3e-6 relative at worst)
    np.testing.assert_allclose(a.lle[regular], b.lle[regular], rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_lanes_match_the_scalar_kernel_on_the_w3_grid():
    """The whole W3 grid (1024 members, 100 periods, exponents over 100 more), and the exponent bands of the
    members whose dynamics both kernels call chaotic: |lle_lanes - lle_exact| <= 4 (se_lanes + se_exact)
    (standard errors of the per-period log growths).  Measured 2026-12-22: one member of 1024 (1 Hz,
    0.094 m, its wheels off the road) settles on a periodic orbit by one kernel (-0.16 1/s) and stays chaotic
    by the other (+0.32 1/s) over these 100 periods: transient chaos near lift-off (docs/paper-notes.md)."""
    ups, a, b, regular = _contract(W3, 100, 100)
    ps, roads = pack_members(CFG, ups)
    P, RP = np.stack(ps), np.stack([r.data for r in roads])
    H = np.array([r.period for r in roads]) / 400
    la, sa = _pair_lle(PASSIVE.tag, P, roads[0].rp[0], RP, a.strobe[:, -1], H, 100 * 400 * H, 400, 100, 1e3,
                       lanes=lanes.lane_width(), band=True)
    lb, sb = _pair_lle(PASSIVE.tag, P, roads[0].rp[0], RP, b.strobe[:, -1], H, 100 * 400 * H, 400, 100, 1e3,
                       band=True)
    np.testing.assert_array_equal(la, a.lle)
    np.testing.assert_array_equal(lb, b.lle)
    chaotic = LABELS.index("chaotic")
    qa, qb = point_quantities(CFG, a, 50)["dynamics"], point_quantities(CFG, b, 50)["dynamics"]
    both = (qa == chaotic) & (qb == chaotic)
    assert both.sum() >= 20  # the grid's chaotic members, non-physical ones included
    assert np.all(np.abs(la - lb)[both] <= 4 * (sa + sb)[both])


def test_a_member_does_not_depend_on_its_block_or_the_threads():
    """At a given lane count every lane runs the same vector instructions on its own data: the members
    reordered (other blocks, other lanes) and one or two threads give the same bits.  Another lane count may
    compile to other instructions: test_other_lane_counts_give_the_same_numbers."""
    import numba

    ups = grid_updates({"road.frequency": np.linspace(1.5, 3.5, 7), "road.amplitude": [0.03, 0.05]})
    ps, roads = pack_members(CFG, ups)
    P, RP = np.stack(ps), np.stack([r.data for r in roads])
    H = np.array([r.period for r in roads]) / 400
    nsteps = 30 * 400

    def run(order, L):
        out = lanes.run_ensemble(PASSIVE.tag, P[order], roads[0].rp[0], RP[order], H[order], nsteps, every=400,
                                 n_strobe=31, window=(0.75 * nsteps * H[order], nsteps * H[order]), bound=1e3,
                                 lanes=L)
        back = np.argsort(order)
        return {k: v[back] for k, v in out.items() if k != "lanes"}

    idx = np.arange(len(ups))
    ref = run(idx, 16)
    old = numba.get_num_threads()
    try:
        for order, threads in ((idx[::-1], 1), (np.roll(idx, 5), old)):
            numba.set_num_threads(threads)
            got = run(order, 16)
            for k in ref:
                np.testing.assert_array_equal(got[k], ref[k], err_msg=f"{k}, {threads} threads")
    finally:
        numba.set_num_threads(old)


@pytest.mark.slow
@pytest.mark.parametrize("L", [8, 32])
def test_other_lane_counts_give_the_same_numbers(L):
    """8 lanes (the generic width; they do not vectorise on AVX2) and 32 (the AVX-512 width, compiled here for
    this machine's vectors) against 16: 1e-12 on the regular members (a kernel each, so slow: their compile
    time)."""
    ups = grid_updates({"road.frequency": np.linspace(1.5, 3.5, 7), "road.amplitude": [0.03, 0.05]})
    ps, roads = pack_members(CFG, ups)
    P, RP = np.stack(ps), np.stack([r.data for r in roads])
    H = np.array([r.period for r in roads]) / 400
    nsteps = 30 * 400
    kw = dict(every=400, n_strobe=31, window=(0.75 * nsteps * H, nsteps * H), bound=1e3)
    a = lanes.run_ensemble(PASSIVE.tag, P, roads[0].rp[0], RP, H, nsteps, lanes=L, **kw)
    b = lanes.run_ensemble(PASSIVE.tag, P, roads[0].rp[0], RP, H, nsteps, lanes=16, **kw)
    regular = np.isin(point_quantities(CFG, ensemble(EXACT, ups, periods=30), 15)["dynamics"], REGULAR)
    assert regular.sum() >= 10
    assert _relative_error(a["strobe"], b["strobe"])[regular].max() <= 1e-12


def test_a_diverging_lane_is_frozen_and_flagged_and_its_neighbours_go_on():
    """A member that leaves the divergence bound stops with the scalar kernel's code, at its step; a member whose
    parameters are NaN stops as non-finite; the other lanes of their block give exactly what they give alone."""
    ups = [{"road.frequency": f, "road.amplitude": a} for f in (2.0, 4.2) for a in (0.02, 0.1)]
    ps, roads = pack_members(CFG, ups)
    P, RP = np.stack(ps), np.stack([r.data for r in roads])
    P[2, 0] = np.nan  # m_b
    H = np.array([r.period for r in roads]) / 400
    bound = 1.5  # [m or m/s]: the 0.1 m members leave it (their max |v| 2.5-6 m/s), the 0.02 m ones do not (< 0.7)
    kw = dict(every=400, n_strobe=21, window=(15 * 400 * H, 20 * 400 * H), bound=bound, lanes=16)
    out = lanes.run_ensemble(PASSIVE.tag, P, roads[0].rp[0], RP, H, 20 * 400, **kw)
    ex = ensemble(EXACT.replace({"solver.divergence_bound": bound}), ups, periods=20)
    assert out["codes"][2] == STATUS_NONFINITE
    for i in (1, 3):
        assert out["codes"][i] == ex.codes[i] == STATUS_DIVERGED
        reached = ~np.isnan(ex.strobe[i, :, 0])
        assert np.array_equal(reached, ~np.isnan(out["strobe"][i, :, 0]))  # stopped in the same period
    for i in (0,):
        alone = lanes.run_ensemble(PASSIVE.tag, P[[i]], roads[0].rp[0], RP[[i]], H[[i]], 20 * 400,
                                   **{**kw, "window": (kw["window"][0][[i]], kw["window"][1][[i]])})
        for k in ("y", "strobe", "max_abs", "sumsq", "time"):
            np.testing.assert_array_equal(alone[k][0], out[k][i])
        assert out["codes"][i] == 0


def test_lanes_with_different_step_counts_in_one_block():
    """Each lane stops after its own number of steps: its result equals a run of that length alone."""
    ups = [{"road.frequency": f} for f in (1.5, 2.5, 3.5)]
    ps, roads = pack_members(CFG, ups)
    P, RP = np.stack(ps), np.stack([r.data for r in roads])
    H = np.array([r.period for r in roads]) / 400
    ns = np.array([4000, 8000, 2400])
    kw = dict(every=400, n_strobe=21, bound=1e3, lanes=16)
    out = lanes.run_ensemble(PASSIVE.tag, P, roads[0].rp[0], RP, H, ns, window=(0.5 * ns * H, ns * H), **kw)
    for i in range(3):
        alone = lanes.run_ensemble(PASSIVE.tag, P[[i]], roads[0].rp[0], RP[[i]], H[[i]], int(ns[i]),
                                   window=(0.5 * ns[i] * H[i], ns[i] * H[i]), **kw)
        for k in ("y", "strobe", "max_abs", "sumsq", "nonpositive", "time"):
            np.testing.assert_array_equal(alone[k][0], out[k][i])
        assert np.isnan(out["strobe"][i, ns[i] // 400 + 1:]).all()
        assert out["time"][i] == pytest.approx(0.5 * ns[i] * H[i], rel=1e-9)


def test_lanes_with_stops_and_bilateral_tires():
    """The stops' per-lane pass and the contact law: a block mixing stops on (1 cm clearances: the stop force
    reaches about 3 kN) and off, unilateral and bilateral tires, against the scalar kernel on physically valid
    periodic members (1e-12)."""
    stops = {"stops.enabled": True, "stops.jounce_clearance": 0.01, "stops.rebound_clearance": 0.01}
    ups = [{"road.frequency": 1.2, "road.amplitude": 0.06, **stops}, {"road.frequency": 1.2, "road.amplitude": 0.06},
           {"road.frequency": 1.2, "road.amplitude": 0.01, "nonlinear.tire_contact": "bilateral"}]
    a = ensemble(LANES, ups, periods=40)
    b = ensemble(EXACT, ups, periods=40)
    q = point_quantities(CFG, b, 20)
    assert q["regime"][0] == q["regime"][2] == 0 and q["dynamics"][1] == 0  # periodic-1 (the second beyond
    # the suspension's travel: non-physical, but its dynamics regular)
    assert b.max_abs[0, 8 + 8] > 1e3 and b.max_abs[1, 8 + 8] == 0  # the front jounce stop force [N]
    assert _relative_error(a.strobe, b.strobe).max() <= 1e-12
    assert np.all(np.abs(a.max_abs - b.max_abs) <= 1e-11 * np.abs(b.max_abs) + 1e-9)
    np.testing.assert_allclose(a.nonpositive, b.nonpositive, atol=1e-12)


def test_the_kernel_choice_and_its_fallbacks():
    """solver.ensemble selects the kernel; a road whose phase outgrows the lanes' sincos, and a road kind without
    a lane form, run the scalar kernel; the kernel is recorded."""
    ups = [{"road.frequency": 3.0}]
    assert ensemble(EXACT, ups, periods=2).kernel == "exact"
    k = ensemble(LANES, ups, periods=2).kernel
    info = lanes.cpu_info()
    assert k == f"lanes={lanes.lane_width()} isa={info['isa']} fma={info['fma']} cpu={info['cpu']}"
    long = ensemble(LANES.replace({"solver.steps_per_period": 4}), ups, periods=300_000)
    assert long.kernel == "exact"  # omega t_end = 2 pi 3e5 = 1.9e6 rad > SINCOS_MAX_ARG (1.6e6 rad)
    assert ensemble(LANES.replace({"road.kind": "wavelength"}), [{}], periods=2).kernel.startswith("lanes=")


def test_cpu_dispatch(monkeypatch):
    """The lane count follows the instruction set (AVX-512 32, AVX2 16, else 8) unless RIDECHAOS_LANES or the
    caller names one; a bad count is refused."""
    assert lanes.LANES_BY_ISA == {"avx512": 32, "avx2": 16, "generic": 8}
    assert lanes.lane_width() == lanes.LANES_BY_ISA[lanes.cpu_info()["isa"]]
    monkeypatch.setenv("RIDECHAOS_LANES", "4")
    assert lanes.lane_width() == 4 and lanes.lane_width(8) == 8
    with pytest.raises(ValueError, match="lanes"):
        lanes.lane_width(0)


@pytest.mark.slow
def test_the_generic_instruction_set_gives_the_contract(tmp_path):
    """The narrower path: a process whose kernels numba compiles for generic x86-64 (SSE2, no FMA) reports
    isa=generic, 8 lanes, and gives the AVX2 lanes' regular members to 1e-12."""
    import json
    import os
    import subprocess
    import sys

    code = ("import json, numpy as np, ridechaos as rc\n"
            "from ridechaos.analysis.ensemble import ensemble\n"
            "cfg = rc.default_config()\n"
            "r = ensemble(cfg, [{'road.frequency': f} for f in (1.5, 2.5, 3.5)], periods=30)\n"
            "print(json.dumps({'kernel': r.kernel, 'strobe': r.strobe.tolist()}))\n")
    env = {**os.environ, "NUMBA_CPU_NAME": "generic", "RIDECHAOS_CACHE_DIR": str(tmp_path / "c"),
           "NUMBA_CACHE_DIR": str(tmp_path / "n")}
    env.pop("RIDECHAOS_LANES", None)
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["kernel"].startswith("lanes=8 isa=generic fma=no")
    ref = ensemble(LANES, [{"road.frequency": f} for f in (1.5, 2.5, 3.5)], periods=30)
    assert _relative_error(np.array(got["strobe"]), ref.strobe).max() <= 1e-12


def test_a_map_records_its_kernel(tmp_path):
    """The map store records the ensemble kernel (ridechaos info shows it); exact and controlled maps say
    so."""
    from ridechaos.io import read_provenance
    from ridechaos.studies.maps import parameter_map, parse_axis

    x = parse_axis("road.frequency=3:4:2", "--x")
    y = parse_axis("road.amplitude=0.05:0.08:2", "--y")
    ds = parameter_map(LANES, x, y, quantities=("regime", "lle"), store=tmp_path / "m.zarr", periods=16,
                       transient=1)
    assert ds.attrs["ensemble_kernel"] == lanes.provenance(lanes.lane_width())
    assert read_provenance(tmp_path / "m.zarr")["ensemble_kernel"] == ds.attrs["ensemble_kernel"]
    ex = parameter_map(EXACT, x, y, quantities=("regime",), store=tmp_path / "e.zarr", periods=16, transient=1)
    assert ex.attrs["ensemble_kernel"] == "exact"
    assert np.array_equal(ex["regime"].values, ds["regime"].values)


# --- controlled ensembles in lanes (ridechaos.control.lane_loop) --------------------------------------------


def _controlled_pair(ups, on_periods, periods):
    from ridechaos.control.ensemble import controlled_ensemble

    a = controlled_ensemble(LANES, "pyragas", ups, on_periods=on_periods, periods=periods)
    b = controlled_ensemble(EXACT, "pyragas", ups, on_periods=on_periods, periods=periods)
    assert a.kernel.startswith("lanes=") and b.kernel == "exact"
    assert np.array_equal(a.codes, b.codes) and np.array_equal(a.converged, b.converged)
    return a, b


@pytest.mark.slow
def test_controlled_lanes_match_the_scalar_loop():
    """Pyragas on 24 members (3.0-4.4 Hz, 0.04-0.08 m), with members that saturate (control.force_limit), sit on
    their stops, or feed back the suspension signals, mixed in one block.  The members whose uncontrolled motion
    is regular (the passive ensemble's regime, 1e-12 on its strobe) give the scalar loop's stroboscopic samples
    and window statistics to 1e-12 relative over both stretches, delay history and switch-on included; every
    member gets the same status and convergence verdict; on the chaotic ones, where the switch-on state has
    parted by the chaos's growth of rounding, the control reaches the same orbit (its last samples agree to
    the settling tolerance)."""
    on, per = 40, 60
    ups = grid_updates({"road.frequency": [3.0, 3.4, 3.8, 4.1, 4.2, 4.4], "road.amplitude": [0.04, 0.06, 0.08]})
    ups += [{"road.frequency": 3.2, "control.force_limit": 20.0}, {"road.frequency": 4.2, "control.force_limit": 300.0},
            {"road.frequency": 3.2, "stops.enabled": True, "road.amplitude": 0.1},
            {"road.frequency": 3.2, "control.pyragas_signals": "suspension"},
            {"road.frequency": 4.2, "control.pyragas_signals": "suspension"},
            {"road.frequency": 3.6, "road.amplitude": 0.05, "control.force_limit": 50.0}]
    a, b = _controlled_pair(ups, on, per)
    assert b.converged.sum() >= len(ups) // 2  # the control works on most members
    # which members' uncontrolled motion is regular: the passive car's verdict over 100 periods
    passive = ensemble(EXACT, ups, periods=100)
    q = point_quantities(CFG, passive, 50)
    regular = np.isin(q["regime"], REGULAR)
    assert 4 <= regular.sum() < len(ups), "the grid should hold regular and chaotic members"
    err = _relative_error(a.strobe, b.strobe)
    assert err[regular].max() <= 1e-12, f"lanes vs scalar loop on a regular member: {err[regular].max():.3g}"
    # the actuator forces K [s(t - tau) - s(t)] vanish on the orbit reached: a difference of nearly equal states,
    # whose rounding is measured against the feedback's own scale |K| max |y| (N), not against the force
    from ridechaos.control.pyragas import gain_matrix

    force = np.isin(a.names, ("u_f", "u_r", "u_cmd_f", "u_cmd_r"))
    f_scale = np.abs(gain_matrix(CFG)).sum() * np.nanmax(np.abs(b.strobe[regular]))
    for name in ("max_abs", "rms"):
        x, y = getattr(a, name)[regular], getattr(b, name)[regular]
        scale = np.where(force, f_scale, np.nanmax(np.abs(y), axis=0))
        assert np.all(np.abs(x - y) <= 1e-11 * np.abs(y) + 1e-12 * scale), name
    both = b.converged & ~regular  # chaotic before the switch-on, controlled after: the same orbit reached
    assert both.sum() >= 2
    tol = CFG.control.settle_tolerance
    last_a, last_b = a.strobe[both, -1], b.strobe[both, -1]
    scale = np.nanmax(np.abs(b.strobe[both]), axis=1)
    assert np.all(np.abs(last_a - last_b) <= 2 * tol * np.maximum(scale, 1e-3))


@pytest.mark.slow
@pytest.mark.parametrize("controller, extra", [("skyhook", {}), ("groundhook", {"control.groundhook_blend": 0.5}),
                                               ("lqr", {})])
def test_the_state_feedback_laws_in_lanes_match_the_scalar_loop(controller, extra):
    """skyhook, groundhook and LQR (lane laws that read no delayed state; LQR's K designed per member) on 10
    members, 2.0-4.2 Hz, 0.04-0.08 m, one saturating (control.force_limit 50 N) and one on its stops: the same
    status and convergence verdicts as the scalar loop, and every member's stroboscopic samples within 1e-12
    relative (measured 5e-15 to 4e-14: the controlled loops are regular, so rounding does not
    grow)."""
    from ridechaos.control import plugin
    from ridechaos.control.ensemble import controlled_ensemble

    assert plugin.get(controller).lanes is not None
    ups = grid_updates({"road.frequency": [2.0, 3.0, 3.5, 4.2], "road.amplitude": [0.04, 0.08]})
    ups += [{"road.frequency": 3.2, "control.force_limit": 50.0},
            {"road.frequency": 3.2, "stops.enabled": True, "road.amplitude": 0.1}]
    ups = [u | extra for u in ups]
    a = controlled_ensemble(LANES, controller, ups, on_periods=10, periods=20)
    b = controlled_ensemble(EXACT, controller, ups, on_periods=10, periods=20)
    assert a.kernel.startswith("lanes=") and b.kernel == "exact"
    assert np.array_equal(a.codes, b.codes) and np.array_equal(a.converged, b.converged)
    assert np.all(a.codes == 0)
    assert _relative_error(a.strobe, b.strobe).max() <= 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["sliding-delayed", "fuzzy-sliding-delayed", "fuzzy-sliding-ni"])
def test_the_sliding_laws_in_lanes_match_the_scalar_loop(controller):
    """The sliding-mode delayed feedback in lanes (control/sliding_lanes.py: four own states, the nominal car's
    model terms with the road at t - tau, the delayed switching term from the history's auxiliary channels,
    the switch-on offsets, the fuzzy tuner) on 14 members, 2.0-6.0 Hz, 0.02-0.08 m, one on its stops (the plant's
    and the nominal car's) and one saturating (300 N; 1 N for the non-invasive law, whose forces are a few N): the
    same status and convergence verdicts as the scalar loop;
    on the members whose uncontrolled motion is regular, the stroboscopic samples over both stretches within
    ``tol`` relative to each state's largest value, and the window statistics of the states and outputs within
    1e-10 relative plus 1e-12 of each channel's largest value.  ``tol``: 1e-12 (the lanes' contract) for the
    fuzzy-tuned law; 1e-11 for the fixed-gain law, whose K sign(S) switches by the full gain wherever S is
    near zero, so that the ulp differences of the lanes grow further under control (measured on these
    members: 9e-14 to 2.3e-12, its uncontrolled stretch within 7e-14; the fuzzy law 5e-14 to 7e-13 on a
    32-member grid; fuzzy-sliding-ni, the paper's law made non-invasive, 2e-14 to 1.9e-13, 2026-12-25)."""
    from ridechaos.control.ensemble import controlled_ensemble

    limit = 1.0 if controller == "fuzzy-sliding-ni" else 300.0  # [N]: the non-invasive law's forces are a few N
    ups = grid_updates({"road.frequency": [2.0, 3.0, 3.6, 4.4, 6.0], "road.amplitude": [0.02, 0.08]})
    ups += [{"road.frequency": 3.2, "stops.enabled": True, "road.amplitude": 0.1},
            {"road.frequency": 3.2, "control.force_limit": limit},
            {"road.frequency": 2.5, "road.amplitude": 0.05}, {"road.frequency": 5.0, "road.amplitude": 0.05},
            {"road.frequency": 3.0, "road.amplitude": 0.05, "control.boundary_layer_heave": 0.05,
             "control.boundary_layer_pitch": 0.05},  # sat(S / phi) for the fixed-gain law (the fuzzy one: none)
            {"road.frequency": 3.0, "road.amplitude": 0.05, "control.delayed_switching": 0.0}]  # the printed law
    a = controlled_ensemble(LANES, controller, ups, on_periods=20, periods=40)
    b = controlled_ensemble(EXACT, controller, ups, on_periods=20, periods=40)
    assert a.kernel.startswith("lanes=") and b.kernel == "exact"
    assert np.array_equal(a.codes, b.codes) and np.array_equal(a.converged, b.converged)
    assert np.all(a.codes == 0)
    # the stops and the saturation are reached (so those branches are exercised), in both kernels
    names = list(a.names)
    stop_rows = [names.index(k) for k in names if k.endswith("stop_force_f") or k.endswith("stop_force_r")]
    for r in (a, b):
        assert r.max_abs[10, stop_rows].max() > 0.0 and r.max_abs[:10, stop_rows].max() == 0.0
        assert r.max_abs[11, names.index("u_f")] == pytest.approx(limit, rel=1e-12)
        assert r.max_abs[11, names.index("u_cmd_f")] > limit
    passive = ensemble(EXACT, ups, periods=100)
    regular = np.isin(point_quantities(CFG, passive, 50)["regime"], REGULAR)
    assert regular.sum() >= 4
    err = _relative_error(a.strobe, b.strobe)
    tol = 1e-11 if controller == "sliding-delayed" else 1e-12
    assert err[regular].max() <= tol, f"lanes vs scalar loop on a regular member: {err[regular].max():.3g}"
    for name in ("max_abs", "rms"):
        x, y = getattr(a, name)[regular], getattr(b, name)[regular]
        scale = np.nanmax(np.abs(y), axis=0)
        assert np.all(np.abs(x - y) <= 1e-10 * np.abs(y) + 1e-12 * scale), name


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["sliding-delayed", "fuzzy-sliding-delayed"])
def test_the_sliding_laws_in_lanes_drive_perturbed_plants(controller):
    """The sliding laws' model terms are the nominal car's (its lane rows after the plant's), not the plant's: on
    plants that differ from the design (controlled_ensemble's ``plants``: body mass and pitch inertia + 8 %, and
    three random plants with every vehicle and tire parameter within +-8 %, robustness.random_plants), the lanes
    give the scalar loop's codes and convergence verdicts, and on the members whose uncontrolled plant is
    regular its stroboscopic samples within the tolerances of the test above; a member of the scalar loop is
    simulate_controlled(..., plant=...) bit for bit; and the plants reach the closed loop (its samples move by
    more than 1e-6 of a state's range against the nominal plants').  Measured 2026-12-25 (AVX-512, 32 lanes): 1.1e-12
    (sliding-delayed), 6.2e-13 (fuzzy); with the nominal rows replaced by the plant's, 0.18 and other verdicts."""
    from ridechaos.control.closedloop import simulate_controlled
    from ridechaos.control.ensemble import controlled_ensemble
    from ridechaos.control.robustness import PERTURBED_KEYS

    ups = grid_updates({"road.frequency": [2.5, 3.0, 3.6, 4.4], "road.amplitude": [0.03, 0.08]})
    mass = {"vehicle.mb": CFG.vehicle.mb * 1.08, "vehicle.J": CFG.vehicle.J * 1.08}
    rows = np.random.default_rng(11).uniform(0.92, 1.08, size=(len(ups), len(PERTURBED_KEYS)))
    plants = [mass if i % 2 == 0 else {k: CFG[k] * f for k, f in zip(PERTURBED_KEYS, rows[i])}
              for i in range(len(ups))]
    a = controlled_ensemble(LANES, controller, ups, on_periods=20, periods=40, plants=plants)
    b = controlled_ensemble(EXACT, controller, ups, on_periods=20, periods=40, plants=plants)
    assert a.kernel.startswith("lanes=") and b.kernel == "exact" and a.plants == plants
    assert np.array_equal(a.codes, b.codes) and np.array_equal(a.converged, b.converged) and np.all(a.codes == 0)
    passive = ensemble(EXACT, [u | q for u, q in zip(ups, plants)], periods=100)
    regular = np.isin(point_quantities(CFG, passive, 50)["regime"], REGULAR)
    assert regular.sum() >= 3
    err = _relative_error(a.strobe, b.strobe)
    tol = 1e-11 if controller == "sliding-delayed" else 1e-12
    assert err[regular].max() <= tol, f"lanes vs scalar loop on a regular member: {err[regular].max():.3g}"
    i = 1
    run = simulate_controlled(CFG.replace(ups[i]), controller, plant=CFG.replace(ups[i] | plants[i]), on_periods=20,
                              periods=40)
    assert np.array_equal(run.strobe_y[:, :8], b.strobe[i])
    nominal = controlled_ensemble(LANES, controller, ups, on_periods=20, periods=40)
    assert np.all(_relative_error(nominal.strobe[:, 20:], a.strobe[:, 20:]) > 1e-6)  # the controlled stretch
    with pytest.raises(rc.ConfigError, match="plants: one per member"):
        controlled_ensemble(LANES, controller, ups, on_periods=20, periods=40, plants=plants[:2])


def test_the_fuzzy_gain_in_lanes_is_the_scalar_inference_bit_for_bit():
    """The fuzzy-tuned sliding laws' gain pass in lanes (control/sliding_lanes.py: the rule strengths, the grid
    sums, the centroid), both ways of reading the fuzzy system: once for a block whose members share it, and
    lane by lane otherwise.  Each lane's gain is K_min + (K_max - K_min) fuzzy.infer(...) of the scalar law,
    bit for bit, and NaN stays NaN, on 32 lanes with inputs:
    - from 0 to 1.5 times S_ref (clipped at 1), an exact zero and a NaN;
    - all below 0.1 or all above 0.9 of S_ref, so that the block's union of active supports is narrower than
      the universe at one end (the summed range is checked to be narrowed);
    - the same with output terms whose feet fall between the samples, on a universe of 103 samples (n mod 4 = 3).
    A member whose output terms differ makes its block read lane by lane (pack's flag)."""
    import numba

    from ridechaos.control import fuzzy
    from ridechaos.control import sliding_lanes as sl
    from ridechaos.control.closedloop import closed_loop
    from ridechaos.control.sliding_layout import CP_FUZZY, CP_K, CP_KMIN, CP_SDREF, CP_SREF

    @numba.njit
    def gain(L, y, F, Q):
        sl._fuzzy_grid(L, F, Q)
        sl._gain_pass(L, y, F, Q)

    def support(cp, x1, x2):
        """The union of the active output terms' supports over the lanes, as samples [k_lo, k_hi]."""
        n = int(cp[CP_FUZZY + fuzzy.F_N])
        o = CP_FUZZY + fuzzy.F_OUT
        lo, hi = 2.0, -1.0
        for a, b in zip(x1, x2):
            w = fuzzy.strengths(min(max(a, 0.0), 1.0), min(max(b, 0.0), 1.0), cp, CP_FUZZY)
            for q in range(5):
                if w[q] > 0.0:
                    lo, hi = min(lo, cp[o + 3 * q]), max(hi, cp[o + 3 * q + 2])
        return lo * (n - 1), hi * (n - 1), n

    L = 32
    other = {"control.fuzzy_output_mf": "0 0 0.3; 0.05 0.3 0.55; 0.3 0.5 0.7; 0.45 0.7 0.95; 0.7 1 1"}
    odd = {"control.fuzzy_universe": 103,
           "control.fuzzy_output_mf": "0 0 0.251; 0.053 0.3 0.553; 0.31 0.5 0.703; 0.449 0.7 0.951; 0.747 1 1"}
    rng = np.random.default_rng(7)
    narrowed = set()
    for base, bands in (({}, [(0.0, 1.5), (0.0, 0.1), (0.9, 1.5)]), (odd, [(0.0, 1.5), (0.0, 0.1), (0.9, 1.5)])):
        loops = [closed_loop(CFG.replace({"road.frequency": 2.0 + 0.1 * i} | base | (other if i == 5 else {})),
                             "fuzzy-sliding-delayed") for i in range(L)]
        X = np.concatenate([np.stack([getattr(lp.system, f) for lp in loops]) for f in ("p", "cp", "pn")], axis=1)
        Qm = sl.pack(X)
        assert Qm[:, -1].tolist() == [0.0 if i == 5 else 1.0 for i in range(L)]
        for (lo, hi), shared in [(band, sh) for band in bands for sh in (True, False)]:
            keep = [i for i in range(L) if i != 5] + [0] if shared else list(range(L))
            Q = np.ascontiguousarray(Qm[keep].T)
            cps = [loops[i].cp for i in keep]
            F = np.zeros((sl.N_FORCING, L))
            for c in range(2):
                sign = rng.choice([-1.0, 1.0], size=(2, L))
                F[sl.F_S + c] = sign[0] * rng.uniform(lo, hi, L) * Q[sl.LQ_CP + CP_SREF + c]
                F[sl.F_SDOT + c] = sign[1] * rng.uniform(lo, hi, L) * Q[sl.LQ_CP + CP_SDREF + c]
            if hi > 1.0 and lo == 0.0:
                F[sl.F_S, 3] = 0.0
                F[sl.F_SDOT + 1, 4] = np.nan
            gain(L, np.zeros((sl.N_STATES, L)), F, Q)
            for c in range(2):
                x1 = np.abs(F[sl.F_S + c]) / Q[sl.LQ_CP + CP_SREF + c]
                x2 = np.abs(F[sl.F_SDOT + c]) / Q[sl.LQ_CP + CP_SDREF + c]
                if shared and not np.isnan(x2).any():
                    klo, khi, n = support(cps[0], x1, x2)
                    if klo > 2.0 or khi < n - 3.0:
                        narrowed.add((n, lo))
                for l, cp in enumerate(cps):
                    out = fuzzy.infer(x1[l], x2[l], cp.copy(), CP_FUZZY, np.zeros(10))
                    want = cp[CP_KMIN + c] + (cp[CP_K + c] - cp[CP_KMIN + c]) * out
                    got = F[sl.F_K + c, l]
                    assert (np.isnan(want) and np.isnan(got)) or got == want, (base, lo, shared, l, c, got, want)
            if hi > 1.0 and lo == 0.0:
                assert np.isnan(F[sl.F_K + 1, 4]) and not np.isnan(F[sl.F_K, 4])
    # the narrowed sums were exercised at both ends and on both universes
    assert {(101, 0.0), (101, 0.9), (103, 0.0), (103, 0.9)} <= narrowed, narrowed


@pytest.mark.slow
def test_controlled_lanes_are_independent_of_block_and_threads():
    """A member of a controlled lane ensemble gives the same bits in another block or lane and on one thread."""
    import numba

    ups = [{"road.frequency": f, "road.amplitude": a} for f in (3.0, 3.8, 4.2) for a in (0.05, 0.08)]
    ref = _controlled_pair(ups, 8, 8)[0]
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        from ridechaos.control.ensemble import controlled_ensemble

        order = np.roll(np.arange(len(ups)), 3)
        got = controlled_ensemble(LANES, "pyragas", [ups[i] for i in order], on_periods=8, periods=8)
    finally:
        numba.set_num_threads(old)
    back = np.argsort(order)
    for k in ("codes", "strobe", "max_abs", "rms", "nonpositive", "converged"):
        np.testing.assert_array_equal(getattr(got, k)[back], getattr(ref, k), err_msg=k)


def test_controlled_kernel_choice(monkeypatch):
    """Which controlled loops run in lanes: a controller with a lane law, no actuator lag, the uncontrolled run as
    history, its module's optional lane_accepts(config) true; others fall back to the scalar loop, and a map says
    which."""
    from ridechaos.control import plugin
    from ridechaos.control.ensemble import _loop_lanes
    from ridechaos.control.closedloop import closed_loop
    from ridechaos.studies.maps import _kernel_description

    assert plugin.get("pyragas").lanes is not None and plugin.get("sliding-delayed").lanes is not None
    assert plugin.get("skyhook").lanes is not None and plugin.get("fuzzy-sliding-delayed").lanes is not None
    assert plugin.get("passive").lanes is not None and plugin.get("sliding").lanes is None
    lp = [closed_loop(CFG, "pyragas")]
    RP, rtag = lp[0].model.road.data[None], lp[0].model.road.rp[0]
    assert _loop_lanes(LANES, lp, 8, RP, rtag, 10.0) == lanes.lane_width()
    assert _loop_lanes(EXACT, lp, 8, RP, rtag, 10.0) is None
    assert _loop_lanes(LANES, lp, 10, RP, rtag, 10.0) is None  # an actuator lag's two states
    assert _loop_lanes(LANES, lp, 8, RP, rtag, 1e9) is None  # beyond the lanes' sincos
    lagged = LANES.replace({"control.actuator_bandwidth": 20.0})
    assert _kernel_description(LANES, "pyragas").startswith("lanes=")
    for ctl in ("sliding-delayed", "fuzzy-sliding-delayed", "fuzzy-sliding-ni"):
        assert _kernel_description(LANES, ctl).startswith("lanes=")
    for cfg, ctl in ((lagged, "pyragas"), (EXACT, "pyragas"), (LANES.replace({"control.history": "constant"}),
                                                                 "pyragas"), (lagged, "sliding-delayed"),
                     (EXACT, "fuzzy-sliding-delayed"), (LANES, "sliding")):
        assert _kernel_description(cfg, ctl) == "exact"
    ni = [closed_loop(CFG, "fuzzy-sliding-ni")]
    assert _loop_lanes(LANES, ni, ni[0].n, RP, rtag, 10.0) == lanes.lane_width()
    # a module's lane_accepts(config) keeps the scalar loop where its lane form is not the faster one
    monkeypatch.setattr(plugin.get("fuzzy-sliding-ni").module, "lane_accepts", lambda config: False, raising=False)
    assert _kernel_description(LANES, "fuzzy-sliding-ni") == "exact"
    assert _kernel_description(LANES, "fuzzy-sliding-delayed").startswith("lanes=")
    assert _loop_lanes(LANES, ni, ni[0].n, RP, rtag, 10.0) is None


def _ring(L, nbuf, count, n, h, rng):
    """A lane history ring of ``count`` uniform points pushed from t = 0 with steps h (L,) [s] (the oldest
    overwritten past nbuf), random states and derivatives; the tuple hist_eval_lanes reads."""
    HT, HY, HD = np.zeros((nbuf, L)), np.zeros((nbuf, n, L)), np.zeros((nbuf, n, L))
    pts_y, pts_d = rng.normal(size=(count, n, L)), rng.normal(size=(count, n, L))
    for j in range(count):
        HT[j % nbuf] = j * h
        HY[j % nbuf], HD[j % nbuf] = pts_y[j], pts_d[j]
    hconst = rng.normal(size=(n, L))
    hist = (HT, HY, HD, np.array([count], dtype=np.int64), np.zeros(L), 1.0 / h, hconst, np.empty(L))
    return hist, pts_y, pts_d, hconst


def _hermite_oracle(s, h, pts_y, pts_d, hconst):
    """y(s) lane by lane by the cubic Hermite formula on the stored step holding s (numpy, independent of the
    kernels), the constant history for s < 0."""
    n, L = pts_y.shape[1:]
    out = np.empty((n, L))
    for l in range(L):
        if s[l] < 0.0:
            out[:, l] = hconst[:, l]
            continue
        j = min(int(np.floor(s[l] / h[l] + 1e-6)), pts_y.shape[0] - 2)
        th = (s[l] - j * h[l]) / h[l]
        a = ((1 + 2 * th) * (1 - th) ** 2, th * (1 - th) ** 2 * h[l], th * th * (3 - 2 * th), th * th * (th - 1) * h[l])
        out[:, l] = (a[0] * pts_y[j, :, l] + a[1] * pts_d[j, :, l] + a[2] * pts_y[j + 1, :, l]
                     + a[3] * pts_d[j + 1, :, l])
    return out


def test_the_lanes_delayed_read_at_a_fixed_offset():
    """The controlled lanes' delayed read (integrate/lanes.hist_eval_lanes): with tau a whole number of every
    lane's step and the lanes in lockstep, the fixed-offset form reads the stored point at a whole step and the
    Hermite midpoint at a half step (no search, no division); any other case goes to the general read.  Both
    against the cubic Hermite formula in numpy to 1e-13 (rounding of the interpolation weights); which form
    reads is checked on _grid_read_lanes's answer: a delay 0.3 steps off, lanes a step apart, a time before the
    first point and one whose step is no longer kept take the general read."""
    from numba import njit

    @njit
    def probe(L, hist, t, tau, F):
        taken = lanes._grid_read_lanes(L, hist, t, tau, F, 0, 8)
        lanes.hist_eval_lanes(L, hist, t, tau, F, 0, 8)
        return taken

    L, nbuf, count = 4, 16, 40
    rng = np.random.default_rng(7)
    h = np.array([1e-3, 7.3e-4, 2.5e-3, 1.1e-3])
    hist, pts_y, pts_d, hconst = _ring(L, nbuf, count, 8, h, rng)
    F = np.empty((8, L))
    cases = []
    for step in (30, 33, 38):  # kept points: 24..39; the delay 5 steps
        for frac, grid in ((0.0, True), (0.5, True), (1.0, True), (0.3, False)):
            cases.append(((step + frac) * h, 5 * h, grid))
    cases.append(((33 + 0.5) * h, 5.3 * h, False))  # a delay off the grid
    cases.append(((33 + 0.5) * h, np.array([5, 6, 5, 5]) * h, False))  # lanes one step apart
    cases.append((np.full(L, 2.0) * h, 5 * h, False))  # before the first point: the constant history
    hit = 0
    for t, tau, grid in cases:
        F[:] = np.nan
        taken = probe(L, hist, t, tau, F)
        assert taken == grid, (t / h, tau / h)
        hit += taken
        want = _hermite_oracle(t - tau, h, pts_y, pts_d, hconst)
        np.testing.assert_allclose(F, want, rtol=0, atol=1e-13 * max(1.0, np.abs(want).max()))
    assert hit == 9
    # a time whose step fell out of the ring (24 is the oldest kept point): the general read's business
    assert not probe(L, hist, 20.5 * h + 5 * h, 5 * h, F)
    # an empty ring: nothing to read at a fixed offset
    empty = (hist[0], hist[1], hist[2], np.array([0], dtype=np.int64)) + hist[4:]
    assert not probe(L, empty, 30 * h, 5 * h, F)


def _compiled_signatures() -> set:
    """Every (dispatcher, signature) pair compiled or loaded so far in ridechaos's modules."""
    import sys

    from numba.core.registry import CPUDispatcher

    out = set()
    for name, mod in list(sys.modules.items()):
        if name.startswith("ridechaos"):
            for attr, v in vars(mod).items():
                if isinstance(v, CPUDispatcher):
                    out |= {(name, attr, str(s)) for s in v.signatures}
    return out


def test_the_member_count_does_not_compile_the_kernels_again():
    """A member count that is a whole number of lane blocks once passed read-only broadcasts through to the
    kernels (nothing to pad, so nothing copied): numba types those apart, and every map whose chunk filled its
    blocks compiled the lane ensemble and the twins a second time (22 s each here).  Runs with 5 and then 32
    members, with exponents, on both kernels: the second compiles nothing new."""
    for cfg in (LANES, EXACT):
        ensemble(cfg, [{"road.frequency": f} for f in np.linspace(2, 4, 5)], periods=2, lle_periods=2)
    before = _compiled_signatures()
    for cfg in (LANES, EXACT):
        ensemble(cfg, [{"road.frequency": f} for f in np.linspace(2, 4, 32)], periods=2, lle_periods=2)
    assert _compiled_signatures() - before == set()
