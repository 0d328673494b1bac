"""Outputs checked before the work and results kept when writing fails (issue 19, points 1, 2 and 4).

Every writing command refuses an output it could not write *before* computing anything (one line naming
the path and the reason, exit 2); a write that fails at the end keeps the previous file intact, leaves no
partial file, puts the result in a recovery file whose path is printed, and exits 1.
"""

import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import ridechaos as rc
from ridechaos import outputs
from ridechaos.cli import main

SHORT_SIM = ["simulate", "--periods", "2", "--set", "solver.steps_per_period=40"]


def _chattr(flag: str, path: Path) -> bool:
    """Set an inode flag (``+i``, ``-i``, ``+a``...); False where the filesystem or the user cannot."""
    try:
        return subprocess.run(["chattr", flag, str(path)], capture_output=True).returncode == 0
    except OSError:
        return False


@pytest.fixture
def no_compute(monkeypatch):
    """Any computation reached makes the test fail: the refusal must come first."""
    import ridechaos.studies.maps as maps
    import ridechaos.analysis.sweep as sweep
    import ridechaos.control.closedloop as closedloop
    import ridechaos.report as report
    import ridechaos.simulation as simulation

    def boom(*a, **k):
        raise AssertionError("computed before the output was checked")

    for mod, name in ((simulation, "simulate"), (sweep, "sweep"), (closedloop, "simulate_controlled"),
                      (maps, "parameter_map"), (report, "reproduce")):
        monkeypatch.setattr(mod, name, boom)


def _one_error(capsys) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and not ln.startswith("compiling")]
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


@pytest.mark.parametrize("command", [
    SHORT_SIM, ["sweep"], ["control"], ["continue", "--start", "2", "--stop", "2.2"], ["lyapunov"],
    ["map", "--x", "road.frequency=3,4", "--y", "road.amplitude=0.05"], ["reproduce", "--quick"]])
def test_unwritable_outputs_are_refused_before_any_work(command, tmp_path, capsys, no_compute):
    """A folder that cannot be created (below a file; inside /proc), a pseudo filesystem, a device, a wrong
    suffix: exit 2 with one line naming the option and the path, and nothing computed."""
    a_file = tmp_path / "afile"
    a_file.write_text("x")
    opt = {"map": "--store", "reproduce": "--out"}.get(command[0], "--out")
    bad = [a_file / "sub" / "x.nc", Path("/proc/ridechaos/x.nc"), Path("/sys/x.nc")]
    if opt == "--out" and command[0] != "reproduce":
        bad += [Path("/dev/null"), tmp_path / "x.txt", tmp_path]
    for target in bad:
        if command[0] in ("map", "reproduce"):
            target = target.with_suffix("") if target.suffix else target
        rc_ = main(command + [opt, str(target)])
        line = _one_error(capsys)
        assert rc_ == 2, (target, line)
        assert opt in line and (str(target) in line or str(target.parent) in line or "/proc" in line
                                or str(a_file) in line), line
    if command[0] != "reproduce":  # a figure with a suffix matplotlib does not write
        extra = ["--store", str(tmp_path / "m.zarr")] if command[0] == "map" else []
        assert main(command + extra + ["--plot", str(tmp_path / "fig.nc")]) == 2
        assert "--plot" in _one_error(capsys)
        assert not (tmp_path / "m.zarr").exists()


def test_a_file_that_may_not_be_replaced_is_refused(tmp_path, capsys, no_compute):
    """An immutable or append-only existing output (chattr) cannot be replaced: refused up front."""
    out = tmp_path / "run.nc"
    out.write_bytes(b"previous")
    for flag, word in (("+i", "immutable"), ("+a", "append-only")):
        if not _chattr(flag, out):
            pytest.skip("chattr is not supported here (filesystem or privileges)")
        try:
            assert main(SHORT_SIM + ["--out", str(out)]) == 2
            line = _one_error(capsys)
            assert str(out) in line and word in line, line
        finally:
            _chattr("-" + flag[1:], out)
    assert out.read_bytes() == b"previous"


