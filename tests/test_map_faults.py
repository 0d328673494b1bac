"""Faults of a map's disk and cluster (issue 19, points 3 and 4): a chunk damaged on disk is found and
recomputed on resume; one process writes a store at a time; a dask worker killed mid-map does not stop the
map; a lost scheduler ends in one line and exit 1, and a rerun resumes the store.  Each is compared with
an uninterrupted store value for value."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import ridechaos as rc
from ridechaos.studies.maps import parameter_map, parse_axis
from ridechaos.cli import main

pytestmark = pytest.mark.filterwarnings("ignore:Consolidated metadata")

X = "road.frequency=3.5:4.6:4"
Y = "road.amplitude=0.05:0.08:4"
QS = ("regime", "max_abs_x_b", "period")
CFG = {"solver.steps_per_period": 100}
ARGV = ["map", "--x", X, "--y", Y, "--quantity", ",".join(QS), "--chunk", "2", "--periods", "40",
        "--transient", "20", "--set", "solver.steps_per_period=100"]


def _map(store, **kw):
    return parameter_map(rc.default_config().replace(CFG), parse_axis(X, "--x"), parse_axis(Y, "--y"),
                         quantities=QS, store=store, chunk=2, periods=40, transient=20, **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return _map(tmp_path_factory.mktemp("ref") / "ref.zarr")


def _same(a, b):
    for v in (*QS, "done"):
        assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


def test_a_truncated_or_missing_chunk_is_recomputed_on_resume(tmp_path, reference, capsys):
    """A chunk file cut in half, one deleted, and a chunk whose values were written but not its digest (a
    worker killed between the two writes): the resume reports them and recomputes exactly those chunks; the
    store then equals the uninterrupted one."""
    import zarr

    store = tmp_path / "m.zarr"
    _map(store)
    cut = store / "max_abs_x_b" / "c" / "0" / "1"
    cut.write_bytes(cut.read_bytes()[: max(len(cut.read_bytes()) // 2, 1)])
    (store / "period" / "c" / "1" / "0").unlink()
    g = zarr.open_group(str(store), mode="r+")
    g["chunk_digest"][1, 1] = 0
    capsys.readouterr()
    got = _map(store)
    err = capsys.readouterr().err
    assert "3 chunk(s) damaged or half written" in err, err
    _same(reference, got)
    # a whole store resumes with nothing to do and says nothing
    _map(store)
    assert "damaged" not in capsys.readouterr().err


def test_a_second_map_on_the_same_store_is_refused_and_a_stale_lock_taken_over(tmp_path, capsys):
    """While one process holds the store's lock, a second `ridechaos map` on it exits 2 naming the owner's pid
    and host; a lock left by a process that died is taken over (said on stderr) and the map runs."""
    store = tmp_path / "m.zarr"
    lock = tmp_path / ".m.zarr.lock"
    holder = subprocess.Popen([sys.executable, "-c", f"""
import time
from ridechaos.outputs import exclusive
with exclusive({str(lock)!r}, "the map store", "--store"):
    print("held", flush=True)
    time.sleep(60)
