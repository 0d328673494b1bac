"""The compiled-kernel cache, keyed by content: one folder per (compiled sources, numba, llvmlite, numpy, CPU).

numba's own disk cache puts a function's entries next to its source file (or under ``NUMBA_CACHE_DIR`` in a
folder named by the hash of the source's *path*), so a second clone, a second virtual environment, a
reinstall into another prefix or a CI run in a new folder starts cold even when the very same sources were
compiled a minute earlier.  Here every package kernel is stored in

    <root>/<key>/<module folder>/<function>-<line>.py311.{nbi,nbc}

where ``root`` is ``$RIDECHAOS_CACHE_DIR`` or the user cache folder (platformdirs), and ``key`` is the
SHA-256 of

* the contents of the package's compiled sources (:data:`ridechaos._jit.SOURCE_HASH`'s file selection:
  every file that imports numba or the ``_jit`` helpers, uses ``@njit`` or registers a plug-in), names
  included;
* the numba, llvmlite and numpy versions, the Python implementation and ABI;
* the CPU: LLVM's host CPU name and feature string (numba compiles for the host).

Any change of these gives a new folder, so an entry is never stale; old folders are listed by
``ridechaos cache info`` and removed by ``ridechaos cache clear``.

Safety, beyond numba's own (atomic renames of its files):

* every data file carries a magic word, the SHA-256 of its payload and the index key it was saved for; a
  truncated, corrupt or mismatched entry (two processes racing on the index) is detected when loaded,
  reported on stderr, removed and recompiled, never loaded;
* a corrupt index is reported, removed and rebuilt;
* saving (index read-modify-write, data write) holds an exclusive ``fcntl`` lock on the function's lock
  file, so two processes compiling the same kernel at once leave one valid entry each.

This builds on numba's cache classes (``numba.core.caching``), which are private: the versions it is
tested with are :data:`SUPPORTED_NUMBA`.  On any other numba version the package falls back to numba's own
``cache=True`` with one warning.
"""

from __future__ import annotations

import contextlib
import time
import hashlib
import inspect
import os
import pickle
import re
import shutil
import sys
import warnings
from pathlib import Path

import numba

__all__ = ["SUPPORTED_NUMBA", "CACHE_ENV", "supported", "cache_root", "cache_key", "cache_dir", "enable",
           "info", "clear", "watch_compilation"]

#: numba release series whose private caching classes this module is tested with.
SUPPORTED_NUMBA = ("0.68",)
#: Environment variable naming the cache root (default: the user cache folder).
CACHE_ENV = "RIDECHAOS_CACHE_DIR"

_PACKAGE = Path(__file__).resolve().parent
_MAGIC = b"RCNBC001"
_warned_fallback = False
_save_failed: list[str] = []


def supported(version: str | None = None) -> bool:
    """True when the numba ``version`` (default: the installed one) is one this cache is tested with."""
    v = numba.__version__ if version is None else version
    return any(v == s or v.startswith(s + ".") for s in SUPPORTED_NUMBA)


def cache_root() -> Path:
    """The cache root: ``$RIDECHAOS_CACHE_DIR`` if set and not empty, else the platform's user cache folder."""
    env = os.environ.get(CACHE_ENV, "").strip()
    if env:
        return Path(env).expanduser().absolute()  # a relative path names one folder, whatever the working folder
    import platformdirs

    return Path(platformdirs.user_cache_dir("ridechaos", appauthor=False))


def _cpu() -> str:
    from numba.core import config

    if config.CPU_NAME:  # NUMBA_CPU_NAME / NUMBA_CPU_FEATURES select the target instead of the host
        return f"{config.CPU_NAME}|{config.CPU_FEATURES or ''}"
    import llvmlite.binding as ll

    return f"{ll.get_host_cpu_name()}|{ll.get_host_cpu_features().flatten()}"


_KEY: str | None = None


#: numba settings (environment variables) that change the generated code.
_CODEGEN_SETTINGS = ("OPT", "BOUNDSCHECK", "FASTMATH", "DEBUGINFO_DEFAULT", "DISABLE_INTEL_SVML", "LOOP_VECTORIZE",
                     "SLP_VECTORIZE", "ENABLE_AVX", "DISABLE_JIT")

#: sha-256 of each compiled source as it was when the key was made (a file changed on disk after that, and
#: imported later by this process, must not be cached under the key).
_SNAPSHOT: dict[str, str] = {}