def test_outputs_that_would_not_fit_on_the_disk_are_refused(tmp_path, capsys, no_compute, monkeypatch):
    """The estimated size against the free space of the output's filesystem (and the file size limit)."""
    real = outputs.shutil.disk_usage
    monkeypatch.setattr(outputs.shutil, "disk_usage",
                        lambda p: real(p)._replace(free=100_000) if str(p).startswith(str(tmp_path)) else real(p))
    assert main(["simulate", "--periods", "2000", "--out", str(tmp_path / "big.nc")]) == 2
    line = _one_error(capsys)
    assert "--out" in line and "big.nc" in line and "free" in line, line
    assert main(["map", "--x", "road.frequency=1:6:3000", "--y", "road.amplitude=0.01:0.1:3000",
                 "--store", str(tmp_path / "m.zarr")]) == 2
    assert "--store" in _one_error(capsys)
    monkeypatch.undo()
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, hard))
    try:
        assert main(["simulate", "--periods", "200", "--out", str(tmp_path / "big.nc")]) == 2
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    assert "file size limit" in _one_error(capsys)


def test_degenerate_and_oversized_requests_are_refused(tmp_path, capsys, no_compute):
    """Empty or reversed ranges and grids that cannot fit: exit 2, one line naming the option."""
    cases = [
        (["continue", "--start", "3", "--stop", "3"], "--start/--stop"),
        (["sweep", "--set", "sweep.fmin=4", "--set", "sweep.fmax=4"], "sweep.fmax"),
        (["sweep", "--set", "sweep.fmin=5", "--set", "sweep.fmax=4"], "sweep.fmax"),
        (["map", "--x", "road.frequency=3:4:1", "--y", "road.amplitude=0.05", "--store", "m.zarr"], "--x"),
        (["map", "--x", "road.frequency=3:3:5", "--y", "road.amplitude=0.05", "--store", "m.zarr"], "--x"),
        (["map", "--x", "road.frequency=3,4", "--y", "road.amplitude=0.05,0.05", "--store", "m.zarr"], "--y"),
        (["map", "--x", "road.frequency=1:6:200000", "--y", "road.amplitude=0.01:0.1:200000", "--store", "m.zarr"],
         "--x/--y"),
        (["map", "--x", "road.frequency=1:6:400", "--y", "road.amplitude=0.01:0.1:400", "--chunk", "400",
          "--periods", "100000", "--store", "m.zarr"], "--periods"),
        (["stability", "--kv-heave", "1:1:3", "--kv-pitch", "0:1:2"], "--kv-heave"),
        (["stability", "--kv-heave", "0:1:1", "--kv-pitch", "0:1:2"], "--kv-heave"),
        (["stability", "--out", "g.nc"], "--out"),
        (["poincare", "--phase", "nan"], "--phase"),
        (["control", "--compare", "pyragas,pyragas"], "--compare"),
        (["map", "--x", "road.frequency=3,4", "--y", "road.amplitude=0.05", "--quantity", "regime,regime",
          "--store", "m.zarr"], "--quantity"),
    ]
    os.chdir(tmp_path)
    for argv, name in cases:
        assert main(argv) == 2, argv
        line = _one_error(capsys)
        assert name in line, (argv, line)
    assert not (tmp_path / "m.zarr").exists()


def test_a_write_failing_at_the_end_keeps_the_result(tmp_path, capsys, monkeypatch):
    """The output made immutable after the check (chattr +i meanwhile): the previous file is intact, no
    partial file is left, the result is written to a recovery file beside it and named, exit 1."""
    out = tmp_path / "run.nc"
    assert main(SHORT_SIM + ["--out", str(out)]) == 0
    previous = out.read_bytes()
    real_check = outputs.check_outputs

    def check_then_lock(targets):
        real_check(targets)
        if not _chattr("+i", out):
            pytest.skip("chattr is not supported here")

    monkeypatch.setattr(outputs, "check_outputs", check_then_lock)
    capsys.readouterr()
    try:
        code = main(SHORT_SIM + ["--set", "road.frequency=2.5", "--out", str(out)])
    finally:
        _chattr("-i", out)
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert out.read_bytes() == previous
    assert not list(tmp_path.glob(".*.part"))
    line = next(ln for ln in err.splitlines() if ln.startswith("error: could not write"))
    kept = Path(line.split("kept in ")[1])
    assert kept.parent == tmp_path and kept.exists()
    assert xr.open_dataset(kept, engine="h5netcdf").attrs["config_toml"].count("frequency = 2.5") == 1


