"""Compiled symbols are distinct across processes (ridechaos._jit, "Distinct symbols across processes").

numba's symbol for a compiled function carries an ABI tag from a per-process counter (and record types by
their per-process number); with the counter starting at 1 everywhere, two processes compiling different
specialisations of one kernel gave them one symbol, and a process loading both from the disk cache ran the
half car's scalar ensemble kernel for the full car (2026-12-24).  The counter now starts at a random 48-bit
number in each process and in a forked child.
"""

import os
import subprocess
import sys

import pytest

import ridechaos._jit  # noqa: F401 - what every kernel module imports before it compiles anything

_SNIPPET = """
from ridechaos._jit import njit

@njit(cache=False)
def twice(x):
    return 2.0 * x

twice(1.0)
print(next(iter(twice.overloads.values())).fndesc.mangled_name)
"""


def test_two_processes_name_the_same_compilation_differently(tmp_path):
    """The same function compiled in two fresh processes: two symbols (on numba's own counter both would be
    ``..twiceB2v<k>..`` with the same k, a deterministic count of the compilations before it)."""
    env = dict(os.environ, RIDECHAOS_CACHE_DIR=str(tmp_path / "rc"), NUMBA_CACHE_DIR=str(tmp_path / "nc"))
    names = [subprocess.run([sys.executable, "-c", _SNIPPET], env=env, capture_output=True, text=True,
                            check=True).stdout.strip().splitlines()[-1] for _ in range(2)]
    assert all("twice" in n for n in names)
    assert names[0] != names[1]


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork only")
def test_a_forked_child_draws_its_own_counter():
    from numba.core.bytecode import FunctionIdentity

    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: its next identity number, then out without running the parent's cleanup
        os.close(r)
        os.write(w, str(next(FunctionIdentity._unique_ids)).encode())
        os._exit(0)
    os.close(w)
    child = int(os.read(r, 64).decode())
    os.close(r)
    os.waitpid(pid, 0)
    mine = next(FunctionIdentity._unique_ids)
    assert abs(child - mine) > 1000  # independent 48-bit starts, not the parent's sequence continued