def _file_digest(path) -> str:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def key_parts() -> dict[str, str]:
    """What the cache key is made of (shown by ``ridechaos cache info``)."""
    import llvmlite
    import numpy
    from numba.core import config

    from ._digest import COMPILED as _COMPILED, compiled_sources_digest

    SOURCE_HASH = compiled_sources_digest()

    if not _SNAPSHOT:
        for path in sorted(_PACKAGE.rglob("*.py")):
            text = path.read_bytes()
            if _COMPILED.search(text):
                _SNAPSHOT[str(path.resolve())] = hashlib.sha256(text).hexdigest()
    codegen = ",".join(f"{k}={getattr(config, k, None)}" for k in _CODEGEN_SETTINGS)
    return {"compiled_sources": SOURCE_HASH, "numba": numba.__version__,
            "llvmlite": llvmlite.__version__, "numpy": numpy.__version__,
            "python": f"{sys.implementation.cache_tag}{getattr(sys, 'abiflags', '')}", "cpu": _cpu(),
            "numba_settings": codegen}


_TAINTED: list[str] = []
_CHECKED: dict[str, bool] = {}


def _unchanged_since_key(py_file: str) -> bool:
    """False (once reported) when ``py_file`` differs from its content when the key was made: this process
    then caches nothing more (its code is not the key's)."""
    cache_key()
    path = str(Path(py_file).resolve())
    same = _CHECKED.get(path)
    if same is None:
        try:
            same = _CHECKED[path] = _SNAPSHOT.get(path) == _file_digest(path)
        except OSError:
            same = False
    if not same and not _TAINTED:
        _TAINTED.append(path)
        print(f"ridechaos: {path} changed since this process made its cache key; kernels compiled from now on "
              "are not cached", file=sys.stderr, flush=True)
    return same and not _TAINTED


def cache_key() -> str:
    """First 20 hex digits of the SHA-256 of :func:`key_parts` (computed once per process)."""
    global _KEY
    if _KEY is None:
        h = hashlib.sha256()
        for k, v in sorted(key_parts().items()):
            h.update(f"{k}={v}\n".encode())
        _KEY = h.hexdigest()[:20]
    return _KEY


def cache_dir() -> Path:
    """The folder of this process's kernels: ``cache_root() / cache_key()``."""
    return cache_root() / cache_key()


def _report(msg: str) -> None:
    print(f"ridechaos: {msg}", file=sys.stderr, flush=True)


class CorruptEntry(Exception):
    """A cache file that fails its check (magic word, checksum, key)."""


def _pack(obj) -> bytes:
    from numba.core.serialize import dumps

    payload = dumps(obj)
    return _MAGIC + hashlib.sha256(payload).digest() + payload


def _unpack(blob: bytes, path) -> object:
    if len(blob) < len(_MAGIC) + 32 or not blob.startswith(_MAGIC):
        raise CorruptEntry(f"{path}: not a ridechaos cache file (truncated or foreign)")
    digest, payload = blob[len(_MAGIC):len(_MAGIC) + 32], blob[len(_MAGIC) + 32:]
    if hashlib.sha256(payload).digest() != digest:
        raise CorruptEntry(f"{path}: checksum mismatch (truncated or corrupt)")
    try:
        return pickle.loads(payload)
    except Exception as exc:  # a payload that passed its checksum but does not unpickle (another numba)
        raise CorruptEntry(f"{path}: cannot be read ({type(exc).__name__})") from exc