"""], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(ARGV + ["--store", str(store)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"pid {holder.pid}" in err[0] and socket.gethostname() in err[0], err
        assert not store.exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder was killed: its lock file remains, naming a dead pid, but no process holds it
    assert lock.exists() and json.loads(lock.read_text())["pid"] == holder.pid
    assert main(ARGV + ["--store", str(store), "-q"]) == 0
    assert "stale lock" in capsys.readouterr().err
    assert not lock.exists()


def _done_chunks(store: Path) -> int:
    """Chunks whose digest is written (the last of a chunk's writes)."""
    d = store / "chunk_digest" / "c"
    return sum(1 for p in d.rglob("*") if p.is_file()) if d.exists() else 0


@pytest.mark.slow
def test_a_worker_killed_mid_map_does_not_stop_it(tmp_path, reference):
    """SIGKILL of a dask worker process while the map runs on a LocalCluster with process workers: dask
    reschedules its chunk (or the map resubmits it), the map completes and equals the uninterrupted store."""
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    killed = []
    try:
        pids = list(client.run(os.getpid).values())
        store = tmp_path / "m.zarr"
        res = {}

        def run():
            try:
                res["ds"] = _map(store, scheduler=cluster.scheduler_address)
            except BaseException as exc:  # noqa: BLE001 - reported by the assertion below
                res["exc"] = exc

        t = threading.Thread(target=run)
        t.start()
        deadline = time.time() + 300
        while _done_chunks(store) < 1 and time.time() < deadline and t.is_alive():
            time.sleep(0.05)
        assert _done_chunks(store) < 8, "the map finished before a worker could be killed"
        os.kill(pids[0], signal.SIGKILL)
        killed.append(pids[0])
        t.join(600)
        assert "exc" not in res, res.get("exc")
        _same(reference, res["ds"])
    finally:
        client.close()
        cluster.close()
    assert killed


def _start_scheduler(tmp_path):
    sf = tmp_path / "scheduler.json"
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--scheduler-file", str(sf),
                              "--port", "0", "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not sf.exists() and time.time() < deadline:
        time.sleep(0.1)
    time.sleep(0.5)
    addr = json.loads(sf.read_text())["address"]
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nworkers", "1",
                               "--nthreads", "1", "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    return sched, worker, addr


@pytest.mark.slow
def test_a_lost_scheduler_ends_in_one_line_and_a_rerun_resumes(tmp_path, reference):
    """The scheduler SIGKILLed while `ridechaos map --scheduler tcp://...` runs: one line naming the lost
    scheduler and what is kept, exit 1, no traceback; the rerun (in-process) resumes the store to the
    uninterrupted values."""
    import xarray as xr

    sched, worker, addr = _start_scheduler(tmp_path)
    store = tmp_path / "m.zarr"
    try:
        p = subprocess.Popen([sys.executable, "-m", "ridechaos.cli", *ARGV, "--store", str(store), "--scheduler", addr],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 300
        while _done_chunks(store) < 1 and time.time() < deadline and p.poll() is None:
            time.sleep(0.05)
        assert p.poll() is None and _done_chunks(store) < 8, "the map finished before the scheduler was lost"
        sched.send_signal(signal.SIGKILL)
        out, err = p.communicate(timeout=120)
    finally:
        for proc in (sched, worker):
            proc.kill()
            proc.wait()
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("compiling")]
    assert p.returncode == 1, err
    assert "Traceback" not in err and len(lines) == 1, err
    assert "scheduler" in lines[0] and "rerun" in lines[0] and str(store) in lines[0], lines
    time.sleep(1)  # the worker may finish the chunk it was writing before it is killed
    assert main(ARGV + ["--store", str(store), "-q"]) == 0
    _same(reference, xr.open_zarr(store))


def test_a_store_of_an_older_ridechaos_resumes_and_gains_its_digests(tmp_path, reference):
    """A store without ``chunk_digest`` (made before the digests) with one block not done: the resume trusts
    its done flags, adds the digests, computes the rest and equals the uninterrupted store."""
    import zarr

    store = tmp_path / "old.zarr"
    _map(store)
    g = zarr.open_group(str(store), mode="r+")
    del g["chunk_digest"]
    g["done"][0:2, 2:4] = 0
    zarr.consolidate_metadata(str(store))
    got = _map(store)
    _same(reference, got)
    assert int(got["chunk_digest"].values.min()) > 0


def test_the_digest_of_a_chunk_does_not_depend_on_the_sign_of_its_nans():
    """zarr reads every NaN of an all-NaN chunk back as its fill value's bit pattern; x86's inf - inf is -nan."""
    from ridechaos.studies.maps import _chunk_digest

    neg = np.array([np.copysign(np.nan, -1.0)])
    assert np.signbit(neg[0])
    assert _chunk_digest({"a": neg}) == _chunk_digest({"a": np.array([np.nan])})
    assert _chunk_digest({"a": np.array([1.0])}) != _chunk_digest({"a": np.array([np.nan])})


def test_a_malformed_lock_file_is_taken_over(tmp_path, capsys):
    """A lock file holding junk (no process holds it) does not stop the map, and never gives a traceback."""
    (tmp_path / ".m.zarr.lock").write_text("5")
    assert main(ARGV + ["--store", str(tmp_path / "m.zarr"), "-q"]) == 0
    assert "Traceback" not in capsys.readouterr().err
