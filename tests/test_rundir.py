"""The run directory's files: an index that holds whatever the trials return, recovery from an
index that cannot be read or written and from a directory that stops being writable, and files a
colleague can read."""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from trials.batch import index_row, run_batch
from trials.errors import BadInput
from trials.params import TrialParams
from trials.rundir import read_index, trial_is_complete, trial_paths, write_index
from trials.spec import parse

from specs import plate_spec




def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "forcelab", *args]


def said(stderr: str) -> list[str]:
    """What the command said on stderr, the progress bar's lines left out."""
    return [line for line in stderr.replace("\r", "\n").splitlines() if line.startswith("forcelab run:")]


def _row(seed: int, status: str = "ok") -> dict:
    diverged = status == "diverged"
    result = {"trial_id": TrialParams(seed=seed).trial_id, "status": status,
              "reason": "runaway: a joint passed 50 rad/s at t = 2.298 s" if diverged else "",
              "stop_t_s": 2.298 if diverged else None, "wall_s": 0.5, "sim_s": 2.3 if diverged else 3.4,
              "ticks": 2298 if diverged else 3400}
    return index_row(TrialParams(seed=seed, gains={"kd": [1.0, 2.0, 3.0]}), result)


def test_the_index_takes_a_diverged_trial_after_more_than_a_hundred_ok_ones(tmp_path):
    """A column null in every early row (stop_t_s) still takes a number later: the schema is
    stated, not inferred from the first rows."""
    rows = {row["trial_id"]: row for row in (_row(seed) for seed in range(150))}
    late = _row(150, "diverged")
    rows[late["trial_id"]] = late
    write_index(tmp_path, rows)
    index = read_index(tmp_path)
    assert len(index) == 151
    assert index[late["trial_id"]]["stop_t_s"] == 2.298 and index[late["trial_id"]]["status"] == "diverged"
    assert {index[k]["stop_t_s"] for k in index if k != late["trial_id"]} == {None}
    assert json.loads(index[late["trial_id"]]["gains"]) == {"kd": [1.0, 2.0, 3.0]}
    assert index[late["trial_id"]]["friction"] is True and index[late["trial_id"]]["ticks"] == 2298


def _mtimes(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in (out / "trials").glob("*.mcap")}


def test_an_index_that_cannot_be_written_loses_no_log(tmp_path):
    """The index turns into something that cannot be replaced after the first trial: the run stops
    with BadInput naming it, and the next run enters the second trial from its log, not again."""
    out = tmp_path / "run"
    spec = parse(plate_spec())
    index, kept = out / "index.parquet", tmp_path / "index.kept"

    def block_the_index(row: dict) -> None:
        if not kept.exists():
            shutil.move(index, kept)
            index.mkdir()  # a directory: os.replace onto it fails

    with pytest.raises(BadInput, match="index.parquet: cannot write the index"):
        run_batch(spec, out, workers=1, progress=block_the_index)
    assert len(_mtimes(out)) == 2  # both trials ran; only the first is indexed
    index.rmdir()
    shutil.move(kept, index)
    assert len(read_index(out)) == 1
    before = _mtimes(out)
    again = run_batch(spec, out, workers=1)
    assert (again.skipped, again.ok) == (2, 0) and _mtimes(out) == before
    rows = read_index(out)
    assert sorted(rows) == sorted(t.trial_id for t in spec.trials())
    assert {r["status"] for r in rows.values()} == {"ok"} and all(r["sim_s"] > 0 for r in rows.values())


def test_a_log_of_other_parameters_is_not_entered(tmp_path):
    """A log under a trial's id but of other parameters (a ``forcelab trial`` into the directory)
    is run again, not entered."""
    out = tmp_path / "run"
    spec = parse(plate_spec([1.0]))
    other = parse(plate_spec([1.0]).replace("hold_s = 0.05", "hold_s = 0.1"))
    assert [t.trial_id for t in other.trials()] == [t.trial_id for t in spec.trials()]
    run_batch(other, tmp_path / "elsewhere", workers=1)
    (out / "trials").mkdir(parents=True)
    log = trial_paths(tmp_path / "elsewhere", spec.trials()[0].trial_id)[0]
    shutil.copy(log, out / "trials" / log.name)
    summary = run_batch(spec, out, workers=1)
    assert (summary.skipped, summary.ok) == (0, 1)


