"""Long runs in pieces with checkpoints: an interrupted run resumes and ends bit-identical to one uninterrupted.

A :class:`Resumable` gathers every array a run mutates: for each integration (a :class:`Segment`) the state
``y``, the kernel's first stage ``k0`` and its position (step index, or t, h and the counts of an adaptive
run), every numpy array held by the system and observer tuples (walked recursively: recorder buffers, delay
histories, controller parameters and scratch, road caches), and the driver's own arrays (its ``phase`` and
whatever it registers with :meth:`Resumable.track`).  Between pieces it saves them through
:mod:`ridechaos._checkpoint` (atomically, with a checksum, at most every ``every_s`` seconds of wall time);
:meth:`Resumable.resume` puts a matching checkpoint's arrays back.

:func:`run_fixed` and :func:`run_adaptive` call :func:`~ridechaos.integrate.rk.integrate_fixed` /
:func:`~ridechaos.integrate.rk.integrate_adaptive` in pieces of about :data:`PIECE_SECONDS` of wall time.  A
fixed-step run continues by step index, an adaptive one from (t, y, the proposed step, the counts); the
first stage f(t, y) passes from piece to piece (``k0``), so the pieces never change the numerics, with or
without a checkpoint.  Ctrl-C is seen between pieces (KeyboardInterrupt) and leaves the last checkpoint.

A driver with several integrations (a transient, then a measurement; a loop switched on between two runs)
keeps ``phase``: work done before a saved phase is not redone, and its Python-side results must live in
tracked arrays.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _checkpoint
from .rk import STATUS_PAUSED, RunStatus, integrate_adaptive, integrate_fixed

__all__ = ["PIECE_SECONDS", "Resumable", "Segment", "run_adaptive", "run_fixed", "run_key", "state_arrays"]

#: A run goes in pieces of about PIECE_SECONDS of wall time: PIECE_FIRST_STEPS steps (adaptive: accepted
#: steps) first, then PIECE_MIN_STEPS to PIECE_MAX_STEPS.
PIECE_SECONDS = 0.25
PIECE_FIRST_STEPS = 1 << 14
PIECE_MIN_STEPS = 1 << 10
PIECE_MAX_STEPS = 1 << 24


def _walk(obj, path: str, out: list) -> None:
    if isinstance(obj, np.ndarray):
        out.append((path, obj))
    elif isinstance(obj, (tuple, list)):
        for i, x in enumerate(obj):
            _walk(x, f"{path}.{i}" if path else str(i), out)


def state_arrays(*objs) -> list[tuple[str, np.ndarray]]:
    """(path, array) of every writeable, non-empty numpy array in ``objs`` (tuples walked recursively, each
    array once): the mutable state a kernel's system and observer hold."""
    found: list = []
    _walk(list(objs), "", found)
    seen: set[int] = set()
    keep = []
    for path, a in found:
        if a.size == 0 or not a.flags.writeable or id(a) in seen:
            continue
        seen.add(id(a))
        keep.append((path, a))
    return keep


def run_key(*parts) -> str:
    """SHA-256 (hex) of everything that determines a run, the package version and the compiled code's hash
    (:data:`ridechaos._jit.SOURCE_HASH`): a checkpoint is used only by the same run.  Parts: None, bool,
    int, float (exact), str, numpy arrays (dtype, shape, bytes), objects with ``digest()`` (a Config),
    tuples and lists of these (a system tuple: its tag names the plug-in and its code)."""
    from .._jit import SOURCE_HASH
    from .._version import __version__

    h = hashlib.sha256(f"ridechaos {__version__} {SOURCE_HASH}\0".encode())

    def feed(x):
        if x is None or isinstance(x, (bool, str)):
            h.update(f"{type(x).__name__}:{x}\0".encode())
        elif isinstance(x, (int, np.integer)):
            h.update(f"int:{int(x)}\0".encode())
        elif isinstance(x, (float, np.floating)):
            h.update(f"float:{float(x).hex()}\0".encode())
        elif isinstance(x, np.ndarray):
            a = np.ascontiguousarray(x)
            h.update(f"array:{a.dtype.descr}:{a.shape}\0".encode())
            h.update(a.tobytes())
        elif isinstance(x, (tuple, list)):
            h.update(b"(")
            for e in x:
                feed(e)
            h.update(b")")
        elif callable(getattr(x, "digest", None)):
            h.update(f"{type(x).__name__}:{x.digest()}\0".encode())
        else:
            raise TypeError(f"run_key: cannot hash a {type(x).__name__}")

    for p in parts:
        feed(p)
    return h.hexdigest()


