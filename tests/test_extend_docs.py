"""docs/howto/extend.md: its Python blocks run, in order, as one script (the contract's worked examples)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "howto" / "extend.md"


@pytest.mark.slow
def test_the_extension_guide_runs(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    assert len(blocks) >= 3
    script = tmp_path / "extend.py"
    script.write_text("\n".join(blocks) + "\nprint('extend ok')\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "extend ok" in r.stdout
