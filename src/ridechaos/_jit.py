"""Compilation helpers: numba ``njit`` with the on-disk cache on, and the package source hash.

The stepping kernels take their system and observer as *tagged tuples*
(:mod:`ridechaos.integrate.plugins`): numba specialises and inlines them at
compile time, and the specialised kernel is cached on disk like any other
function.  :data:`SOURCE_HASH` (a hash of every source file of the package
that holds compiled code or registers plug-ins) is part of every tag of the
package's own plug-ins, so a changed kernel source can never reuse a stale
cached kernel, while an edit of pure-Python code (the CLI, the report, the
plots) keeps the compiled cache.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numba
from numba.core.errors import NumbaIRAssumptionWarning

from .io import code_digest

# numba's IR-inliner emits this internal "pedantic check" warning for the inlined road and plug-in code;
# it is not actionable for users (the kernels are checked against a C loop bit for bit).
warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)

__all__ = ["SOURCE_HASH", "njit"]


#: A source file that imports the compiler or these helpers, or registers a plug-in, may hold compiled code.
_COMPILED = re.compile(rb"^\s*(import numba|from numba|from \.+_jit import|@njit)|register_(system|observer)\(", re.M)


def _source_hash() -> str:
    """:func:`ridechaos.io.code_digest` of the files that may hold compiled code (pure Python cannot be inlined
    into a kernel), salted with the numba version."""
    return code_digest(Path(__file__).resolve().parent, select=_COMPILED.search, salt=numba.__version__)


SOURCE_HASH = _source_hash()


def njit(fn=None, **options):
    """``numba.njit`` with ``cache=True`` and ``error_model="numpy"`` (the package defaults).

    The NumPy error model makes a division by zero give inf or NaN, as in C, instead of
    raising: the kernels then report a non-finite state with its time (and skip the
    per-division zero test).
    """
    options.setdefault("cache", True)
    options.setdefault("error_model", "numpy")
    if fn is None:
        return lambda f: numba.njit(f, **options)
    return numba.njit(fn, **options)
