"""Compilation helpers: numba ``njit`` with the content-keyed disk cache, LLVM-level inlining, the package
source hash.

The stepping kernels take their system and observer as *tagged tuples*
(:mod:`ridechaos.integrate.plugins`): numba specialises them at compile time, and the specialised kernel is
cached on disk like any other function.  :data:`SOURCE_HASH` (a hash of every source file of the package
that holds compiled code or registers plug-ins) is part of every tag of the package's own plug-ins, so a
changed kernel source can never reuse a stale cached kernel; the cache folder itself is keyed by the same
files (:mod:`ridechaos._cache`).

Inlining.  ``njit(inline="always")`` in this package means *LLVM* inlining (the function gets LLVM's
``alwaysinline`` attribute, numba's ``forceinline``), not numba's IR-level inliner: numba then types and
lowers each helper once per signature and LLVM splices the machine-level code into the kernel, instead of
numba copying, re-typing and re-lowering the helper's IR into every call site of every kernel.  The
generated loop is the same (bit-identical results), and compiling it is several times faster
(docs/performance.md, compile times).  Helpers compiled this way run without numba's reference counting
(``_nrt=False``, as the kernels do): they may not allocate.

Distinct symbols across processes.  numba names a compiled function by its qualified name, an ABI tag
``v<uid>`` from a per-process counter that starts at 1, and its argument types, in which a record type (the
plug-in tags) is written by its per-process type number.  Two processes that compile *different*
specialisations of one kernel (the half car's system tag and the full car's) can therefore give them the very
same symbol, and a third process that loads both from the disk cache runs one for the other: seen 2026-12-24,
the full car's scalar ensemble ran the half car's kernel after the half car's entry was loaded, its last six
states left at zero (tests/test_jit_symbols.py; numba issue #10128 is the same class of fault for gufuncs).
:func:`_distinct_symbols` starts the counter at a random 48-bit number in every process (and again in a forked
child), so the symbols of compilations made by different processes differ.
"""

from __future__ import annotations

import itertools
import os
import secrets
import warnings

import numba
from numba.core.errors import NumbaIRAssumptionWarning

from . import _cache
from ._digest import compiled_sources_digest

# numba's IR-inliner emits this internal "pedantic check" warning for inlined user plug-in code;
# it is not actionable for users (the kernels are checked against a C loop bit for bit).
warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)

__all__ = ["SOURCE_HASH", "OVERLOAD_OPTIONS", "njit", "compiled_sources_digest"]


SOURCE_HASH = compiled_sources_digest()


def _distinct_symbols() -> None:
    """Start numba's function-identity counter (the ``v<uid>`` ABI tag of every compiled symbol) at a random
    48-bit number (module docstring)."""
    from numba.core.bytecode import FunctionIdentity

    FunctionIdentity._unique_ids = itertools.count(secrets.randbits(48) + 1)


_distinct_symbols()
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_distinct_symbols)

#: Options of the package's ``@overload`` dispatchers (``rhs_of``, ``observe_of``, ``road_eval``, ...): no
#: IR inlining; the implementation is a separate function that LLVM always inlines.
OVERLOAD_OPTIONS = {"inline": "never", "jit_options": {"forceinline": True, "_nrt": False, "fastmath": False}}


def njit(fn=None, **options):
    """``numba.njit`` with the package defaults: the content-keyed cache (``cache=True``,
    :mod:`ridechaos._cache`) and ``error_model="numpy"``; ``inline="always"`` becomes LLVM inlining.

    The NumPy error model makes a division by zero give inf or NaN, as in C, instead of
    raising: the kernels then report a non-finite state with its time (and skip the
    per-division zero test).  ``fastmath`` is always explicit (default off): numba would otherwise compile a
    function with the flags of whichever caller reached it first, and reuse that for all (tests/test_registers.py).
    """
    cache = options.pop("cache", True)
    options.setdefault("error_model", "numpy")
    # explicit, never inherited: numba compiles a callee that leaves fastmath unset with its first caller's
    # flags and keeps that compilation for every later caller (and in the disk cache), so a helper first
    # reached from an FMA-contracting kernel (lanes, registers) would change the exact kernels' last bits
    options.setdefault("fastmath", False)
    if options.get("inline") == "always":
        del options["inline"]
        options["forceinline"] = True
        options.setdefault("_nrt", False)

    def decorate(f):
        disp = numba.njit(f, **options)
        if cache:
            _cache.enable(disp)
        return disp

    return decorate if fn is None else decorate(fn)
