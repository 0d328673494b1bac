"""Writing results: NetCDF (h5netcdf engine) with provenance, written atomically.

A file is written to a temporary name in the destination folder and renamed
over the destination only when complete, so an interrupted run never leaves a
half-written file.
"""

from __future__ import annotations

import glob
import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ._version import __version__

__all__ = ["PROVENANCE_KEYS", "atomic_path", "available_memory", "check_memory", "finite_json", "provenance",
           "read_provenance", "write_netcdf"]


def finite_json(obj):
    """``obj`` with non-finite floats replaced by None, so its JSON stays strict (the success flags say why)."""
    import math

    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj


def available_memory() -> int:
    """Memory available to a new allocation [bytes]: MemAvailable of /proc/meminfo (Linux), else the free
    physical pages, else 8 GiB when the system does not say."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def check_memory(nbytes: float, what: str, how: str, *, fraction: float = 0.8) -> None:
    """Refuse up front (``ConfigError``) a run whose kept data, ``nbytes``, exceed ``fraction`` of the available
    memory; the message names ``what`` is kept and ``how`` to keep less."""
    from .config import ConfigError

    avail = available_memory()
    if nbytes > fraction * avail:
        raise ConfigError(f"{what} would need {nbytes / 2**30:.3g} GiB, more than the {avail / 2**30:.3g} GiB "
                          f"available; {how}")

#: The provenance attributes of every output: package version, command line, configuration hash and text.
PROVENANCE_KEYS = ("ridechaos_version", "command_line", "config_digest", "config_toml")


def provenance(command_line: list[str] | None = None, config=None) -> dict[str, str]:
    """Attributes recording who wrote a file: package version, command line and, given the configuration,
    its hash (:meth:`ridechaos.config.Config.digest`) and full text (TOML)."""
    cmd = command_line if command_line is not None else sys.argv
    out = {"ridechaos_version": __version__, "command_line": " ".join(cmd)}
    if config is not None:
        out |= {"config_digest": config.digest(), "config_toml": config.to_toml()}
    return out


def read_provenance(path: str | os.PathLike) -> dict[str, str]:
    """The provenance of an output: a NetCDF file, a Zarr store (a map) or a report folder (summary.json).

    Raises ``ConfigError`` naming the path when it is missing, unreadable or not a ridechaos output."""
    import json

    from .config import ConfigError

    p = Path(path)
    if not p.exists():
        raise ConfigError(f"FILE: {p} does not exist")
    try:
        if p.is_dir() and (p / "summary.json").exists():
            s = json.loads((p / "summary.json").read_text())
            prov = dict(s.get("provenance", {}))
            if (p / "config.toml").exists():
                prov["config_toml"] = (p / "config.toml").read_text()
            attrs = prov
        elif p.is_dir():
            import zarr

            attrs = dict(zarr.open_group(str(p), mode="r").attrs)
        else:
            import h5py

            with h5py.File(p, "r") as f:
                attrs = {k: (v.decode() if isinstance(v, bytes) else str(v)) for k, v in f.attrs.items()}
    except Exception as exc:
        raise ConfigError(f"FILE: {p} is not a readable NetCDF file, Zarr store or report ({type(exc).__name__})") \
            from None
    if "ridechaos_version" not in attrs:
        raise ConfigError(f"FILE: {p} was not written by ridechaos (no provenance attributes)")
    return {k: str(attrs[k]) for k in PROVENANCE_KEYS if k in attrs}


@contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; rename it to ``path`` on success, delete it on failure."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    for stale in dest.parent.glob(f".{glob.escape(dest.name)}.*.part"):  # left by a writer that was killed
        stale.unlink(missing_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".part", dir=dest.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; a finished file gets the usual permissions
    try:
        yield Path(tmp)
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_netcdf(dataset, path: str | os.PathLike, *, command_line: list[str] | None = None, config=None) -> Path:
    """Write an ``xarray.Dataset`` to NetCDF-4 atomically, adding provenance attributes (a configuration
    the dataset already records is kept: it is the run's own)."""
    ds = dataset.copy()
    prov = provenance(command_line, config)
    if "config_toml" in ds.attrs and "config_digest" not in ds.attrs:  # the run's own configuration
        import tomllib

        from .config import Config, _flatten_toml

        ds.attrs["config_digest"] = Config(_flatten_toml(tomllib.loads(ds.attrs["config_toml"]), "config_toml")).digest()
    for k, v in prov.items():
        if k in ("config_toml", "config_digest") and k in ds.attrs:
            continue
        ds.attrs[k] = v
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    return Path(path)
