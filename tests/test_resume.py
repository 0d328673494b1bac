"""Long runs resume from a checkpoint bit-identically: adaptive simulate, lyapunov (variational and two-trajectory),
the controlled loop (simulate_controlled, closed_loop_lle).  Each case: the uninterrupted run; the same run
with a checkpoint, interrupted (KeyboardInterrupt) after some pieces, which leaves the checkpoint; the rerun
resumes from it (fewer kernel calls), equals the uninterrupted run bit for bit and removes the checkpoint.  A
checkpoint of other inputs is not used; a truncated one is reported and the run starts over."""

import shutil

import numpy as np
import pytest

import ridechaos as rc
import ridechaos.simulation as sim
from ridechaos.analysis.lyapunov import lyapunov
from ridechaos.control.closedloop import closed_loop_lle, simulate_controlled
from ridechaos.integrate import pieces
from ridechaos.integrate.rk import STATUS_PAUSED, integrate_adaptive


class Calls:
    """Counts the calls of ``module.name`` (their keyword arguments kept); raises KeyboardInterrupt at call
    ``stop`` (None: never)."""

    def __init__(self, monkeypatch, module, name, stop=None):
        self.real = getattr(module, name)
        self.stop = stop
        self.kw = []
        monkeypatch.setattr(module, name, self)

    def __call__(self, *args, **kw):
        self.kw.append(kw)
        if self.stop is not None and len(self.kw) == self.stop:
            raise KeyboardInterrupt
        return self.real(*args, **kw)

    def reset(self, stop=None):
        self.kw, self.stop = [], stop


@pytest.fixture
def small_pieces(monkeypatch):
    """Pieces of ``steps`` steps (adaptive: accepted steps) in every runner."""
    def set_(steps):
        for mod in (pieces, sim):
            monkeypatch.setattr(mod, "PIECE_SECONDS", 1e-12)
            monkeypatch.setattr(mod, "PIECE_FIRST_STEPS", steps)
            monkeypatch.setattr(mod, "PIECE_MIN_STEPS", steps)
    return set_


def interrupt_and_resume(run, calls: Calls, ck, stop: int):
    """``run(ck)`` interrupted at call ``stop``, then rerun to the end; returns (result, calls of the rerun)."""
    calls.reset(stop)
    with pytest.raises(KeyboardInterrupt):
        run(ck)
    assert ck.exists(), "the interrupted run leaves its checkpoint"
    calls.reset()
    res = run(ck)
    assert not ck.exists(), "the checkpoint is removed at the end"
    return res, len(calls.kw)


def same(a, b):
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)


def truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


# --- the kernel in pieces ------------------------------------------------------------------------


def test_adaptive_kernel_paused_and_continued_is_one_call(cfg):
    """integrate_adaptive paused every few accepted steps (t, y, h, counts and the FSAL stage carried on)
    equals one call bit for bit; the recomputed FSAL stage f(t, y) equals the carried one."""
    from ridechaos.integrate.observers import Recorder
    from ridechaos.integrate.tableau import DOPRI5
    from ridechaos.models.halfcar import HalfCar

    model = HalfCar.from_config(cfg)
    kw = dict(rtol=1e-8, atol=1e-10, h_max=0.01, max_steps=10**6)
    outs = []
    for piece in (0, 37):
        rec = Recorder(n_states=8, n_monitor=8, traj_t0=0.0, traj_dt=0.01, traj_count=201)
        y = np.zeros(8)
        k0 = np.zeros(8)
        t, h, acc, rej, given, paused = 0.0, 0.0, 0, 0, False, 0
        while True:
            st = integrate_adaptive(model.system, rec.state, DOPRI5, y, t, 2.0, h0=h, piece_steps=piece,
                                    accepted0=acc, rejected0=rej, k0=k0, k0_given=given, **kw)
            t, h, acc, rej, given = st.t_end, st.h_next, st.steps, st.rejected, True
            if st.code != STATUS_PAUSED:
                break
            paused += 1
            assert same(k0, _rhs(model, t, y))  # the carried FSAL stage is f(t, y), bit for bit
        assert st.code == 0 and (paused > 10) == (piece > 0)
        outs.append((y.copy(), rec.fp.copy(), st.steps, st.rejected))
    assert same(outs[0][0], outs[1][0]) and same(outs[0][1], outs[1][1]) and outs[0][2:] == outs[1][2:]