def _tiny_tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    try:
        return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                              capture_output=True).returncode == 0
    except OSError:
        return False


def test_a_disk_filling_up_meanwhile_keeps_the_previous_file_and_the_result(tmp_path, capsys, monkeypatch):
    """A real ENOSPC on a tiny tmpfs filled after the check: the write fails part way; the previous output is
    intact, no ``.part`` file is left, the message says what happened, and the result goes to a temporary
    folder (beside it there is no room either)."""
    disk = tmp_path / "disk"
    if not _tiny_tmpfs(disk, "1m"):
        pytest.skip("cannot mount a tmpfs here (needs root and mount privileges)")
    try:
        out = disk / "run.nc"
        assert main(SHORT_SIM + ["--out", str(out)]) == 0
        previous = out.read_bytes()
        real_check = outputs.check_outputs

        def check_then_fill(targets):
            real_check(targets)
            free = outputs.shutil.disk_usage(disk).free
            (disk / "filler").write_bytes(b"\0" * max(free - 40_000, 0))

        monkeypatch.setattr(outputs, "check_outputs", check_then_fill)
        capsys.readouterr()
        code = main(SHORT_SIM + ["--set", "road.frequency=2.5", "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 1 and "Traceback" not in err, err
        assert out.read_bytes() == previous
        assert not [p for p in disk.iterdir() if p.name.endswith(".part")]
        line = next(ln for ln in err.splitlines() if ln.startswith("error: could not write"))
        assert "No space left on device" in line or "errno 28" in line.lower(), line
        kept = Path(line.split("kept in ")[1])
        assert not str(kept).startswith(str(disk)) and kept.exists()
        ds = xr.open_dataset(kept, engine="h5netcdf")
        assert ds.sizes["time"] > 10
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)


def test_a_file_size_limit_reached_during_the_write(tmp_path):
    """RLIMIT_FSIZE lowered after the check (a quota reached meanwhile), in a subprocess: every write past
    the limit fails with EFBIG; the previous file is intact, no ``.part`` is left, the message says the
    result could not be saved anywhere, exit 1, no traceback."""
    out = tmp_path / "run.nc"
    out.write_bytes(b"previous")
    script = f"""
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
from ridechaos import outputs
from ridechaos.cli import main
real = outputs.check_outputs
def check_then_limit(targets):
    real(targets)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20000, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
outputs.check_outputs = check_then_limit
sys.exit(main({SHORT_SIM + ['--out', str(out)]!r}))
"""
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600,
                       env=os.environ | {"TMPDIR": str(tmp_path)})
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    assert out.read_bytes() == b"previous"
    assert not list(tmp_path.glob(".*.part"))
    assert "could not write" in p.stderr and ("File too large" in p.stderr or "errno 27" in p.stderr.lower())


