"""The run directory: where a trial's logs live, whether they are complete, the index, and the lock
that gives the directory to one run at a time. What the batch needs without importing the
simulation.

    RUNDIR/spec.toml                the spec that was run
    RUNDIR/index.parquet            one row per trial (replaced atomically, read through a handle)
    RUNDIR/trials/<trial_id>.mcap   the log, the source of truth (under this name only when complete)
    RUNDIR/trials/<trial_id>.rrd    its Rerun recording, if the run has recordings (or one was derived)
    RUNDIR/.lock                    held by the run writing here: its PID and host
"""

from __future__ import annotations

import dataclasses
import fcntl
import os
import socket
from pathlib import Path

from contract.files import INDEX, LOCK, MCAP_SUFFIX, PARTIAL_SUFFIX, RRD_SUFFIX, TRIALS, write_atomically

from .errors import BadInput
from .params import TrialParams, field_type
from .pool import alive


def trial_paths(rundir: Path, trial_id: str) -> tuple[Path, Path]:
    folder = Path(rundir) / TRIALS
    return folder / f"{trial_id}{MCAP_SUFFIX}", folder / f"{trial_id}{RRD_SUFFIX}"


def trial_of(path: Path) -> str | None:
    """The trial id a file under RUNDIR/trials belongs to (``<id>.mcap``, ``<id>.rrd``, either
    ``.partial``), or None for any other file. Suffixes are stripped, not split at: ids hold dots."""
    name = Path(path).name.removesuffix(PARTIAL_SUFFIX)
    for suffix in (MCAP_SUFFIX, RRD_SUFFIX):
        if name.endswith(suffix) and len(name) > len(suffix):
            return name.removesuffix(suffix)
    return None


def trial_is_complete(mcap_path: Path) -> bool:
    """A final-named log that still reads to its summary: a truncated copy is not done."""
    from mcap.reader import make_reader

    try:
        with open(mcap_path, "rb") as stream:
            summary = make_reader(stream).get_summary()
    except Exception:
        return False
    return summary is not None and summary.statistics is not None and summary.statistics.message_count > 0


def log_outcome(mcap_path: Path, params: TrialParams | None = None) -> dict | None:
    """The ``outcome`` metadata record of a complete log (status, reason, stop_t_s, ticks, sim_s),
    or None if the log has none or cannot be read, or (given ``params``) its ``trial`` record holds
    other parameters: a log of the same id from another spec or a ``forcelab trial``."""
    import orjson
    from mcap.reader import make_reader

    records = {}
    try:
        with open(mcap_path, "rb") as stream:
            for record in make_reader(stream).iter_metadata():
                records[record.name] = record.metadata
        outcome = {key: orjson.loads(text) for key, text in records["outcome"].items()}
        logged = orjson.loads(records["trial"]["params"]) if params is not None else None
    except Exception:
        return None
    if params is not None and logged != orjson.loads(orjson.dumps(params.as_dict())):
        return None
    return outcome


class CorruptIndex(BadInput):
    """An index that exists but does not read as parquet."""


# what a trial's run adds to its parameters (``runner.run_trial``'s row); stop_t_s and wall_s may be null
RESULT_FIELDS = {"trial_id": str, "status": str, "reason": str, "stop_t_s": float, "wall_s": float,
                 "sim_s": float, "ticks": int}


def index_schema():
    """The index's columns and types: every trial field (``gains`` as JSON text), then the result's.
    Stated, not inferred: polars infers from the first 100 rows, and a column null in all of them
    (stop_t_s before the first diverged trial) would refuse the first value after them."""
    import polars as pl

    types = {"str": pl.Utf8, "int": pl.Int64, "float": pl.Float64, "bool": pl.Boolean, "dict": pl.Utf8}
    fields = {f.name: field_type(f) for f in dataclasses.fields(TrialParams)}
    fields.update((name, kind.__name__) for name, kind in RESULT_FIELDS.items())
    return pl.Schema({name: types[kind] for name, kind in fields.items()})


def write_index(rundir: Path, rows: dict[str, dict]) -> None:
    """Replace the index with ``rows``; BadInput naming the file if it cannot be written (every
    trial's log is kept: the next run enters the ones missing here from their ``outcome`` records)."""
    import polars as pl

    schema = index_schema()
    frame = pl.DataFrame({name: [row.get(name) for row in rows.values()] for name in schema}, schema=schema)
    path = Path(rundir) / INDEX
    try:
        write_atomically(path, frame.write_parquet)
    except OSError as error:
        raise BadInput(f"{path}: cannot write the index ({error.strerror or error}); the trials' logs are kept, "
                       "run again once it is writable") from None


def read_index(rundir: Path) -> dict[str, dict]:
    """The index's rows by trial id ({} if there is none). Read through one open handle: reading by
    path while a run replaces the file can mix the old file's metadata with the new one's pages."""
    import polars as pl

    path = Path(rundir) / INDEX
    try:
        stream = open(path, "rb")
    except FileNotFoundError:
        return {}
    except OSError as error:
        raise BadInput(f"{path}: cannot read the index ({error.strerror})") from None
    with stream:
        try:
            frame = pl.read_parquet(stream)
        except Exception as error:
            raise CorruptIndex(f"{path}: unreadable index ({str(error).splitlines()[0]}); move it away and run "
                               "again to rebuild it from the trials' logs, or pass --force to delete it and run "
                               "every trial again") from None
    return {row["trial_id"]: row for row in frame.to_dicts()}


class RunLock:
    """Exclusive ownership of a run directory: an ``flock`` on ``RUNDIR/.lock``, held by the run and
    by each of its pool workers (they share the lock's open file), which the kernel releases when
    the last of them dies. So a lock that is free was left by a run none of whose processes still
    writes here, and is taken over; one held by the workers of a run whose lead is gone is refused
    like a live run's. The file names the lead (``pid host``) for the message a second run gets."""

    def __init__(self, rundir: Path) -> None:
        self.path = Path(rundir) / LOCK
        self._fd: int | None = None
        self.took_over: str | None = None  # the previous holder, when its lock was stale

    def acquire(self) -> "RunLock":
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as error:
            raise BadInput(f"--out {self.path.parent}: cannot create {self.path.name} ({error.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            pid, _, host = holder.partition(" ")
            if host == socket.gethostname() and pid.isdigit() and not alive(int(pid)):
                raise BadInput(f"--out {self.path.parent}: processes of a killed forcelab run (pid {pid}) still hold "
                               "it; wait for them to end or use another --out") from None
            raise BadInput(f"--out {self.path.parent}: in use by another forcelab run (pid {pid} on {host or '?'}); "
                           "wait for it to finish or use another --out") from None
        previous = os.pread(fd, 200, 0).decode(errors="replace").strip()
        if previous:
            self.took_over = previous
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
        self._fd = fd
        return self

    @property
    def fd(self) -> int:
        """The lock's open file: a process holding a copy of it holds the lock."""
        if self._fd is None:
            raise RuntimeError("RunLock.fd of a lock not held")
        return self._fd

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.ftruncate(self._fd, 0)  # an empty lock file is not a stale one
        except OSError:
            pass
        os.close(self._fd)  # closing drops the flock
        self._fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
