"""The content-keyed kernel cache (ridechaos._cache): reuse across clones, never stale, safe under races and
corruption, numba-version fallback, and the ``ridechaos cache`` command.  Every case uses a temporary cache."""

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numba
import pytest

import ridechaos
from ridechaos import _cache

PKG = Path(ridechaos.__file__).resolve().parent

#: Compiles (or loads) one small package kernel, calls it, and prints what numba did as JSON.
PROBE = """
import json, sys
import numpy as np
from numba.core import event
compiled = []
class L(event.Listener):
    def on_start(self, ev): compiled.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev): pass
event.register("numba:compile", L())
from ridechaos.integrate.rk import dense_eval
from ridechaos.integrate.tableau import RK4
from ridechaos import _cache
import os
y0 = np.array([1.0, 2.0]).astype(os.environ.get("PROBE_DTYPE", "float64")); K = np.ones((5, 2)); out = np.empty(2)
dense_eval(0.5, 0.1, y0, K, RK4.P, out)
print(json.dumps({"compiled": compiled, "out": out.tolist(), "hits": sum(dense_eval.stats.cache_hits.values()),
                  "key": _cache.cache_key(), "folder": str(_cache.cache_dir()), "file": __import__("ridechaos").__file__}))
"""


def _clone(tmp_path: Path, name: str) -> Path:
    """A copy of the installed package's sources in a new folder (a second clone / venv / reinstall)."""
    dst = tmp_path / name
    shutil.copytree(PKG, dst / "ridechaos", ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _probe(src: Path, cache: Path, code: str = PROBE) -> tuple[dict, str]:
    env = dict(os.environ, PYTHONPATH=str(src), RIDECHAOS_CACHE_DIR=str(cache))
    env.pop("NUMBA_CACHE_DIR", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300,
                       cwd=src)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1]), r.stderr


def test_second_clone_in_another_folder_reuses_the_kernels(tmp_path):
    cache = tmp_path / "cache"
    a, b = _clone(tmp_path, "clone_a"), _clone(tmp_path, "clone_b")
    first, _ = _probe(a, cache)
    assert first["file"].startswith(str(a)) and "dense_eval" in first["compiled"] and first["hits"] == 0
    second, err = _probe(b, cache)
    assert second["file"].startswith(str(b))
    assert second["compiled"] == [] and second["hits"] == 1, "the same sources in another folder must hit"
    assert second["key"] == first["key"] and second["out"] == first["out"]
    assert "unusable" not in err
    assert Path(first["folder"]).parent == cache


def test_a_changed_compiled_source_recompiles(tmp_path):
    cache = tmp_path / "cache"
    a, b = _clone(tmp_path, "a"), _clone(tmp_path, "b")
    first, _ = _probe(a, cache)
    rk = b / "ridechaos" / "integrate" / "rk.py"
    rk.write_text(rk.read_text() + "\n# an edit of a compiled source\n")
    second, _ = _probe(b, cache)
    assert second["key"] != first["key"]
    assert "dense_eval" in second["compiled"] and second["hits"] == 0
    # an edit of a pure-Python module (the CLI) keeps the key
    c = _clone(tmp_path, "c")
    cli = c / "ridechaos" / "cli" / "commands.py"
    cli.write_text(cli.read_text() + "\n# an edit of the CLI\n")
    third, _ = _probe(c, cache)
    assert third["key"] == first["key"] and third["compiled"] == []


def test_the_key_follows_numba_llvmlite_numpy_and_the_cpu(monkeypatch):
    base = _cache.key_parts()
    assert set(base) >= {"compiled_sources", "numba", "llvmlite", "numpy", "python", "cpu"}
    monkeypatch.setattr(_cache, "_KEY", None)
    k0 = _cache.cache_key()
    from numba.core import config

    monkeypatch.setattr(config, "BOUNDSCHECK", 1)  # NUMBA_BOUNDSCHECK=1 generates other code
    assert _cache.key_parts()["numba_settings"] != base["numba_settings"]
    monkeypatch.setattr(config, "BOUNDSCHECK", None)
    for part, value in (("numba", "0.0.1"), ("llvmlite", "0.0.1"), ("numpy", "0.0.1"), ("cpu", "other|+x")):
        monkeypatch.setattr(_cache, "key_parts", lambda part=part, value=value: {**base, part: value})
        monkeypatch.setattr(_cache, "_KEY", None)
        assert _cache.cache_key() != k0, part
    monkeypatch.setattr(_cache, "_KEY", None)