def test_force_recovers_a_corrupt_index_and_moving_it_away_rebuilds_it(tmp_path):
    out = tmp_path / "run"
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(plate_spec())
    assert subprocess.run(cli("run", str(spec_path), "--out", str(out), "--workers", "1"),
                          capture_output=True, timeout=300).returncode == 0
    index = out / "index.parquet"
    index.write_bytes(b"PAR1 not a parquet file")
    refused = subprocess.run(cli("run", str(spec_path), "--out", str(out), "--workers", "1"), capture_output=True,
                             text=True, timeout=300)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert ("unreadable index" in refused.stderr and "move it away and run again to rebuild it from the trials' logs, "
            "or pass --force to delete it and run every trial again" in refused.stderr), refused.stderr
    # moved away: rebuilt from the logs, nothing run again
    before = _mtimes(out)
    index.rename(tmp_path / "corrupt.parquet")
    rebuilt = subprocess.run(cli("run", str(spec_path), "--out", str(out), "--workers", "1"), capture_output=True,
                             text=True, timeout=300)
    assert rebuilt.returncode == 0 and "2 already done" in rebuilt.stdout, rebuilt.stdout + rebuilt.stderr
    assert _mtimes(out) == before and len(read_index(out)) == 2
    # --force: every trial again, as the message says
    index.write_bytes(b"PAR1 not a parquet file")
    forced = subprocess.run(cli("run", str(spec_path), "--out", str(out), "--workers", "1", "--force"),
                            capture_output=True, text=True, timeout=300)
    assert forced.returncode == 0 and "2 ok" in forced.stdout and "0 already done" in forced.stdout, forced.stderr
    assert {r["status"] for r in read_index(out).values()} == {"ok"} and len(read_index(out)) == 2


def _without_root_override() -> None:
    """In the child before exec: drop the capabilities that let root ignore permission bits
    (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH) from its bounding set, so a 0555 directory stops it as
    it stops any user. For any other user a no-op."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in (1, 2):
        if libc.prctl(24, capability, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def test_a_run_directory_made_read_only_mid_run_ends_in_one_line_and_keeps_what_was_written(tmp_path):
    out = tmp_path / "run"
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(plate_spec([1.0, 1.5, 2.0, 2.5, 3.0, 3.5]))
    run = subprocess.Popen(cli("run", str(spec_path), "--out", str(out), "--workers", "2"), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True, preexec_fn=_without_root_override)
    try:
        deadline = time.monotonic() + 120
        while not (out / "index.parquet").exists() and run.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        for folder in (out / "trials", out):
            folder.chmod(0o555)
        _, stderr = run.communicate(timeout=120)
        lines = said(stderr)
        assert run.returncode == 2, stderr
        assert "Traceback" not in stderr and len(lines) == 1, stderr
        assert f"--out {out}: cannot write" in lines[0] or f"{out}/index.parquet: cannot write" in lines[0], stderr
        rows = read_index(out)  # still read-only: what was written reads
        assert 1 <= len(rows) < 6
        assert all(trial_is_complete(trial_paths(out, trial_id)[0]) for trial_id in rows)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        for folder in (out, out / "trials"):
            folder.chmod(0o755)
    again = subprocess.run(cli("run", str(spec_path), "--out", str(out), "--workers", "2"), capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert len(read_index(out)) == 6 and not list((out / "trials").glob("*.partial"))


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_the_files_of_a_run_and_its_report_respect_the_umask(tmp_path, umask):
    """Every file a run and its report write is 0666 less the umask (0644 under 022), as ``open``
    gives it: not the atomic writer's 0600 temporary file."""
    out = tmp_path / "run"
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(plate_spec([1.0]))
    for command in (cli("run", str(spec_path), "--out", str(out), "--workers", "1"), cli("report", str(out))):
        done = subprocess.run(command, capture_output=True, text=True, timeout=300,
                              preexec_fn=lambda: os.umask(umask))
        assert done.returncode == 0, done.stderr
    files = {str(p.relative_to(out)): stat.S_IMODE(p.stat().st_mode) for p in out.rglob("*") if p.is_file()}
    for name in ("spec.toml", "index.parquet", "metrics.parquet", "report/index.html", "report/report.md",
                 "trials/plate-t1deg-impedance_inner-s0.mcap", "trials/plate-t1deg-impedance_inner-s0.rrd"):
        assert name in files, sorted(files)
    assert {name: oct(mode) for name, mode in files.items() if mode != 0o666 & ~umask} == {}


def test_a_spec_is_built_once_though_the_command_line_and_the_batch_both_check_it(tmp_path, monkeypatch):
    """``forcelab run`` checks the spec before it touches the run directory, and the batch asks
    again: each trial is built (``tasks.build``, ~3 ms) once, not twice."""
    import trials.tasks as tasks
    from trials.batch import check_rundir, prepare

    built = []
    real = tasks.build
    monkeypatch.setattr(tasks, "build", lambda params: built.append(params.trial_id) or real(params))
    spec = parse(plate_spec(tilts=(1.0, 2.0, 3.0)))
    spec.validate()
    todo, *_ = prepare(check_rundir(tmp_path / "run"), spec, force=False)
    assert sorted(built) == sorted(t.trial_id for t in todo) and len(built) == 3
