"""Metrics of a whole run directory: ``compute_metrics(rundir)`` analyses every trial of
``RUNDIR/index.parquet`` and every log under ``RUNDIR/trials`` (``<id>.mcap``, or
``<id>.mcap.partial`` while a trial runs or after it was killed), tolerating damaged and missing
logs, and writes ``RUNDIR/metrics.parquet`` atomically. Rows whose log (size, mtime), index entry
and analysis code are unchanged are reused from the previous ``metrics.parquet`` (``_cache_key``).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import polars as pl

from contract.files import MCAP_SUFFIX, PARTIAL_SUFFIX as _PARTIAL, read_parquet, write_atomically

from .logs import LogError, read_trial
from .metrics import SCHEMA, TOPICS, evaluate
from .registry import METRICS
from .trial import Trial

PARTIAL_SUFFIX = MCAP_SUFFIX + _PARTIAL  # a log still being written, or killed
HASHED_FILES = ("registry.py", "trial.py", "metrics.py", "pipeline.py", "logs.py")  # what a row depends on


def _code_hash() -> str:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for name in HASHED_FILES:
        digest.update((here / name).read_bytes())
    return digest.hexdigest()[:12]


def _log_state(path: Path | None, complete: bool) -> str:
    if path is None:
        return "missing"
    if path.name.endswith(PARTIAL_SUFFIX):
        return "partial"
    return "complete" if complete else "damaged"


def analyse_trial(trial_id: str, log_path: str | None, index_row: dict | None) -> dict[str, Any]:
    """One metrics row from one log (a module-level function, so a process pool can run it)."""
    path = None if log_path is None else Path(log_path)
    problems: list[str] = []
    topics: dict[str, pl.DataFrame] = {}
    metadata: dict[str, Any] = {}
    outcome = stability = None
    if path is None:
        state = "missing"
        problems.append("no log file")
    else:
        try:
            log = read_trial(path, TOPICS)
            topics, metadata, outcome, stability = log.topics, log.metadata, log.outcome, log.stability
            state = _log_state(path, log.complete)
            problems += log.problems
        except LogError as error:
            state = "unreadable"
            problems.append(f"log unreadable: {error.reason}")
        if state == "partial":
            problems.insert(0, "log is a .partial file (trial running or killed)")
    tr = Trial(trial_id, topics, metadata, index_row, state, problems, outcome, stability)
    row = evaluate(tr)
    row["log_file"] = "" if path is None else path.name
    return row


@dataclass(frozen=True)
class RunFiles:
    """What a run directory holds: the index rows and the log of each trial."""

    rundir: Path
    index: list[dict[str, Any]]
    logs: dict[str, Path]  # trial_id -> .mcap, else .mcap.partial
    problems: list[str]


class RunDirError(Exception):
    """Not a run directory (missing, or neither an index nor trial logs)."""


def scan_rundir(rundir: str | Path) -> RunFiles:
    """Read the index (if any) and list the logs; RunDirError if there is nothing to analyse."""
    rundir = Path(rundir)
    if not rundir.exists():
        raise RunDirError(f"no such run directory: {rundir}")
    if not rundir.is_dir():
        raise RunDirError(f"not a directory: {rundir}")
    problems: list[str] = []
    index: list[dict[str, Any]] = []
    index_path = rundir / "index.parquet"
    if index_path.exists():
        try:
            frame = read_parquet(index_path)
            if "trial_id" not in frame.columns:
                raise ValueError("no trial_id column")
            index = frame.to_dicts()
        except Exception as error:  # noqa: BLE001 - a bad index is reported; the logs still count
            problems.append(f"index.parquet unreadable ({type(error).__name__}: {error}); "
                            "analysed the logs alone")
    trials_dir = rundir / "trials"
    logs: dict[str, Path] = {}
    if trials_dir.is_dir():
        for path in sorted(trials_dir.iterdir()):
            name = path.name
            if name.endswith(PARTIAL_SUFFIX):
                logs.setdefault(name[: -len(PARTIAL_SUFFIX)], path)
            elif name.endswith(MCAP_SUFFIX):
                logs[name[: -len(MCAP_SUFFIX)]] = path  # a final name wins over a .partial
    if not index_path.exists() and not logs:
        raise RunDirError(f"{rundir} has neither index.parquet nor trial logs in trials/")
    if not index_path.exists():
        problems.append("no index.parquet: analysed the logs alone")
    return RunFiles(rundir, index, logs, problems)


def _jobs(files: RunFiles) -> list[tuple[str, str | None, dict | None]]:
    seen: set[str] = set()
    jobs = []
    for row in files.index:
        trial = str(row["trial_id"])
        if trial in seen:
            continue
        seen.add(trial)
        log = files.logs.get(trial)
        jobs.append((trial, None if log is None else str(log), row))
    for trial, log in files.logs.items():
        if trial not in seen:
            jobs.append((trial, str(log), None))
    return jobs


def _cache_key(log_path: str | None, index_row: dict | None, code: str) -> str:
    if log_path is None:
        stat = "none"
    else:
        try:
            st = os.stat(log_path)
            stat = f"{Path(log_path).name}:{st.st_size}:{st.st_mtime_ns}"
        except OSError:
            stat = "gone"
    entry = "" if index_row is None else f"{index_row.get('status')}|{index_row.get('reason')}"
    return hashlib.sha1(f"{code}|{stat}|{entry}".encode()).hexdigest()[:16]


def _previous(path: Path) -> dict[str, dict[str, Any]]:
    try:
        frame = read_parquet(path)
    except Exception:  # noqa: BLE001 - no usable cache: recompute
        return {}
    if "cache_key" not in frame.columns or set(SCHEMA) - set(frame.columns):
        return {}
    return {row["cache_key"]: row for row in frame.select(list(SCHEMA)).to_dicts()}


def frame_of(rows: list[dict[str, Any]]) -> pl.DataFrame:
    """Rows as a DataFrame with metrics.parquet's schema (``DESIGN_COLUMNS`` first)."""
    columns = {name: [row.get(name) for row in rows] for name in SCHEMA}
    return pl.DataFrame(columns, schema=SCHEMA)


