"""Compilation is said on stderr (never on stdout, never under --quiet), and `ridechaos warmup` leaves nothing to
compile for the command it warmed.  Each case starts from an empty temporary cache."""

import json
import os
import subprocess
import sys

import pytest

CLI = [sys.executable, "-m", "ridechaos.cli"]


def _run(args, cache, timeout=600):
    env = dict(os.environ, RIDECHAOS_CACHE_DIR=str(cache))
    env.pop("NUMBA_CACHE_DIR", None)
    return subprocess.run(CLI + args, env=env, capture_output=True, text=True, timeout=timeout)


def test_a_cold_command_says_it_compiles_and_a_warm_one_does_not(tmp_path):
    cache = tmp_path / "cache"
    cold = _run(["simulate", "--periods", "2", "--json"], cache)
    assert cold.returncode == 0, cold.stderr
    assert "compiling the kernels of `ridechaos simulate` (first run only" in cold.stderr
    assert str(cache) in cold.stderr
    assert json.loads(cold.stdout)["success"] is True  # stdout is the JSON alone
    warm = _run(["simulate", "--periods", "2", "--json"], cache)
    assert warm.returncode == 0 and "compiling" not in warm.stderr
    assert json.loads(warm.stdout) == json.loads(cold.stdout)


def test_quiet_says_nothing_while_compiling(tmp_path):
    r = _run(["-q", "simulate", "--periods", "2", "--json"], tmp_path / "cache")
    assert r.returncode == 0 and r.stderr == ""
    json.loads(r.stdout)


@pytest.mark.slow  # about 40-50 s cold: a whole warmup / a dask cluster (the default suite's budget)
def test_warmup_leaves_nothing_to_compile(tmp_path):
    cache = tmp_path / "cache"
    w = _run(["warmup", "simulate"], cache)
    assert w.returncode == 0, w.stderr
    assert "warmup simulate" in w.stderr and w.stdout == ""
    q = _run(["-q", "warmup", "simulate"], tmp_path / "cache2")
    assert q.returncode == 0 and q.stderr == "" and q.stdout == ""
    r = _run(["simulate", "--periods", "200", "--out", str(tmp_path / "x.nc"), "--json"], cache)
    assert r.returncode == 0, r.stderr
    assert "compiling" not in r.stderr


def test_warmup_refuses_an_unknown_command(tmp_path):
    r = _run(["warmup", "simulat"], tmp_path / "cache")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "simulat" in r.stderr


@pytest.mark.slow
def test_warmup_all_leaves_nothing_to_compile_for_control_and_map(tmp_path):
    cache = tmp_path / "cache"
    assert _run(["warmup", "--all"], cache, timeout=1800).returncode == 0
    for args in (["control", "--controller", "pyragas", "--json"],
                 ["control", "--controller", "fuzzy-sliding-delayed", "--no-lle", "--json"],
                 ["map", "--x", "road.frequency=3:4:3", "--y", "road.amplitude=0.05:0.08:3", "--periods", "16",
                  "--store", str(tmp_path / "m.zarr"), "--json"],
                 ["map", "--model", "fullcar", "--x", "road.frequency=3:4:3", "--y", "fullcar.track_phase=0:1:3",
                  "--periods", "16", "--quantity", "regime,max_abs_phi,lle", "--store", str(tmp_path / "f.zarr"),
                  "--json"]):
        r = _run(args, cache)
        assert r.returncode in (0, 1), r.stderr
        assert "compiling" not in r.stderr, (args, r.stderr)


@pytest.mark.slow  # about 40-50 s cold: a whole warmup / a dask cluster (the default suite's budget)
def test_dask_workers_read_the_same_cache(tmp_path):
    """`map --scheduler processes` after an in-process map: the worker processes load every kernel from the
    cache the first map filled (no file of the cache is added or rewritten)."""
    pytest.importorskip("dask.distributed")
    cache = tmp_path / "cache"
    args = ["map", "--x", "road.frequency=3:4:2", "--y", "road.amplitude=0.05:0.08:2", "--periods", "16",
            "--transient", "1", "--chunk", "1"]
    first = _run(args + ["--store", str(tmp_path / "a.zarr"), "--json"], cache)
    assert first.returncode == 0, first.stderr
    before = {p: p.stat().st_mtime_ns for p in cache.rglob("*") if p.suffix in (".nbi", ".nbc")}
    assert before
    second = _run(args + ["--store", str(tmp_path / "b.zarr"), "--scheduler", "processes", "--json"], cache)
    assert second.returncode == 0, second.stderr
    after = {p: p.stat().st_mtime_ns for p in cache.rglob("*") if p.suffix in (".nbi", ".nbc")}
    assert after == before
    assert json.loads(second.stdout)["regime_counts"] == json.loads(first.stdout)["regime_counts"]