if supported():
    from numba.core import caching as _nc

    class ContentLocator(_nc._CacheLocator):
        """Locate the package's functions under :func:`cache_dir`, by module folder; stamp = the key."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            rel = Path(py_file).resolve().relative_to(_PACKAGE).parent
            self._cache_path = str(cache_dir().joinpath(*rel.parts)) if rel.parts else str(cache_dir())

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return cache_key()

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                Path(py_file).resolve().relative_to(_PACKAGE)
            except ValueError:
                return None
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                if os.path.isdir(self._cache_path) and os.access(self._cache_path, os.R_OK | os.X_OK):
                    return self  # a read-only, pre-warmed cache: loaded from, not saved to
                return None
            return self

    class _ContentImpl(_nc.CompileResultCacheImpl):
        _locator_classes = [ContentLocator]  # nothing else: numba's own locators get numba's own format

    class CheckedIndexDataCacheFile(_nc.IndexDataCacheFile):
        """numba's index + data files, with checksums, the key stored in each data file, and a save lock."""

        def _lock_path(self):
            return self._index_path + ".lock"

        @contextlib.contextmanager
        def _locked(self):
            try:
                import fcntl
            except ImportError:  # not POSIX: numba's atomic renames only
                yield
                return
            with open(self._lock_path(), "a+b") as fh:
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX)
                except OSError:  # a file system without flock (some NFS, Lustre): the stored-key check remains
                    yield
                    return
                try:
                    yield
                finally:
                    fcntl.flock(fh, fcntl.LOCK_UN)

        def save(self, key, data):
            with self._locked():
                try:
                    overloads = self._load_index()
                except CorruptEntry as exc:
                    _report(f"compiled-cache index corrupt, rebuilt ({exc})")
                    overloads = {}
                name = overloads.get(key)
                if name is None:
                    used = set(overloads.values())
                    i = 1
                    while self._data_name(i) in used:
                        i += 1
                    name = self._data_name(i)
                self._save_data(name, (key, data))  # data first: the index never names a missing file
                overloads[key] = name
                self._save_index(overloads)

        def load(self, key):
            name = self._load_index().get(key)
            if name is None:
                return None
            path = self._data_path(name)
            try:
                with open(path, "rb") as fh:
                    blob = fh.read()
            except OSError:  # removed meanwhile: a miss
                return None
            stored_key, data = _unpack(blob, path)
            if stored_key != key:
                raise CorruptEntry(f"{path}: holds another signature's kernel (a concurrent save)")
            return data

        def discard(self, key) -> None:
            """Remove the entry of ``key`` (its data file) and, if unreadable, the index."""
            with self._locked():
                try:
                    overloads = self._load_index()
                except CorruptEntry:
                    with contextlib.suppress(OSError):
                        os.unlink(self._index_path)
                    return
                name = overloads.pop(key, None)
                if name is not None:
                    with contextlib.suppress(OSError):
                        os.unlink(self._data_path(name))
                    self._save_index(overloads)

        def _load_index(self):
            try:
                with open(self._index_path, "rb") as fh:
                    blob = fh.read()
            except FileNotFoundError:
                return {}
            version, stamp, overloads = _unpack(blob, self._index_path)
            if version != self._version or stamp != self._source_stamp:
                return {}
            return overloads

        def _save_index(self, overloads):
            with self._open_for_write(self._index_path) as fh:
                fh.write(_pack((self._version, self._source_stamp, overloads)))

        def _save_data(self, name, data):
            with self._open_for_write(self._data_path(name)) as fh:
                fh.write(_pack(data))

    class GuardedFunctionCache(_nc.FunctionCache):
        """numba's own FunctionCache (its locators, its format) whose unreadable entry is reported and recompiled
        instead of raising (numba itself raises, e.g. on an index written by another tool)."""

        def load_overload(self, sig, target_context):
            try:
                return super().load_overload(sig, target_context)
            except (KeyboardInterrupt, SystemExit, MemoryError):
                raise
            except Exception as exc:
                _report(f"numba cache entry of {self._py_func.__qualname__} unusable, recompiling "
                        f"({type(exc).__name__}: {exc})")
                with contextlib.suppress(Exception):
                    self.flush()  # an empty index: the next save rewrites it
                return None

    class ContentFunctionCache(_nc.FunctionCache):
        """numba's FunctionCache on :class:`ContentLocator` and :class:`CheckedIndexDataCacheFile`; a bad entry
        is reported and recompiled instead of raising."""

        _impl_class = _ContentImpl

        def __init__(self, py_func):
            super().__init__(py_func)
            self._cache_file = CheckedIndexDataCacheFile(self._cache_path, self._impl.filename_base,
                                                         self._impl.locator.get_source_stamp())
            if not _unchanged_since_key(self._impl.locator._py_file):
                self.disable()

        def load_overload(self, sig, target_context):
            try:
                return super().load_overload(sig, target_context)
            except (KeyboardInterrupt, SystemExit, MemoryError):
                raise
            except Exception as exc:  # a truncated, corrupt or foreign entry: recompile, never crash
                why = str(exc) if isinstance(exc, CorruptEntry) else f"{type(exc).__name__}: {exc}"
                _report(f"compiled-cache entry of {self._py_func.__qualname__} unusable, recompiling ({why})")
                with contextlib.suppress(Exception):
                    self._cache_file.discard(self._index_key(sig, target_context.codegen()))
                return None

        def save_overload(self, sig, data):
            if _TAINTED:
                return
            try:
                super().save_overload(sig, data)
            except OSError as exc:  # a full or read-only disk costs a recompile next time, not this run
                if not _save_failed:
                    _save_failed.append(str(exc))
                    _report(f"could not save the compiled kernel {self._py_func.__qualname__} ({exc}); "
                            "compiled kernels are not kept")


