"""Shared test helpers."""

import subprocess
import time


def kill_once_partly_written(cmd: list, store, timeout: float) -> bool:
    """Run ``cmd`` and SIGKILL it as soon as its Zarr ``store`` has some chunks ``done`` but not all; True if it
    was killed (False: it finished, or failed, first)."""
    import xarray as xr

    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + timeout
    killed = False
    while time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
        try:
            done = xr.open_zarr(store)["done"].values.mean()
        except Exception:  # not written yet, or mid-write
            continue
        if 0 < done < 1:
            proc.kill()
            killed = True
            break
    proc.wait()
    return killed