@dataclass
class Segment:
    """One integration of a resumable run: its system, observer, state ``y`` (updated in place), the first
    stage ``k0`` passed between pieces, ``pos`` (int64: steps done or accepted, rejected, k0 valid) and
    ``ft`` (float64: t [s] and the proposed step [s] of an adaptive run).  ``pos`` is zero between
    integrations: the next starts afresh (f evaluated again, as a new kernel call does)."""

    system: tuple
    ostate: tuple
    y: np.ndarray
    k0: np.ndarray
    pos: np.ndarray
    ft: np.ndarray


class Resumable:
    """The mutable state of a run and its checkpoint.

    Parameters
    ----------
    path : str or path, optional
        The checkpoint file; None: nothing is saved or read (the run still goes in pieces).
    key : str
        :func:`run_key` of the run's inputs; a checkpoint of another key is not used.
    every_s : float
        Least wall time [s] between saves (also at least ten times the last save's cost); <= 0 saves
        between every two pieces.
    """

    def __init__(self, path: str | os.PathLike | None = None, key: str = "", every_s: float = 2.0):
        self.path = None if path is None else Path(path)
        self.key = key
        self.every_s = float(every_s)
        self.arrays: dict[str, np.ndarray] = {}
        self._ids: set[int] = set()
        self.counters = np.zeros(1, dtype=np.int64)  # the driver's phase
        self.resumed = False
        self._last_save = _time.monotonic()
        self._save_cost = 0.0
        self.track("run", self.counters)

    @property
    def phase(self) -> int:
        """The driver's stage (0 at the start); a resumed run continues in the saved one."""
        return int(self.counters[0])

    @phase.setter
    def phase(self, value: int) -> None:
        self.counters[0] = value

    def track(self, name: str, *objs) -> None:
        """Add the arrays in ``objs`` (walked) to the saved state, under names ``name/path``; an array already
        tracked (the same object) is kept once.  Call before :meth:`resume`, in the same order every run."""
        for path, a in state_arrays(*objs):
            if id(a) in self._ids:
                continue
            full = f"{name}/{path}"
            if full in self.arrays:
                raise ValueError(f"the checkpoint already holds an array named {full!r}")
            self._ids.add(id(a))
            self.arrays[full] = a

    def segment(self, name: str, system: tuple, ostate: tuple, y: np.ndarray) -> Segment:
        """A tracked integration of ``system`` observed by ``ostate`` from the state ``y``."""
        if y.dtype != np.float64 or y.ndim != 1 or not y.flags.c_contiguous:
            raise ValueError("y: a C-contiguous float64 vector")
        seg = Segment(system, ostate, y, np.zeros_like(y), np.zeros(3, dtype=np.int64), np.zeros(2))
        self.track(name, y, seg.k0, seg.pos, seg.ft, system, ostate)
        return seg

    def resume(self) -> bool:
        """Put back the arrays of a checkpoint of this run (same key, same names, shapes and dtypes);
        True if it did.  A damaged checkpoint is reported and removed (:func:`ridechaos._checkpoint.load`)."""
        data = _checkpoint.load(self.path, self.key)
        if data is None:
            return False
        bad = sorted(set(data) ^ set(self.arrays))
        bad += [n for n, a in self.arrays.items()
                if n in data and (data[n].shape != a.shape or data[n].dtype != a.dtype)]
        if bad:
            print(f"warning: the checkpoint {self.path} does not fit this run ({', '.join(bad[:3])}); it is removed "
                  "and the run starts from the beginning", file=sys.stderr)
            _checkpoint.discard(self.path)
            return False
        for n, a in self.arrays.items():
            a[...] = data[n]
        self.resumed = True
        return True

    def maybe_save(self) -> None:
        """Save the state if the last save is old enough (``every_s``); only between pieces, where it is whole."""
        if self.path is None:
            return
        if self.every_s > 0 and _time.monotonic() - self._last_save <= max(self.every_s, 10 * self._save_cost):
            return
        self.save()

    def save(self) -> None:
        if self.path is None:
            return
        s0 = _time.perf_counter()
        _checkpoint.save(self.path, self.key, self.arrays)
        self._save_cost = _time.perf_counter() - s0
        self._last_save = _time.monotonic()

    def finish(self) -> None:
        """The run has ended (completed or failed for good): its checkpoint is removed."""
        _checkpoint.remove(self.path)