def _rhs(model, t, y):
    from ridechaos.control.closedloop import _eval_rhs

    out = np.empty(8)
    _eval_rhs(model.system, float(t), y.copy(), out)
    return out


# --- simulate, adaptive --------------------------------------------------------------------------


def test_adaptive_simulate_resumes(cfg, tmp_path, monkeypatch, small_pieces, capsys):
    c = cfg.replace({"solver.method": "dopri5"})
    ref = rc.simulate(c, periods=10, output_stride=3)
    small_pieces(200)
    calls = Calls(monkeypatch, sim, "integrate_adaptive")
    ck = tmp_path / "ck.npz"
    run = lambda path: rc.simulate(c, periods=10, output_stride=3, checkpoint=str(path), checkpoint_every_s=0)
    res, n = interrupt_and_resume(run, calls, ck, stop=4)
    assert calls.kw[0]["accepted0"] == res.resumed_at_step > 0 and calls.kw[0]["k0_given"]
    for a, b in ((res.time, ref.time), (res.states, ref.states), (res.outputs, ref.outputs),
                 (res.strobe_states, ref.strobe_states)):
        assert same(a, b)
    assert res.status.steps == ref.status.steps and res.status.rejected == ref.status.rejected
    assert res.max_abs == ref.max_abs and res.rms == ref.rms
    # a checkpoint of other inputs (another stride) is not used, and the run is right
    calls.reset(4)
    with pytest.raises(KeyboardInterrupt):
        run(ck)
    other_ck = tmp_path / "other.npz"
    shutil.copy(ck, other_ck)
    calls.reset()
    other = rc.simulate(c, periods=10, output_stride=4, checkpoint=str(other_ck), checkpoint_every_s=0)
    assert calls.kw[0]["accepted0"] == 0 and other.resumed_at_step == 0 and not other_ck.exists()
    assert same(other.states, rc.simulate(c, periods=10, output_stride=4).states)
    # a truncated checkpoint: reported, removed, the run starts over and is right
    truncate(ck)
    capsys.readouterr()
    calls.reset()
    again = run(ck)
    assert "damaged" in capsys.readouterr().err and again.resumed_at_step == 0 and calls.kw[0]["accepted0"] == 0
    assert same(again.states, ref.states) and not ck.exists()


# --- lyapunov ------------------------------------------------------------------------------------


@pytest.mark.parametrize("method,spectrum,stop,kernel", [("variational", True, 3, "exact"),
                                                         ("variational", False, 8, "exact"),
                                                         ("two-trajectory", False, 7, "exact"),
                                                         ("variational", True, 3, "fast"),
                                                         ("variational", False, 8, "fast"),
                                                         ("two-trajectory", False, 7, "fast")])
def test_lyapunov_resumes(cfg, tmp_path, monkeypatch, small_pieces, method, spectrum, stop, kernel):
    """Interrupted in the transient (stop 3 of 4 transient pieces) or in the renormalised run; on the reference
    kernel and on the register kernel (``fast``: the transient and the one-vector and pair measurements in
    registers, the spectrum's measurement on the reference)."""
    from ridechaos.analysis import lyapunov as ly

    cfg = cfg.replace({"solver.trajectory": kernel})
    kw = dict(spectrum=spectrum, transient_periods=5, periods=20, method=method)
    ref = lyapunov(cfg, **kw)
    assert ref.success
    small_pieces(500)
    calls = Calls(monkeypatch, ly, "integrate_registers") if kernel == "fast" else Calls(monkeypatch, pieces,
                                                                                          "integrate_fixed")
    ck = tmp_path / "ck.npz"
    run = lambda path: lyapunov(cfg, checkpoint=str(path), checkpoint_every_s=0, **kw)
    run(tmp_path / "count.npz")
    full = len(calls.kw)
    res, n = interrupt_and_resume(run, calls, ck, stop)
    assert n == full - (stop - 1)  # resumed after the last saved piece, not restarted
    assert res.success and res.method == ref.method
    for a, b in ((res.exponents, ref.exponents), (res.band, ref.band), (res.running, ref.running),
                 (res.running_time, ref.running_time)):
        assert same(a, b)


