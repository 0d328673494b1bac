"""pytest plugin (``-p _compile_probe``): count numba's compilations during a test run.

Writes ``{"outer": n, "all": m, "compile_s": s}`` to ``$RIDECHAOS_COMPILE_PROBE`` at the end: the
outermost compilations (what a user waits for), every function compiled (specialisations, callees
included) and the seconds spent in the outermost ones.  Used by bench_compile.py (its families and --suite).
"""

from __future__ import annotations

import json
import os
import time

_stats = {"outer": 0, "all": 0, "compile_s": 0.0}
_depth = [0]
_t0 = [0.0]


def install() -> dict:
    """Start counting (numba ``numba:compile`` events: fired on cache misses only); returns the live counters."""
    from numba.core import event

    class _Listener(event.Listener):
        def on_start(self, ev):
            _stats["all"] += 1
            if _depth[0] == 0:
                _t0[0] = time.perf_counter()
            _depth[0] += 1

        def on_end(self, ev):
            _depth[0] -= 1
            if _depth[0] == 0:
                _stats["outer"] += 1
                _stats["compile_s"] += time.perf_counter() - _t0[0]

    event.register("numba:compile", _Listener())
    return _stats


def pytest_configure(config):
    install()


def pytest_unconfigure(config):
    path = os.environ.get("RIDECHAOS_COMPILE_PROBE")
    if path:
        with open(path, "w") as fh:
            json.dump(_stats, fh)