@pytest.mark.parametrize("dtypes", [("float64",) * 3, ("float64", "float32", "int64", "int32")])
def test_processes_compiling_at_once_leave_one_valid_entry_each(tmp_path, dtypes):
    """Processes saving the same signature at once leave one entry; saving different signatures of one
    function at once (the index's read-modify-write, under the lock) leave every one valid."""
    cache = tmp_path / "cache"
    src = _clone(tmp_path, "src")
    procs = [subprocess.Popen([sys.executable, "-c", PROBE], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              cwd=src, env=dict(os.environ, PYTHONPATH=str(src), RIDECHAOS_CACHE_DIR=str(cache),
                                                PROBE_DTYPE=d)) for d in dtypes]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    results = [json.loads(o[0].strip().splitlines()[-1]) for o in outs]
    assert len({json.dumps(r["out"]) for r in results}) == 1
    data = list(Path(results[0]["folder"]).rglob("rk.dense_eval-*.nbc"))
    assert len(data) == len(set(dtypes)), data
    for d in set(dtypes):
        env = dict(os.environ, PYTHONPATH=str(src), RIDECHAOS_CACHE_DIR=str(cache), PROBE_DTYPE=d)
        r = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=300, cwd=src)
        again = json.loads(r.stdout.strip().splitlines()[-1])
        assert again["compiled"] == [] and again["hits"] == 1 and "unusable" not in r.stderr, (d, r.stderr)


