"""The scripts in examples/ run to completion (small arguments) and print their results."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CASES = {
    "sweep_jump.py": (["--num", "21"], "hysteresis"),
    "lyapunov_map.py": (["--nx", "4", "--ny", "2", "--periods", "40", "--transient", "40"], "largest exponent"),
    "design_controller.py": (["--n", "2"], "chaos removed: True"),
    "own_road_and_vehicle.py": ([], "completed"),
}


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(CASES))
def test_example_runs(script, tmp_path):
    args, expect = CASES[script]
    r = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=tmp_path, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    assert expect in r.stdout


def test_every_example_is_exercised():
    scripts = {p.name for p in EXAMPLES.glob("*.py")} - {"calibrate_defaults.py"}  # calibration: hours, by hand
    assert scripts == set(CASES)
