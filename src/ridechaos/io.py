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

from ._digest import code_digest
from ._version import __version__

__all__ = ["PROVENANCE_KEYS", "atomic_path", "available_memory", "check_memory", "finite_json", "provenance",
           "read_provenance", "unflagged_nans", "write_netcdf"]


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

#: :func:`code_digest` of the package as imported (computed once, at import: about 10 ms).
CODE_DIGEST = code_digest()

#: The provenance attributes of every output: package version, source digest, command line, configuration
#: hash and text.
PROVENANCE_KEYS = ("ridechaos_version", "code_digest", "command_line", "config_digest", "config_toml")
#: Provenance some outputs add: a map's or basin slice's ensemble kernel (the SIMD lanes, their count and
#: instruction set, or the scalar reference), the numba version that compiled it, and the code of any other
#: ridechaos that resumed the store (``mixed_code``).
OPTIONAL_PROVENANCE_KEYS = ("ensemble_kernel", "numba_version", "mixed_code")


def provenance(command_line: list[str] | None = None, config=None) -> dict[str, str]:
    """Attributes recording who wrote a file: package version, source digest (:data:`CODE_DIGEST`), command
    line and, given the configuration, its hash (:meth:`ridechaos.config.Config.digest`) and full text (TOML)."""
    cmd = command_line if command_line is not None else sys.argv
    out = {"ridechaos_version": __version__, "code_digest": CODE_DIGEST, "command_line": " ".join(cmd)}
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
    return {k: str(attrs[k]) for k in PROVENANCE_KEYS + OPTIONAL_PROVENANCE_KEYS if k in attrs}


@contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; rename it to ``path`` on success, delete it on failure."""
    dest = Path(path)
    if dest.is_symlink():  # write the file the link points to, keep the link
        dest = dest.resolve()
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


def _run_failed(attrs) -> bool:
    """Whether a dataset's attributes say its run failed (then its missing values are explained)."""
    for key, bad in (("status", lambda v: int(v) != 0), ("success", lambda v: int(v) == 0)):
        if key in attrs:
            try:
                if bad(attrs[key]):
                    return True
            except (TypeError, ValueError):
                continue
    return False


def unflagged_nans(dataset) -> list[str]:
    """The data variables of ``dataset`` holding a non-finite value that no flag explains.

    A non-finite value is flagged when the dataset's run failed (attribute ``status`` != 0 or ``success`` == 0),
    when the variable's ``nan_meaning`` attribute says what it stands for, or when the flag variables named in
    its ``ancillary_variables`` attribute (the CF convention's link from a variable to its status flags) are
    set (non-zero, or a non-empty string) at every such point (a flag over fewer dimensions is broadcast).
    """
    import numpy as np

    if _run_failed(dataset.attrs):
        return []
    bad = []
    for name, var in dataset.data_vars.items():
        if var.dtype.kind not in "fc" or "nan_meaning" in var.attrs:
            continue
        miss = ~np.isfinite(var.values)
        if not miss.any():
            continue
        covered = np.zeros(miss.shape, bool)
        for flag in str(var.attrs.get("ancillary_variables", "")).split():
            if flag not in dataset.variables or not set(dataset[flag].dims) <= set(var.dims):
                continue
            f = dataset[flag]
            on = (f != "") if f.dtype.kind in "US" else (f != 0)
            covered |= on.broadcast_like(var).transpose(*var.dims).values
        if (miss & ~covered).any():
            bad.append(name)
    return bad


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
    bad = unflagged_nans(ds)
    if bad:  # never a silent NaN: say so in the file and on stderr
        ds.attrs["unflagged_nan_variables"] = " ".join(bad)
        print(f"warning: {Path(path).name}: non-finite values without a flag in {', '.join(bad)}", file=sys.stderr)
    image = None
    if ds.nbytes <= IN_MEMORY_NETCDF_BYTES:
        # the file is made in memory, then written with plain file I/O: a full disk or a file size limit then
        # fails cleanly (HDF5 can crash the process cleaning up a file whose write failed)
        try:
            image = ds.to_netcdf(engine="h5netcdf")
        except MemoryError:
            image = None
    if image is not None:
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            fh.write(image)
    else:
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")
    return Path(path)


#: datasets up to this size [bytes] are written through memory (:func:`write_netcdf`)
IN_MEMORY_NETCDF_BYTES = 512 << 20


def write_table(rows: list[dict], path: str | os.PathLike) -> None:
    """Write ``rows`` (dicts with the same keys, in column order) atomically as CSV (``.csv``) or as a
    Markdown table (``.md``, floats to 4 significant digits)."""
    import csv

    path = Path(path)
    keys = list(rows[0].keys())
    with atomic_path(path) as tmp:
        if path.suffix == ".md":
            fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
            lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
            lines += ["| " + " | ".join(fmt(r[k]) for k in keys) + " |" for r in rows]
            Path(tmp).write_text("\n".join(lines) + "\n")
        else:
            with open(tmp, "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=keys)
                w.writeheader()
                w.writerows(rows)