def test_a_source_changed_after_the_key_was_made_is_not_cached(tmp_path):
    """A process that made its key, then imports a compiled module edited on disk meanwhile, must not store
    that module's kernels under the key (a later process with the original sources would load them)."""
    cache = tmp_path / "cache"
    src = _clone(tmp_path, "src")
    rk = src / "ridechaos" / "integrate" / "rk.py"
    original = rk.read_text()
    # the key is made here, rk.py not yet imported
    edit = ("import pathlib, ridechaos._cache\nridechaos._cache.cache_key()\n"
            f"p = pathlib.Path({str(rk)!r}); p.write_text(p.read_text().replace('out[m] = 0.0', 'out[m] = 0.25'))\n")
    tainted, err = _probe(src, cache, edit + PROBE)
    assert "changed since this process made its cache key" in err
    assert tainted["out"] != [1.05, 2.05]  # the edited code ran
    rk.write_text(original)
    clean, _ = _probe(src, cache)
    assert clean["key"] == tainted["key"]
    assert clean["out"] == pytest.approx([1.05, 2.05], abs=1e-12) and "dense_eval" in clean["compiled"]


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage_index"])
def test_a_corrupt_entry_is_reported_and_recompiled(tmp_path, damage):
    cache = tmp_path / "cache"
    src = _clone(tmp_path, "src")
    first, _ = _probe(src, cache)
    folder = Path(first["folder"])
    nbc = next(folder.rglob("rk.dense_eval-*.nbc"))
    nbi = next(folder.rglob("rk.dense_eval-*.nbi"))
    if damage == "truncate":
        nbc.write_bytes(nbc.read_bytes()[: nbc.stat().st_size // 2])
    elif damage == "flip":
        blob = bytearray(nbc.read_bytes())
        blob[len(blob) // 2] ^= 0xFF
        nbc.write_bytes(bytes(blob))
    else:
        nbi.write_bytes(b"not an index")
    second, err = _probe(src, cache)
    assert "unusable" in err or "corrupt" in err, err
    assert "dense_eval" in second["compiled"] and second["out"] == first["out"]
    third, err3 = _probe(src, cache)  # the recompiled entry is valid again
    assert third["compiled"] == [] and third["hits"] == 1 and err3.strip() == ""


def test_an_entry_saved_for_another_key_is_never_loaded(tmp_path):
    """A data file holding another signature's kernel (a lost race on the index) is a miss, not a wrong kernel."""
    cache = tmp_path / "cache"
    src = _clone(tmp_path, "src")
    first, _ = _probe(src, cache)
    nbc = next(Path(first["folder"]).rglob("rk.dense_eval-*.nbc"))
    key, data = _cache._unpack(nbc.read_bytes(), nbc)
    nbc.write_bytes(_cache._pack((("another", "key"), data)))
    second, err = _probe(src, cache)
    assert "another signature" in err and "dense_eval" in second["compiled"]


def test_unsupported_numba_falls_back_with_a_warning(monkeypatch):
    assert _cache.supported(numba.__version__) is (numba.__version__.rsplit(".", 1)[0] in _cache.SUPPORTED_NUMBA)
    assert not _cache.supported("0.1.0") and not _cache.supported("0.680.0")
    monkeypatch.setattr(_cache, "supported", lambda version=None: False)
    monkeypatch.setattr(_cache, "_warned_fallback", False)

    def f(x):
        return x + 1

    disp = numba.njit(f)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        _cache.enable(disp)
    assert any("numba's own cache" in str(x.message) for x in w)
    from numba.core.caching import FunctionCache

    assert type(disp._cache) is FunctionCache


def test_cache_command_info_and_clear(tmp_path):
    cache = tmp_path / "cache"
    src = _clone(tmp_path, "src")
    first, _ = _probe(src, cache)
    (cache / "0123456789abcdef0123").mkdir()  # a stale key folder
    (cache / "keep-me").mkdir()  # not a key folder: never touched
    env = dict(os.environ, RIDECHAOS_CACHE_DIR=str(cache))
    cmd = [sys.executable, "-m", "ridechaos.cli", "cache"]
    # the probe ran from a copy: same compiled sources, so the installed package has the same key
    r = subprocess.run(cmd + ["info", "--json"], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["root"] == str(cache) and info["key"] == first["key"] and info["entries"] >= 1
    assert info["bytes"] > 0 and [o["key"] for o in info["other_keys"]] == ["0123456789abcdef0123"]
    r = subprocess.run(cmd + ["info"], env=env, capture_output=True, text=True, timeout=120)
    assert str(cache) in r.stdout and first["key"] in r.stdout
    r = subprocess.run(cmd + ["clear"], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "removed" in r.stdout
    assert not Path(first["folder"]).exists() and not (cache / "0123456789abcdef0123").exists()
    assert (cache / "keep-me").is_dir()


def test_an_unwritable_cache_root_falls_back_to_numbas_cache_with_a_warning(tmp_path):
    src = _clone(tmp_path, "src")
    env = dict(os.environ, PYTHONPATH=str(src), RIDECHAOS_CACHE_DIR="/proc/ridechaos-cache")
    env.pop("NUMBA_CACHE_DIR", None)
    r = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=300, cwd=src)
    assert r.returncode == 0, r.stderr
    assert "cannot be created or read" in r.stderr and "numba's own cache" in r.stderr
    # numba's own locator (the clone's __pycache__) holds numba's own format, which any numba can read
    fallback = list((src / "ridechaos" / "integrate" / "__pycache__").glob("rk.dense_eval-*.nbc"))
    assert fallback and not fallback[0].read_bytes().startswith(_cache._MAGIC)
    # the dense output's weights sum to theta, so with every stage slope 1: y0 + h theta = y0 + 0.05
    assert json.loads(r.stdout.strip().splitlines()[-1])["out"] == pytest.approx([1.05, 2.05], abs=1e-12)


def test_a_users_function_uses_numbas_cache_and_survives_a_corrupt_entry(tmp_path):
    """Functions outside the package decorated with ridechaos._jit.njit use numba's own cache (its locator,
    its format); an unreadable index there is reported and recompiled, not a crash (numba itself raises)."""
    mod = tmp_path / "usermod.py"
    mod.write_text("from ridechaos._jit import njit\n\n@njit\ndef twice(x):\n    return 2.0 * x\n")
    code = "import usermod, json; print(json.dumps(usermod.twice(1.5)))"
    env = dict(os.environ, PYTHONPATH=str(tmp_path), RIDECHAOS_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("NUMBA_CACHE_DIR", None)

    def run():
        r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300,
                           cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout), r.stderr

    assert run()[0] == 3.0
    index = next((tmp_path / "__pycache__").glob("usermod.twice-*.nbi"))
    assert not index.read_bytes().startswith(_cache._MAGIC)  # numba's format
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").rglob("usermod*"))
    index.write_bytes(b"\x80garbage")
    value, err = run()
    assert value == 3.0 and "unusable, recompiling" in err
    value, err = run()  # rewritten: valid again
    assert value == 3.0 and err.strip() == ""