def test_lyapunov_checkpoint_of_other_inputs_or_truncated_is_not_used(cfg, tmp_path, monkeypatch, small_pieces,
                                                                     capsys):
    from ridechaos.analysis import lyapunov as ly

    kw = dict(transient_periods=5, periods=20)
    small_pieces(500)
    # a checkpoint of the register kernel (fast) is not resumed by the reference kernel: they round otherwise
    fast = Calls(monkeypatch, ly, "integrate_registers", stop=6)
    ck = tmp_path / "ck.npz"
    with pytest.raises(KeyboardInterrupt):
        lyapunov(cfg.replace({"solver.trajectory": "fast"}), checkpoint=str(ck), checkpoint_every_s=0, **kw)
    assert ck.exists()
    cfg = cfg.replace({"solver.trajectory": "exact"})
    calls = Calls(monkeypatch, pieces, "integrate_fixed")
    lyapunov(cfg, checkpoint=str(ck), checkpoint_every_s=0, **kw)
    assert calls.kw[0]["step0"] == 0 and not ck.exists() and len(fast.kw) == 6
    calls.reset(6)
    ck = tmp_path / "ck.npz"
    with pytest.raises(KeyboardInterrupt):
        lyapunov(cfg, checkpoint=str(ck), checkpoint_every_s=0, **kw)
    calls.reset()
    other = lyapunov(cfg, checkpoint=str(ck), checkpoint_every_s=0, transient_periods=5, periods=21)
    assert calls.kw[0]["step0"] == 0 and not ck.exists()
    assert same(other.exponents, lyapunov(cfg, transient_periods=5, periods=21).exponents)
    calls.reset(6)
    with pytest.raises(KeyboardInterrupt):
        lyapunov(cfg, checkpoint=str(ck), checkpoint_every_s=0, **kw)
    truncate(ck)
    capsys.readouterr()
    calls.reset()
    res = lyapunov(cfg, checkpoint=str(ck), checkpoint_every_s=0, **kw)
    assert "damaged" in capsys.readouterr().err and calls.kw[0]["step0"] == 0 and not ck.exists()
    assert same(res.running, lyapunov(cfg, **kw).running)


# --- the controlled loop -------------------------------------------------------------------------


def _same_run(a, b):
    for x, y in ((a.t, b.t), (a.y, b.y), (a.outputs, b.outputs), (a.strobe_t, b.strobe_t), (a.strobe_y, b.strobe_y)):
        assert same(x, y)
    assert a.status == b.status


@pytest.mark.parametrize("name,stop,kernel", [("pyragas", 3, "exact"), ("pyragas", 3, "fast"), ("pyragas", 7, "fast"),
                                              ("fuzzy-sliding-delayed", 7, "fast")])
def test_simulate_controlled_resumes(cfg, tmp_path, monkeypatch, small_pieces, name, stop, kernel):
    """Interrupted before the switch-on (pyragas, stop 3) or after it (pyragas in registers, stop 7;
    fuzzy-sliding-delayed: its internal states, switch-on errors and the history's force channels)."""
    import ridechaos.control.closedloop as cl

    cfg = cfg.replace({"solver.trajectory": kernel})
    kw = dict(on_periods=4, periods=6, metrics=False)
    ref = simulate_controlled(cfg, name, **kw)
    small_pieces(500)
    registers = kernel == "fast" and name == "pyragas"  # the loops with a register form (register_law)
    calls = Calls(monkeypatch, cl, "integrate_registers") if registers else Calls(monkeypatch, pieces, "integrate_fixed")
    ck = tmp_path / "ck.npz"
    run = lambda path: simulate_controlled(cfg, name, checkpoint=str(path), checkpoint_every_s=0, **kw)
    run(tmp_path / "count.npz")
    full = len(calls.kw)
    res, n = interrupt_and_resume(run, calls, ck, stop)
    assert n == full - (stop - 1)
    _same_run(res, ref)