def test_a_damaged_sweep_checkpoint_is_detected_and_recomputed(tmp_path, capsys):
    """A checkpoint truncated on disk (or with one byte changed) is reported, removed, and the sweep starts
    over to the uninterrupted result; never silently used."""
    from ridechaos import _checkpoint
    from ridechaos.analysis.sweep import sweep

    cfg = rc.default_config().replace({"sweep.num": 6, "sweep.transient_periods": 3, "sweep.record_periods": 4,
                                       "solver.steps_per_period": 40})
    ref = sweep(cfg)
    ck = tmp_path / ".s.nc.checkpoint.npz"
    calls = {"n": 0}

    def interrupt(done, total):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt

    for damage in ("truncate", "flip"):
        calls["n"] = 0
        with pytest.raises(KeyboardInterrupt):
            sweep(cfg, checkpoint=str(ck), checkpoint_every_s=0.0, progress=interrupt)
        data = ck.read_bytes()
        if damage == "truncate":
            ck.write_bytes(data[: len(data) // 2])
        else:  # a byte inside a stored array (past the zip headers), CRC and digest both catch it
            b = bytearray(data)
            b[len(b) // 2] ^= 0xFF
            ck.write_bytes(bytes(b))
        capsys.readouterr()
        got = sweep(cfg, checkpoint=str(ck), checkpoint_every_s=0.0)
        assert "damaged" in capsys.readouterr().err
        assert not ck.exists()
        for name in ("max_abs", "rms", "strobe", "period"):
            np.testing.assert_array_equal(getattr(ref, name), getattr(got, name))
    assert _checkpoint.load(ck, "anything") is None


def test_a_report_stage_failing_to_write_stops_the_run_and_keeps_the_finished_stages(tmp_path, capsys,
                                                                                     monkeypatch):
    """A storage error inside a stage (ENOSPC) is not a failed stage among others: the run stops with one line
    saying what is kept and to rerun, exit 1; the finished stages are in the cache and the rerun reuses them."""
    import errno

    import ridechaos.report as report

    calls = []

    def first(ctx):
        calls.append("first")
        return {"success": True}

    def full(ctx):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(report, "STAGES", (("first", "a stage", first, False), ("second", "a full disk", full, False)))
    out = tmp_path / "r"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 1
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error")]
    assert len(err) == 1 and "No space left" in err[0] and "1 finished stages are kept" in err[0] and "rerun" in err[0]
    assert (out / ".cache" / "first.json").exists() and not (out / "summary.json").exists()
    monkeypatch.setattr(report, "STAGES", (("first", "a stage", first, False),))
    assert main(["reproduce", "--quick", "--out", str(out), "-q"]) == 0
    assert calls == ["first"]  # reused, not computed again


def test_the_checkpoint_is_kept_until_the_output_is_written(tmp_path, capsys, monkeypatch):
    """A finished run's checkpoint is removed only after its file is written: when the write fails (ENOSPC)
    the checkpoint stays beside the output, the rerun resumes from it, writes the file and removes it."""
    import errno
    import functools

    import ridechaos.io as rio
    import ridechaos.simulation as simulation

    monkeypatch.setattr(simulation, "simulate", functools.partial(simulation.simulate, checkpoint_every_s=0.0))
    out = tmp_path / "run.nc"
    ck = tmp_path / ".run.nc.checkpoint.npz"
    real = rio.write_netcdf

    def full_disk(ds, path, **kw):
        if Path(path) == out:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(ds, path, **kw)

    monkeypatch.setattr(rio, "write_netcdf", full_disk)
    argv = ["simulate", "--periods", "60000", "--stride", "200", "--set", "solver.steps_per_period=40", "--out",
            str(out)]  # several pieces of about 0.25 s, a checkpoint saved between them
    assert main(argv) == 1
    assert ck.exists() and not out.exists()
    assert "kept in" in capsys.readouterr().err
    monkeypatch.setattr(rio, "write_netcdf", real)
    assert main(argv) == 0
    assert "resumed from the checkpoint" in capsys.readouterr().err
    assert out.exists() and not ck.exists()


def test_a_symbolic_link_output_writes_the_file_it_points_to(tmp_path, capsys):
    """`--out latest.nc` where latest.nc links to a file: that file is replaced and the link kept."""
    target = tmp_path / "run1.nc"
    target.write_bytes(b"old")
    link = tmp_path / "latest.nc"
    link.symlink_to(target)
    assert main(SHORT_SIM + ["--out", str(link)]) == 0
    assert link.is_symlink() and target.stat().st_size > 1000