def _next_chunk(n: int, elapsed: float, piece_seconds, lo, hi) -> int:
    return int(min(max(n * piece_seconds / max(elapsed, 1e-9), lo), hi))


def run_fixed(seg: Segment, tableau, t0: float, h: float, nsteps: int, run: Resumable | None = None, *,
              integrate=None, piece_seconds=None, first_steps=None, min_steps=None, max_steps=None) -> RunStatus:
    """``nsteps`` fixed steps of ``h`` [s] from ``t0`` [s] in pieces, continued from ``seg.pos`` (a resumed
    run); the same status as one :func:`~ridechaos.integrate.rk.integrate_fixed` call.

    With ``run``, its checkpoint may be saved between pieces.  ``integrate`` and the piece sizes default to
    this module's (looked up at the call).
    """
    integrate = integrate_fixed if integrate is None else integrate
    ps = PIECE_SECONDS if piece_seconds is None else piece_seconds
    lo = PIECE_MIN_STEPS if min_steps is None else min_steps
    hi = PIECE_MAX_STEPS if max_steps is None else max_steps
    chunk = PIECE_FIRST_STEPS if first_steps is None else first_steps
    done = int(seg.pos[0])
    status = RunStatus(0, nsteps, t0 + nsteps * h, 0, "completed")
    while True:  # at least one call (nsteps = 0 evaluates f, as one kernel call does)
        n = min(chunk, nsteps - done)
        c0 = _time.perf_counter()
        st = integrate(seg.system, seg.ostate, tableau, seg.y, t0, h, n, step0=done, k0=seg.k0,
                       k0_given=bool(seg.pos[2]))
        done += st.steps
        seg.pos[0], seg.pos[2] = done, 1
        if st.code != 0:  # a failure is deterministic: a rerun would meet it again
            status = RunStatus(st.code, done, st.t_end, 0, st.message)
            break
        if done >= nsteps:
            break
        chunk = _next_chunk(n, _time.perf_counter() - c0, ps, lo, hi)
        if run is not None:
            run.maybe_save()
    seg.pos[:] = 0
    return status


def run_adaptive(seg: Segment, tableau, t0: float, t_end: float, *, rtol: float, atol: float, h_max: float,
                 max_steps: int, h0: float = 0.0, run: Resumable | None = None, integrate=None, piece_seconds=None,
                 first_steps=None, min_steps=None, max_piece_steps=None, control=None) -> RunStatus:
    """:func:`~ridechaos.integrate.rk.integrate_adaptive` from ``t0`` to ``t_end`` [s] in pieces of accepted
    steps, continued from ``seg.pos``/``seg.ft`` (a resumed run); bit-identical to one call, and the same
    status (``steps``/``rejected`` of the whole run).  ``max_steps`` bounds the whole run's accepted steps;
    ``control``: the step-size controller state (default standard), whose arrays a checkpointed run tracks."""
    integrate = integrate_adaptive if integrate is None else integrate
    ps = PIECE_SECONDS if piece_seconds is None else piece_seconds
    lo = PIECE_MIN_STEPS if min_steps is None else min_steps
    hi = PIECE_MAX_STEPS if max_piece_steps is None else max_piece_steps
    chunk = PIECE_FIRST_STEPS if first_steps is None else first_steps
    if seg.pos[2]:
        t, hn, acc, rej = float(seg.ft[0]), float(seg.ft[1]), int(seg.pos[0]), int(seg.pos[1])
    else:
        t, hn, acc, rej = float(t0), float(h0), 0, 0
    while True:
        c0 = _time.perf_counter()
        st = integrate(seg.system, seg.ostate, tableau, seg.y, t, t_end, rtol=rtol, atol=atol, h_max=h_max, h0=hn,
                       max_steps=max_steps, piece_steps=chunk, accepted0=acc, rejected0=rej, k0=seg.k0,
                       k0_given=bool(seg.pos[2]), control=control)
        n = st.steps - acc
        t, hn, acc, rej = st.t_end, st.h_next, st.steps, st.rejected
        if st.code != STATUS_PAUSED:
            break
        seg.pos[:] = acc, rej, 1
        seg.ft[:] = t, hn
        chunk = _next_chunk(max(n, 1), _time.perf_counter() - c0, ps, lo, hi)
        if run is not None:
            run.maybe_save()
    seg.pos[:] = 0
    seg.ft[:] = 0.0
    return RunStatus(st.code, acc, t, rej, st.message, hn)
