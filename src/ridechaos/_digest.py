"""The source digest: which code wrote an output (finer than the version), and which compiled code a cached
kernel belongs to (:data:`ridechaos._jit.SOURCE_HASH`).  No dependency: the bottom of the package."""

from __future__ import annotations

import functools
import hashlib
import os
import re
from pathlib import Path

__all__ = ["COMPILED", "code_digest", "compiled_sources_digest"]

#: A source file that imports the compiler or the ``_jit`` helpers, or registers a plug-in, may hold compiled
#: code.
COMPILED = re.compile(rb"^\s*(import numba|from numba|from \.+_jit import|@njit)|register_(system|observer)\(", re.M)


def code_digest(root: str | os.PathLike | None = None, *, select=None, salt: str = "") -> str:
    """SHA-256 (first 16 hex digits) of ``salt`` and every ``.py`` file of the package below ``root`` (default:
    this installed package), names and contents: which code wrote an output, finer than the version.
    ``select(text: bytes) -> bool`` keeps only some files (the compiled ones: ``ridechaos._jit.SOURCE_HASH``)."""
    root = Path(__file__).resolve().parent if root is None else Path(root)
    h = hashlib.sha256(salt.encode())
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if select is not None and not select(text):
            continue
        h.update(str(path.relative_to(root)).encode())
        h.update(text)
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def compiled_sources_digest() -> str:
    """:func:`code_digest` of the files that may hold compiled code (pure Python cannot be compiled into a
    kernel), salted with the numba version: ``ridechaos._jit.SOURCE_HASH``, the key of the kernel cache."""
    import numba

    return code_digest(Path(__file__).resolve().parent, select=COMPILED.search, salt=numba.__version__)
