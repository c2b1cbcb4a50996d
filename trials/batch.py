"""A batch: the run directory, what is already done, and the executors that run the rest.

    RUNDIR/spec.toml               the spec that was run (as given, or re-written with the run's recordings)
    RUNDIR/index.parquet           one row per trial: trial_id, parameters, status, reason, times
    RUNDIR/trials/<id>.mcap|.rrd   the logs (the .rrd if the spec's ``recordings``), under their final
                                   names only when complete

A run owns its directory while it runs (``RunLock``, held by the lead and its pool workers): a
second run into it is refused, a lock left by a run none of whose processes is alive is taken
over. Resuming: a trial counts as done when its index row says ok or diverged and its log still
reads to its summary (a truncated copy is not done); an ``error`` row is run again (the software
may have been fixed); a trial without a row whose complete log holds its parameters is entered
from the log's ``outcome`` record (an index that could not be written, or was moved away, loses no
trial). An index that does not read is refused unless ``force``, which deletes it. A different
spec in an existing RUNDIR is refused
unless ``force``, which removes the previous spec's trials. A resumed run keeps the ``recordings``
setting it started with (RUNDIR/spec.toml): a ``recordings`` argument that contradicts it is refused.
The index is replaced atomically as trials end, at a pace that keeps it to ``INDEX_SHARE`` of the
run (a write costs in proportion to the rows: one after every trial is quadratic in the trials),
and when the batch ends; a killed batch's index lacks the trials since its last write, which the next
run enters from their logs. On Ctrl-C the workers are killed at once, the partial files they leave are removed, and any
complete log that finished in the meantime is entered in the index from its own ``outcome`` record:
every final-named log is in the index, and nothing partial carries a final name. However else the
lead ends, its workers and Ray tasks end with it and remove their own partial files (``trials.pool``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from contract.files import INDEX, METRICS, PARTIAL_SUFFIX, REPORT, SPEC, TRIALS

from . import pool
from .errors import BadInput
from .params import TrialParams
from .rundir import (CorruptIndex, RunLock, log_outcome, read_index, trial_is_complete, trial_of, trial_paths,
                     write_atomically, write_index)
from .spec import Spec, SpecError, parse

EXECUTORS = ("local", "ray")
RAY_CONNECT_TIMEOUT_S = 5.0
#: At most this share of the lead's time goes to rewriting the index: after a write that took c
#: seconds the next waits c / INDEX_SHARE. The lead does nothing else meanwhile (workers wait for
#: their next trial), so 5 % of it is the most a run lets the index cost.
INDEX_SHARE = 0.05


@dataclass
class BatchSummary:
    total: int
    skipped: int = 0
    ok: int = 0
    diverged: int = 0
    error: int = 0
    removed: int = 0  # trials of a previous spec removed by --force
    recordings: bool = True  # whether the trials write Rerun recordings (the run's setting)
    stale_lock: str | None = None  # the holder of a stale lock that was taken over
    wall_s: float = 0.0
    events: list = field(default_factory=list)  # (trial_id, status, reason) of every trial not ok


def index_row(params: TrialParams, result: dict) -> dict:
    row = {k: v for k, v in params.as_dict().items() if k != "gains"}
    row["gains"] = json.dumps(params.gains, sort_keys=True)
    row.update(result)
    return row


def check_rundir(rundir: Path) -> Path:
    """The run directory as an absolute path, created if needed; BadInput if it cannot be used."""
    rundir = Path(rundir).absolute()
    if rundir.exists() and not rundir.is_dir():
        raise BadInput(f"--out {rundir}: exists and is not a directory")
    for parent in rundir.resolve().parents:  # resolved: RUNDIR/trials/.. is RUNDIR
        # a run directory: its index, or its spec beside its trials (a spec file alone is any spec)
        if (parent / INDEX).is_file() or ((parent / SPEC).is_file() and (parent / TRIALS).is_dir()):
            raise BadInput(f"--out {rundir}: inside the run directory {parent}; use a directory outside it")
    try:
        (rundir / TRIALS).mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BadInput(f"--out {rundir}: cannot create it ({error.strerror})") from None
    for folder in (rundir, rundir / TRIALS):
        if not os.access(folder, os.W_OK | os.X_OK):
            raise BadInput(f"--out {folder}: not writable")
    return rundir


def _remove_trial_files(rundir: Path, keep: set[str]) -> int:
    """Delete the logs of trials not in ``keep``; returns how many trials had files."""
    removed = set()
    for path in (rundir / TRIALS).iterdir():
        trial_id = trial_of(path)
        if trial_id is not None and trial_id not in keep:
            path.unlink(missing_ok=True)
            removed.add(trial_id)
    return len(removed)


def prepare(rundir: Path, spec: Spec, force: bool, recordings: bool | None = None
            ) -> tuple[list[TrialParams], dict[str, dict], int, bool]:
    """Check RUNDIR against the spec; returns (trials to run, rows already done, trials removed,
    whether they write recordings). ``recordings`` overrides the spec's setting when a run starts;
    a resumed run keeps the one it started with, and refuses a ``recordings`` that contradicts it."""
    trials = spec.validate()
    wanted = {t.trial_id for t in trials}
    spec_path = rundir / SPEC
    try:
        previous_rows = read_index(rundir)
    except CorruptIndex:
        if not force:
            raise
        (rundir / INDEX).unlink()  # as its message says: every trial runs again and is indexed anew
        previous_rows = {}
    same_spec = False
    if spec_path.exists():
        try:
            previous = parse(spec_path.read_text(encoding="utf-8"), str(spec_path))
            same_spec = previous.canonical() == spec.canonical()
        except (SpecError, UnicodeDecodeError):
            same_spec = False
        if not same_spec and not force:
            raise BadInput(f"--out {rundir}: holds a run of a different spec; use another --out or pass --force")
    elif previous_rows and not force:
        raise BadInput(f"--out {rundir}: holds an index but no spec.toml; use another --out or pass --force")
    if same_spec and not force:
        if recordings is not None and recordings != previous.recordings:
            raise BadInput(f"--{'' if recordings else 'no-'}recordings: {rundir} was started with recordings = "
                           f"{str(previous.recordings).lower()}; resume it without the flag, or pass --force")
        spec = spec.with_recordings(previous.recordings)
    elif recordings is not None:
        spec = spec.with_recordings(recordings)
    removed = 0
    if force:
        removed = _remove_trial_files(rundir, wanted if same_spec else set())
        for stale in (METRICS, REPORT):  # they describe the previous run
            target = rundir / stale
            if target.is_dir():
                shutil.rmtree(target)
            else:
                target.unlink(missing_ok=True)
        previous_rows = {}
    if force or not same_spec:
        write_atomically(spec_path, lambda tmp: tmp.write_text(spec.text, encoding="utf-8"))
    done = {}
    for trial_id, row in previous_rows.items():
        if trial_id in wanted and row.get("status") in ("ok", "diverged") and trial_is_complete(
                trial_paths(rundir, trial_id)[0]):
            done[trial_id] = row
    if not force and _enter_logged(rundir, [t for t in trials if t.trial_id not in previous_rows], done):
        write_index(rundir, done)
    return [t for t in trials if t.trial_id not in done], done, removed, spec.recordings


def _enter_logged(rundir: Path, trials: list[TrialParams], rows: dict[str, dict]) -> int:
    """Enter in ``rows`` each of ``trials`` (the ones the index lacks: it could not be written, or was
    moved away) that has a complete log of its parameters, from the log's ``outcome`` record;
    returns how many it entered."""
    entered = 0
    for params in trials:
        mcap_path = trial_paths(rundir, params.trial_id)[0]
        outcome = log_outcome(mcap_path, params) if mcap_path.exists() else None
        if outcome is not None and outcome.get("status") in ("ok", "diverged") and trial_is_complete(mcap_path):
            rows[params.trial_id] = index_row(params, {"trial_id": params.trial_id, "wall_s": None, **outcome})
            entered += 1
    return entered


def _run_one(params: TrialParams, rundir: str, recording: bool, spawn: str | None) -> dict:
    """One trial in a pool worker or a Ray task: it ends with its parent (the fork server; the
    raylet), removing its partial files, and leaves Ctrl-C to the lead."""
    from .runner import run_trial  # in a worker: already imported by the fork server

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pool.end_with_parent()
    return run_trial(params, Path(rundir), recording=recording, spawn=spawn)


def _run_ray_task(lead: tuple[int, str], params: TrialParams, rundir: str, recording: bool,
                  spawn: str | None) -> dict:
    """One trial in a Ray task, which on the lead's machine also ends with the lead: its parent, the
    raylet, outlives a killed lead by seconds."""
    if lead[1] == socket.gethostname():
        pool.end_with(lead[0])
    return _run_one(params, rundir, recording, spawn)


def run_batch(spec: Spec, rundir: Path, *, workers: int | None = None, executor: str = "local",
              address: str | None = None, force: bool = False, spawn: str | None = None,
              recordings: bool | None = None, on_start=None, progress=None) -> BatchSummary:
    """Run every trial of ``spec`` not yet done in ``rundir``. ``on_start(summary)`` is called once
    the directory is checked and before the first trial, ``progress(row)`` after each.
    ``spawn``: the URL of a live Rerun viewer to stream every trial to as well (None: none).
    ``recordings``: whether the trials write Rerun recordings (None: as the spec says; see ``prepare``)."""
    if executor not in EXECUTORS:
        raise BadInput(f"--executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise BadInput(f"--workers must be >= 1, got {workers}")
    if address is not None and executor != "ray":
        raise BadInput(f"--address {address}: only with --executor ray")
    if address is not None:
        _check_ray_address(address)  # before the run directory is touched
    rundir = check_rundir(rundir)  # absolute: Ray workers run in directories of their own
    with RunLock(rundir) as lock, _writing(rundir):
        todo, rows, removed, recording = prepare(rundir, spec, force, recordings)
        summary = BatchSummary(total=len(todo) + len(rows), skipped=len(rows), removed=removed,
                               recordings=recording, stale_lock=lock.took_over)
        by_id = {t.trial_id: t for t in todo}
        started = time.perf_counter()
        written: list[str] = []  # trials entered in the index by this run
        index_due = [0.0]  # the perf_counter time before which the index is not rewritten
        if on_start is not None:
            on_start(summary)

        def record(result: dict) -> None:
            rows[result["trial_id"]] = index_row(by_id[result["trial_id"]], result)
            written.append(result["trial_id"])
            now = time.perf_counter()
            if now >= index_due[0]:
                write_index(rundir, rows)
                index_due[0] = now + (time.perf_counter() - now) / INDEX_SHARE
            status = result["status"]
            setattr(summary, status, getattr(summary, status) + 1)
            if status != "ok":
                summary.events.append((result["trial_id"], status, result["reason"]))
            if progress is not None:
                progress(result)

        try:
            if todo:
                runner = _run_ray if executor == "ray" else _run_local
                runner(todo, rundir, workers or os.cpu_count() or 1, address, recording, spawn, record, lock)
        finally:
            # the trials since the last write; an index with nothing new is left as it is (a run with
            # every trial done writes nothing)
            if _reconcile(rundir, by_id, rows) or written or removed:
                write_index(rundir, rows)
        summary.wall_s = time.perf_counter() - started
        return summary


@contextmanager
def _writing(rundir: Path):
    """A run directory that cannot be written any more (made read-only, full, removed) ends the run
    with one line naming the file; what was written before stays as it was."""
    try:
        yield
    except OSError as error:
        raise BadInput(f"--out {rundir}: cannot write {error.filename or 'there'} ({error.strerror or error}); "
                       "what was written is kept, run again once it is writable") from None


def _reconcile(rundir: Path, by_id: dict[str, TrialParams], rows: dict[str, dict]) -> int:
    """After the executor stopped (done or interrupted): remove what killed workers left partial,
    and enter in the index any complete log of this batch that finished unrecorded; returns how
    many it entered."""
    entered = 0
    for path in (rundir / TRIALS).glob(f"*{PARTIAL_SUFFIX}"):
        if trial_of(path) in by_id:
            path.unlink(missing_ok=True)
    for trial_id, params in by_id.items():
        if trial_id in rows:
            continue
        mcap_path, rrd_path = trial_paths(rundir, trial_id)
        outcome = log_outcome(mcap_path) if mcap_path.exists() else None
        if outcome is None or not trial_is_complete(mcap_path):
            mcap_path.unlink(missing_ok=True)  # killed while renaming: the .rrd may be final alone
            rrd_path.unlink(missing_ok=True)
            continue
        rows[trial_id] = index_row(params, {"trial_id": trial_id, "wall_s": None, **outcome})
        entered += 1
    return entered


def _run_local(todo, rundir, workers, address, recording, spawn, record, lock) -> None:
    if workers == 1:
        from .runner import run_trial

        for params in todo:
            record(run_trial(params, rundir, recording=recording, spawn=spawn))
        return
    pool.run(_run_one, [(params, str(rundir), recording, spawn) for params in todo], workers, record,
             hold_fd=lock.fd)


def _check_ray_address(address: str) -> None:
    """A TCP connection to the cluster's address, bounded in time: ``ray.init`` itself waits minutes
    for an address where nothing listens."""
    target = address.split("://", 1)[-1]
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise BadInput(f"--address must be HOST:PORT (or ray://HOST:PORT), got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise BadInput(f"--address {address}: no Ray cluster answers there ({reason})") from None


def _run_ray(todo, rundir, workers, address, recording, spawn, record, lock) -> None:
    try:
        import ray
    except ImportError:
        raise BadInput("--executor ray needs Ray: pip install 'forcelab[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:  # a new local instance even if another Ray runs on this machine
                ray.init(address="local", num_cpus=workers, log_to_driver=False, include_dashboard=False)
        except Exception as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise BadInput(f"--executor ray{f' --address {address}' if address else ''}: Ray did not start "
                           f"({first})") from None
    remote = ray.remote(_run_ray_task)
    lead = (os.getpid(), socket.gethostname())
    refs = []
    try:
        refs = [remote.remote(lead, params, str(rundir), recording, spawn) for params in todo]
        while refs:
            ready, refs = ray.wait(refs, num_returns=1)
            record(ray.get(ready[0]))
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()
