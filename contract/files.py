"""The run directory's layout and the two ways its files are touched safely.

    RUNDIR/spec.toml, RUNDIR/index.parquet, RUNDIR/metrics.parquet, RUNDIR/report/, RUNDIR/.lock
    RUNDIR/trials/<trial_id>.mcap and (if recorded or derived) .rrd, written as <name>.partial until complete
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

SPEC = "spec.toml"
INDEX = "index.parquet"
METRICS = "metrics.parquet"
REPORT = "report"
LOCK = ".lock"
TRIALS = "trials"
MCAP_SUFFIX, RRD_SUFFIX, PARTIAL_SUFFIX = ".mcap", ".rrd", ".partial"


def write_atomically(path: Path, write) -> None:
    """``write(tmp_path)``, then rename the result over ``path``: a reader sees the old file or
    the new one, never a half-written one. The temporary file is removed if writing fails. The file
    gets the mode ``open`` would give it (0666 less the umask), not the temporary file's 0600."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0o077)  # reading it means setting it; restored at once
    os.umask(mask)
    return mask


def read_parquet(path: Path):
    """A parquet file read through one open handle: read by path, polars may open it twice, and a
    run replacing it in between mixes two versions ("page header reported the wrong page size")."""
    import polars as pl

    with open(path, "rb") as stream:
        return pl.read_parquet(stream)
