"""A batch: the run directory, what is already done, and the executors that run the rest.

    RUNDIR/spec.toml               the spec that was run (as given)
    RUNDIR/index.parquet           one row per trial: trial_id, parameters, status, error, times
    RUNDIR/trials/<id>.mcap|.rrd   the logs, under their final names only when complete

Resuming: a trial counts as done when its index row says failed (a deterministic failure would
only repeat) or says ok and its log still reads to its summary (a truncated copy is not done);
everything else is run again. A different spec in an existing RUNDIR is refused
unless ``force``. The index is rewritten atomically after every trial, so a killed batch loses at
most the trials in flight; Ctrl-C cancels what has not started and leaves no partial file under a
final name.
"""

from __future__ import annotations

import json
import os
import signal
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl

from . import pool
from .params import TrialParams
from .rundir import trial_is_complete, trial_paths
from .spec import Spec, SpecError, parse

EXECUTORS = ("local", "ray")


@dataclass
class BatchSummary:
    total: int
    skipped: int = 0
    ok: int = 0
    failed: int = 0
    wall_s: float = 0.0
    failures: list = field(default_factory=list)


def index_row(params: TrialParams, result: dict) -> dict:
    row = {k: v for k, v in params.as_dict().items() if k != "gains"}
    row["gains"] = json.dumps(params.gains, sort_keys=True)
    row.update(result)
    return row


def write_index(rundir: Path, rows: dict[str, dict]) -> None:
    path = rundir / "index.parquet"
    tmp = path.with_suffix(".parquet.tmp")
    pl.DataFrame(list(rows.values())).write_parquet(tmp)
    os.replace(tmp, path)


def read_index(rundir: Path) -> dict[str, dict]:
    path = rundir / "index.parquet"
    if not path.exists():
        return {}
    try:
        return {row["trial_id"]: row for row in pl.read_parquet(path).to_dicts()}
    except Exception as error:
        raise SpecError(f"{path}: unreadable index ({error}); move it away or pass --force") from None


def prepare(rundir: Path, spec: Spec, force: bool) -> tuple[list[TrialParams], dict[str, dict]]:
    """Check RUNDIR against the spec; returns (trials to run, rows already done)."""
    trials = spec.validate()
    rundir.mkdir(parents=True, exist_ok=True)
    spec_path = rundir / "spec.toml"
    if spec_path.exists() and not force:
        try:
            previous = parse(spec_path.read_text(), str(spec_path))
        except SpecError:
            previous = None
        if previous is None or previous.canonical() != spec.canonical():
            raise SpecError(f"{rundir}: holds a run of a different spec; use another --out or pass --force")
    if force or not spec_path.exists():
        tmp = spec_path.with_suffix(".toml.tmp")
        tmp.write_text(spec.text)
        os.replace(tmp, spec_path)
    done = {}
    wanted = {t.trial_id for t in trials}
    for trial_id, row in read_index(rundir).items():
        if trial_id not in wanted or force:
            continue
        if row.get("status") == "failed" or trial_is_complete(trial_paths(rundir, trial_id)[0]):
            done[trial_id] = row
    return [t for t in trials if t.trial_id not in done], done


def _run_one(params: TrialParams, rundir: str, spawn: bool) -> dict:
    from .runner import run_trial  # in a worker: already imported by the fork server

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides about Ctrl-C
    return run_trial(params, Path(rundir), spawn=spawn)


def run_batch(spec: Spec, rundir: Path, *, workers: int | None = None, executor: str = "local",
              address: str | None = None, force: bool = False, spawn: bool = False, progress=None) -> BatchSummary:
    """Run every trial of ``spec`` not yet done in ``rundir``. ``progress(row)`` is called after each."""
    if executor not in EXECUTORS:
        raise SpecError(f"--executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if workers is not None and workers < 1:
        raise SpecError(f"--workers must be >= 1, got {workers}")
    rundir = Path(rundir)
    todo, rows = prepare(rundir, spec, force)
    summary = BatchSummary(total=len(todo) + len(rows), skipped=len(rows))
    by_id = {t.trial_id: t for t in todo}
    started = time.perf_counter()

    def record(result: dict) -> None:
        rows[result["trial_id"]] = index_row(by_id[result["trial_id"]], result)
        write_index(rundir, rows)
        if result["status"] == "ok":
            summary.ok += 1
        else:
            summary.failed += 1
            summary.failures.append((result["trial_id"], result["error"]))
        if progress is not None:
            progress(result)

    if todo:
        runner = _run_ray if executor == "ray" else _run_local
        runner(todo, rundir, workers or os.cpu_count() or 1, address, spawn, record)
    elif rows:
        write_index(rundir, rows)
    summary.wall_s = time.perf_counter() - started
    return summary


def _run_local(todo, rundir, workers, address, spawn, record) -> None:
    if workers == 1:
        from .runner import run_trial

        for params in todo:
            record(run_trial(params, rundir, spawn=spawn))
        return
    executor = ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=pool.context())
    try:
        pending = {executor.submit(_run_one, params, str(rundir), spawn) for params in todo}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                record(future.result())
    except BaseException:
        executor.shutdown(wait=False, cancel_futures=True)
        for process in list((getattr(executor, "_processes", None) or {}).values()):
            process.terminate()
        raise
    executor.shutdown()


def _run_ray(todo, rundir, workers, address, spawn, record) -> None:
    try:
        import ray
    except ImportError:
        raise SpecError("--executor ray needs Ray: pip install 'forcelab[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, log_to_driver=False, include_dashboard=False)
    remote = ray.remote(_run_one)
    try:
        refs = [remote.remote(params, str(rundir), spawn) for params in todo]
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