def test_simulate_controlled_adaptive_resumes_and_ignores_other_or_damaged(cfg, tmp_path, monkeypatch,
                                                                          small_pieces, capsys):
    c = cfg.replace({"solver.method": "dopri5"})
    kw = dict(on_periods=3, periods=4, metrics=False)
    ref = simulate_controlled(c, "pyragas", **kw)
    small_pieces(150)
    calls = Calls(monkeypatch, pieces, "integrate_adaptive")
    ck = tmp_path / "ck.npz"
    run = lambda path, **o: simulate_controlled(c, "pyragas", checkpoint=str(path), checkpoint_every_s=0,
                                                **(kw | o))
    res, _ = interrupt_and_resume(run, calls, ck, stop=6)
    assert calls.kw[0]["k0_given"] and calls.kw[0]["accepted0"] > 0
    _same_run(res, ref)
    calls.reset(6)
    with pytest.raises(KeyboardInterrupt):
        run(ck)
    # a run of other inputs (more periods) does not take it
    calls.reset()
    other = run(ck, periods=5)
    assert calls.kw[0]["accepted0"] == 0 and not ck.exists()
    _same_run(other, simulate_controlled(c, "pyragas", **(kw | {"periods": 5})))
    calls.reset(6)
    with pytest.raises(KeyboardInterrupt):
        run(ck)
    truncate(ck)
    capsys.readouterr()
    calls.reset()
    again = run(ck)
    assert "damaged" in capsys.readouterr().err and calls.kw[0]["accepted0"] == 0
    _same_run(again, ref)


def test_closed_loop_lle_resumes(cfg, tmp_path, monkeypatch, small_pieces):
    """Interrupted in the transient and in the per-period loop of the two trajectories."""
    c = cfg.replace({"control.on_periods": 4})
    kw = dict(settle_periods=2, periods=4)
    ref = closed_loop_lle(c, "pyragas", **kw)
    assert np.isfinite(ref)
    small_pieces(500)
    calls = Calls(monkeypatch, pieces, "integrate_fixed")
    run = lambda path: closed_loop_lle(c, "pyragas", checkpoint=str(path), checkpoint_every_s=0, **kw)
    run(tmp_path / "count.npz")
    full = len(calls.kw)  # 4 transient pieces, then 2 per period
    for stop, saved in ((3, 2), (9, 8)):  # the checkpoint holds the calls before the last piece or period
        res, n = interrupt_and_resume(run, calls, tmp_path / f"ck{stop}.npz", stop)
        assert n == full - saved and res == ref


@pytest.mark.slow
@pytest.mark.parametrize("name", ["passive", "sliding-delayed", "skyhook", "lqr", "sliding", "ogy"])
def test_every_controller_resumes(tmp_path, monkeypatch, small_pieces, name):
    """The other controllers, interrupted after the switch-on.  OGY sets its input once per period (Python-side
    decisions, saved with the state) and resumes between periods, with the same active fraction and waiting
    time."""
    c = rc.default_config()
    if name in ("sliding", "ogy"):  # their target orbit is a UPO of the chaotic regime
        c = c.replace({"road.frequency": 4.2})
    kw = dict(on_periods=4, periods=10)
    ref = simulate_controlled(c, name, **kw)
    small_pieces(500)
    import ridechaos.control.closedloop as cl

    registers = name in ("passive", "skyhook", "lqr", "ogy")  # their register laws run on solver.trajectory = fast
    calls = Calls(monkeypatch, cl, "integrate_registers") if registers else Calls(monkeypatch, pieces,
                                                                                   "integrate_fixed")
    res, _ = interrupt_and_resume(lambda p: simulate_controlled(c, name, checkpoint=str(p), checkpoint_every_s=0,
                                                                **kw), calls, tmp_path / "ck.npz", stop=9)
    _same_run(res, ref)
    assert res.metrics.keys() == ref.metrics.keys()
    for k, v in ref.metrics.items():
        assert res.metrics[k] == v or (v != v and res.metrics[k] != res.metrics[k]), k
