"""Outputs stay identical through refactoring: a fixed set of commands, their NetCDF/Zarr variables digested.

Each command of :data:`COMMANDS` runs once (in one subprocess, through ``ridechaos.cli.main``) and every
data variable and coordinate of what it writes is digested (SHA-256 of dtype, shape and bytes; attributes,
which carry provenance and times, are left out).  The reference digests were recorded with the code of
commit 8c6fac0 (before the layouts, the controller registry and the road plug-ins of issue 23) on this
project's CI machine (x86-64, numba 0.68, numpy 2.4); a change of compiler, numba or libm may change the last
bits, and then the digests are recorded again (``python tests/test_golden.py --record``) with the reason named
in the commit.

Intended differences since the recording: the two fuzzy controllers' runs (``control_fuzzy-sliding-delayed``,
``control_fuzzy-sliding-ni``), recorded again on 2026-12-24: the fuzzy inference sums its grid from a
membership table in another order (:mod:`ridechaos.control.fuzzy`), the same integral to round-off; their 31
changed variables each differ from the former by at most 8.8e-15 of their max |.|, every other command is
unchanged.  The commands name the exact kernels (``solver.ensemble``, ``solver.trajectory``), which the defaults
are not since issue 24.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

SHORT = ["--set", "road.frequency=4.2"]
#: the scalar reference kernel of the batched runs (the SIMD lanes are held to it by tests/test_lanes.py)
EXACT = ["--set", "solver.ensemble=exact"]
#: the scalar reference kernel of one trajectory (the register kernel is held to it by tests/test_registers.py)
ONE = ["--set", "solver.trajectory=exact"]
CTL = [*SHORT, "--set", "control.on_periods=20", "--set", "control.periods=20", *ONE, "--no-lle"]

#: (name, argv, output): the commands of the comparison, each small enough for the default suite.
COMMANDS = [
    ("simulate", ["simulate", *SHORT, "--periods", "40", *ONE], "sim.nc"),
    ("simulate_stops", ["simulate", *SHORT, "--set", "stops.enabled=true", "--set", "road.amplitude=0.12",
                        "--periods", "30", *ONE], "stops.nc"),
    ("simulate_dopri5", ["simulate", *SHORT, "--set", "solver.method=dopri5", "--set", "solver.rtol=1e-6",
                         "--periods", "10"], "dopri.nc"),
    ("simulate_iso8608", ["simulate", "--set", "road.kind=iso8608", "--duration", "3", *ONE], "iso.nc"),
    ("sweep", ["sweep", "--set", "sweep.fmin=3.5", "--set", "sweep.fmax=4.5", "--set", "sweep.num=5",
               "--set", "sweep.transient_periods=10", "--set", "sweep.record_periods=10", *ONE], "sweep.nc"),
    ("lyapunov", ["lyapunov", *SHORT, "--transient", "10", "--periods", "30", "--spectrum", *ONE], "lyap.nc"),
    *[(f"control_{c}", ["control", "--controller", c, *CTL], f"ctl_{c}.nc")
      for c in ("passive", "pyragas", "sliding-delayed", "fuzzy-sliding-delayed", "fuzzy-sliding-ni", "skyhook",
                "lqr", "sliding", "ogy")],
    ("map", ["map", "--x", "road.frequency=3.8:4.4:3", "--y", "road.amplitude=0.06:0.08:2", "--transient", "20",
             "--periods", "20", "--quantity", "regime,max_abs_x_b,lle", *EXACT], "map.zarr"),
    ("map_control", ["map", "--x", "road.frequency=4.0:4.4:2", "--y", "road.amplitude=0.07:0.08:2",
                     "--transient", "20", "--periods", "20", "--controller", "pyragas",
                     "--quantity", "control_success,regime,force_rms_f", *EXACT], "mapc.zarr"),
    ("robustness", ["robustness", "--controller", "pyragas", "-n", "3", "--no-fullcar", *CTL[:-1], "--no-lle"],
     "rob.nc"),
    *[(f"fullcar_{c}", ["robustness", "--controller", c, "-n", "0", "--set", "robustness.fullcar_phases=0.5",
                         *CTL[:-1], "--no-lle"], f"fullcar_{c}.nc")
      for c in ("passive", "pyragas", "fuzzy-sliding-delayed")],
]

#: Recorded digests (see the module docstring); {} until recorded.
REFERENCE_FILE = Path(__file__).with_name("golden_digests.json")

DRIVER = r"""
import json, sys
from ridechaos.cli import main
cmds = json.loads(sys.argv[1])
codes = {}
for name, argv in cmds:
    try:
        codes[name] = main(argv)
    except SystemExit as e:
        codes[name] = e.code
print(json.dumps(codes))
"""


def digest_file(path: Path) -> dict[str, str]:
    """SHA-256 of every data variable and coordinate (dtype, shape, bytes) of a NetCDF file or Zarr store."""
    import numpy as np
    import xarray as xr

    if path.suffix == ".zarr":
        ds = xr.open_zarr(path)
    else:
        ds = xr.open_dataset(path, engine="h5netcdf")
    out = {}
    with ds:
        for name in sorted({*ds.data_vars, *ds.coords}):
            a = np.ascontiguousarray(ds[name].values)
            if a.dtype.kind in "OUS":
                b = json.dumps(a.astype(str).tolist()).encode()
            else:
                b = a.tobytes()
            out[str(name)] = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode() + b).hexdigest()[:16]
    return out


def run_all(folder: Path) -> dict[str, dict[str, str]]:
    cmds = []
    for name, argv, out in COMMANDS:
        flag = "--store" if out.endswith(".zarr") else "--out"
        cmds.append((name, [*argv, flag, str(folder / out)]))
    res = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(cmds)], capture_output=True, text=True,
                         timeout=1500)
    assert res.returncode == 0, res.stderr[-3000:]
    codes = json.loads(res.stdout.strip().splitlines()[-1])
    assert all(c in (0, None) for c in codes.values()), (codes, res.stderr[-3000:])
    return {name: digest_file(folder / out) for name, _, out in COMMANDS}


@pytest.mark.slow
def test_outputs_are_bit_identical_to_the_recorded_ones(tmp_path):
    """(slow: about 6 min cold, it compiles every controller's loop and three full-car loops; CI runs it first
    among the slow cases.)"""
    reference = json.loads(REFERENCE_FILE.read_text())
    got = run_all(tmp_path)
    assert set(got) == set(reference)
    diffs = [f"{cmd}.{var}" for cmd in reference for var in sorted(set(reference[cmd]) | set(got[cmd]))
             if reference[cmd].get(var) != got[cmd].get(var)]
    assert not diffs, f"outputs differ from the recorded ones: {diffs}"


if __name__ == "__main__":
    if "--record" in sys.argv:
        import tempfile

        with tempfile.TemporaryDirectory() as d:
            REFERENCE_FILE.write_text(json.dumps(run_all(Path(d)), indent=1, sort_keys=True) + "\n")
        print(f"recorded {REFERENCE_FILE}")
    else:
        pytest.main([__file__])