def _fallback_warning(why: str) -> None:
    global _warned_fallback
    if not _warned_fallback:
        _warned_fallback = True
        warnings.warn(f"ridechaos: {why}; using numba's own cache (keyed by source path)", RuntimeWarning,
                      stacklevel=3)


def enable(dispatcher) -> None:
    """Turn the content-keyed cache on for a package ``dispatcher`` (numba's own cache on other numbas)."""
    if supported():
        try:
            Path(inspect.getfile(dispatcher.py_func)).resolve().relative_to(_PACKAGE)
        except (TypeError, ValueError):  # not the package's own code (a user's or a test's): numba's cache
            dispatcher._cache = GuardedFunctionCache(dispatcher.py_func)
            return
        try:
            dispatcher._cache = ContentFunctionCache(dispatcher.py_func)
            return
        except RuntimeError:  # numba: "no locator available" (the cache root can be neither made nor read)
            _fallback_warning(f"the cache folder under {cache_root()} cannot be created or read")
            dispatcher._cache = GuardedFunctionCache(dispatcher.py_func)
            return
    else:
        _fallback_warning(f"numba {numba.__version__} is not one the content-keyed cache is tested with "
                          f"({', '.join(SUPPORTED_NUMBA)})")
    dispatcher.enable_caching()


def _key_folders(root: Path) -> list[Path]:
    """The key folders under ``root`` (20 hex digits; nothing else there is touched)."""
    if not root.is_dir():
        return []
    return sorted(d for d in root.iterdir() if d.is_dir() and re.fullmatch(r"[0-9a-f]{20}", d.name))


def _entries(folder: Path) -> tuple[int, int]:
    n = size = 0
    for p in folder.rglob("*"):
        with contextlib.suppress(FileNotFoundError):  # numba's temporary files are renamed meanwhile
            if p.is_file():
                size += p.stat().st_size
                n += p.suffix == ".nbc"
    return n, size


def info() -> dict:
    """Location, key, size and entries of the cache, and the other (stale) keys under the root."""
    root = cache_root()
    here = root / cache_key()
    n, size = _entries(here) if here.is_dir() else (0, 0)
    others = []
    for d in _key_folders(root):
        if d.name != here.name:
            on, osize = _entries(d)
            others.append({"key": d.name, "entries": on, "bytes": osize})
    return {"root": str(root), "key": cache_key(), "folder": str(here), "entries": n, "bytes": size,
            "key_parts": key_parts(), "supported_numba": list(SUPPORTED_NUMBA), "numba_supported": supported(),
            "other_keys": others, "total_bytes": size + sum(o["bytes"] for o in others)}


def clear(stale_only: bool = False) -> int:
    """Remove the cache's key folders (``stale_only``: all but this process's key); returns the bytes freed."""
    freed = 0
    for d in _key_folders(cache_root()):
        if stale_only and d.name == cache_key():
            continue
        freed += _entries(d)[1]
        shutil.rmtree(d, ignore_errors=True)
    return freed


@contextlib.contextmanager
def watch_compilation(on_start=None, on_end=None):
    """Call ``on_start()`` when numba starts compiling a function that no cache holds, and ``on_end(seconds)``
    when that outermost compilation ends (nested compilations of its callees are part of it).  Loading
    from the disk cache triggers nothing.  Yields a dict with the total ``seconds`` and ``count`` of the
    outermost compilations."""
    from numba.core import event

    stats = {"seconds": 0.0, "count": 0}
    depth = [0]
    t0 = [0.0]

    class _Listener(event.Listener):
        def on_start(self, ev):
            if depth[0] == 0:
                t0[0] = time.perf_counter()
                if on_start is not None:
                    on_start()
            depth[0] += 1

        def on_end(self, ev):
            depth[0] -= 1
            if depth[0] == 0:
                dt = time.perf_counter() - t0[0]
                stats["seconds"] += dt
                stats["count"] += 1
                if on_end is not None:
                    on_end(dt)

    listener = _Listener()
    event.register("numba:compile", listener)
    try:
        yield stats
    finally:
        event.unregister("numba:compile", listener)