#: How the per-trial jobs of a report are spread: ``mapper(fn, jobs)`` is ``[fn(*job) for job in
#: jobs]``, in the jobs' order. ``serial`` runs them in this process; ``forcelab report`` passes the
#: batch's own process pool (``forcelab.cli``), which this package cannot import.
Mapper = Callable[[Callable[..., Any], list[tuple]], list[Any]]


def serial(fn: Callable[..., Any], jobs: list[tuple]) -> list[Any]:
    return [fn(*job) for job in jobs]


def compute_metrics(rundir: str | Path, *, mapper: Mapper = serial,
                    use_cache: bool = True) -> pl.DataFrame:
    """Metrics of every trial of a run directory; writes ``RUNDIR/metrics.parquet``.

    mapper: how the logs to read are spread (``Mapper``); the rows are the same either way.
    use_cache: reuse rows of an earlier metrics.parquet whose log file (name, size, mtime), index
    entry and analysis code are unchanged.
    Raises RunDirError if ``rundir`` is not a run directory.
    """
    files = scan_rundir(rundir)
    out_path = files.rundir / "metrics.parquet"
    code = _code_hash()
    previous = _previous(out_path) if use_cache else {}
    jobs = _jobs(files)
    keys = [_cache_key(log, row, code) for _trial, log, row in jobs]
    rows: list[dict[str, Any] | None] = [previous.get(key) for key in keys]
    todo = [i for i, row in enumerate(rows) if row is None]
    results = mapper(analyse_trial, [jobs[i] for i in todo])
    for i, result in zip(todo, results):
        rows[i] = result
    for key, row in zip(keys, rows):
        row["cache_key"] = key  # type: ignore[index]
    frame = frame_of(rows)  # type: ignore[arg-type]
    write_atomically(out_path, frame.write_parquet)
    return frame


def definitions_table() -> list[dict[str, str]]:
    """The registry as rows (name, unit, definition) for the report."""
    return [{"name": m.name, "unit": m.unit, "definition": m.definition} for m in METRICS.values()]
