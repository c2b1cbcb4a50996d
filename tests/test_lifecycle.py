"""A run ends whole, however it ends: Ctrl-C at any moment (also on a loaded machine), its lead
SIGKILLed mid-trial, a ``forcelab trial`` whose parent dies. Nothing of the run keeps running or
writing, nothing partial stays, and a resume completes it as if it had never been stopped."""

from __future__ import annotations

import fcntl
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest
from mcap.reader import make_reader

from trials.rundir import read_index, trial_is_complete, trial_of, trial_paths

from specs import plate_spec

INTERRUPTED = "forcelab run: interrupted; completed trials are kept, run again to resume"
# The lead's work after Ctrl-C (kill and reap the workers, reconcile, rewrite the index, exit) is
# ~0.05 s of CPU; on 2 cores shared with 4 busy loops and 2 workers it gets about a third of one,
# ~0.15 s of wall time. Measured under that load plus other users' (load average 6-17): median
# 0.2 s, worst 0.6 s of 80. The bound is the one promised, 1 s.
CTRL_C_EXIT_S = 1.0
# After the lead is SIGKILLed: the fork server dies with it (parent-death signal), its workers with
# the fork server, each unwinding its trial (~0.05 s of CPU, the partial files removed). Measured
# 0.1-0.35 s at load 11; the bound promised is 2 s.
KILLED_RUN_ENDS_S = 2.0
# the processes of a run that are not workers, after its lead's exit: the resource tracker and a fork
# server spawned in the moment of the Ctrl-C end once their interpreter has started, which at
# this load took up to ~2 s (their start-up, ~0.2 s of CPU)
FAMILY_ENDS_S = 3.0
# the command as the console script runs it: under ``python -m``, CPython 3.11 turns a Ctrl-C
# caught after it interrupted a string ``exec`` (dataclasses) into a death by SIGINT
FORCELAB = [sys.executable, "-c", "import sys; from forcelab.cli import main; sys.exit(main())"]


def _write_spec(tmp_path: Path, hold: float) -> Path:
    spec = tmp_path / "spec.toml"
    spec.write_text(plate_spec((1.5, 2.5), hold, ("impedance_inner", "hybrid_impedance")))  # dots in the ids
    return spec


class _Family:
    """Every process of a run seen so far (psutil, polled), and the trials' files as they appear."""

    def __init__(self, lead: subprocess.Popen, trials: Path) -> None:
        self.lead, self.trials = lead, trials
        self.seen: dict[int, psutil.Process] = {}
        self.workers: set[int] = set()
        self.partials_seen: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while not self._stop.is_set():
            try:
                for child in psutil.Process(self.lead.pid).children(recursive=True):
                    if child.pid not in self.seen:
                        self.seen[child.pid] = child
                        if child.ppid() != self.lead.pid:  # forked by the fork server
                            self.workers.add(child.pid)
            except psutil.Error:
                pass
            if self.trials.is_dir():
                self.partials_seen |= {p.name for p in self.trials.glob("*.partial")}
            time.sleep(0.005)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()




def _running(process: psutil.Process) -> bool:
    try:
        return process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _still_running(processes, timeout_s: float) -> list[int]:
    """The pids of ``processes`` still running after up to ``timeout_s`` (a zombie has ended: an
    orphan's is reaped by whoever adopted it, maybe late)."""
    deadline = time.monotonic() + timeout_s
    while (left := [p.pid for p in processes if _running(p)]) and time.monotonic() < deadline:
        time.sleep(0.005)
    return left


def _wait_for(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def _files(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


def _check_consistent(out: Path) -> list[str]:
    """Nothing partial, every final-named log complete and in the index: the finished trials."""
    trials = out / "trials"
    assert not list(trials.glob("*.partial")), sorted(p.name for p in trials.iterdir())
    finals = sorted(p.stem for p in trials.glob("*.mcap"))
    assert sorted(read_index(out)) == finals
    for trial_id in finals:
        assert trial_is_complete(trial_paths(out, trial_id)[0]), trial_id
    return finals


def test_a_file_names_its_trial_whatever_dots_the_id_holds():
    trial = "peg-c0.5mm-impedance_inner-s0"
    for name in (f"{trial}.mcap", f"{trial}.rrd", f"{trial}.mcap.partial", f"{trial}.rrd.partial"):
        assert trial_of(Path(name)) == trial, name
    for name in (".mcap", "notes.txt", f"{trial}.partial", ".index.parquet.x.tmp"):
        assert trial_of(Path(name)) is None, name


# the moments a Ctrl-C lands in, by what the run has visibly done (a time alone would say nothing on a
# machine whose load changes): the first child process (the fork server starting), the first worker
# (its preload done), a trial being written, the index just replaced
STAGES = ("start-up", "pool", "mid-trial", "index")


@pytest.mark.slow
def test_ctrl_c_at_any_moment_on_a_loaded_machine_ends_the_run_within_a_second(tmp_path):
    """20 runs of 2 workers on a machine loaded with twice as many busy loops as it has cores;
    Ctrl-C to the process group at each of the moments above in turn, then a few ms to 0.3 s
    later: exit 130 within the bound, with the one line; no worker nor the fork server left; no
    file of the run changes after; nothing partial; every final log complete and indexed."""
    spec = _write_spec(tmp_path, hold=0.8)
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2 * (os.cpu_count() or 1))]
    latencies, ended = [], []
    try:
        for attempt in range(20):
            stage = STAGES[attempt % len(STAGES)]
            out = tmp_path / f"run{attempt}"
            with open(tmp_path / f"err{attempt}.txt", "w") as stderr:
                lead = subprocess.Popen([*FORCELAB, "run", str(spec), "--out", str(out), "--workers", "2"],
                                        stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)
            family = _Family(lead, out / "trials")
            index = out / "index.parquet"
            reached = {"start-up": lambda: family.seen, "pool": lambda: family.workers,
                       "mid-trial": lambda: family.partials_seen,
                       "index": lambda: index.exists()}[stage]
            _wait_for(reached, 120, stage)
            time.sleep((attempt // len(STAGES)) * 0.075)  # 0, 75, 150, 225, 300 ms past the moment
            sent = time.monotonic()
            os.killpg(lead.pid, signal.SIGINT)
            lead.wait(30)
            took = time.monotonic() - sent
            workers_left = [pid for pid in family.workers if _running(family.seen[pid])]
            family.stop()
            latencies.append(took)
            print(f"{stage} +{(attempt // len(STAGES)) * 75} ms: exit after {took:.3f} s", flush=True)
            message = (tmp_path / f"err{attempt}.txt").read_text().replace("\r", "\n").strip().splitlines()
            assert lead.returncode == 130 and message[-1] == INTERRUPTED, (stage, lead.returncode, message[-3:])
            assert took < CTRL_C_EXIT_S, f"{stage}: exit took {took:.2f} s"
            assert not workers_left, f"{stage}: workers left running {workers_left}"
            # the rest: the fork server (killed at the lead's exit, or if spawned in the very moment of
            # the Ctrl-C, ending at its first import) and multiprocessing's resource tracker (ending
            # once its pipe closes), neither of which writes anything
            left = _still_running(family.seen.values(), FAMILY_ENDS_S)
            assert not left, f"{stage}: left running {left}"
            ended.append(time.monotonic() - sent)
            if out.is_dir() and (out / "trials").is_dir():
                before = _files(out)
                time.sleep(0.2)
                assert _files(out) == before
                _check_consistent(out)
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()
    for what, times in (("the lead's exit", latencies), ("the last process's end", ended)):
        print(f"\nCtrl-C to {what}, {len(times)} runs: median {statistics.median(times):.3f} s, "
              f"max {max(times):.3f} s, all {sorted(round(t, 3) for t in times)}")


def _messages(mcap: Path) -> tuple[list, list]:
    """Every message of the log (topic, log and publish time, bytes) and every metadata record."""
    with open(mcap, "rb") as stream:
        reader = make_reader(stream)
        messages = [(channel.topic, message.log_time, message.publish_time, message.data)
                    for _, channel, message in reader.iter_messages(log_time_order=False)]
    with open(mcap, "rb") as stream:
        metadata = [(record.name, dict(record.metadata)) for record in make_reader(stream).iter_metadata()]
    return messages, metadata


@pytest.mark.slow
def test_a_run_whose_lead_is_sigkilled_leaves_nothing_running_and_resumes_to_the_same_logs(tmp_path):
    """20 times: SIGKILL the lead of a 2-worker run while a trial is being written. Within the bound
    no process of the run is alive (the workers held the run's lock while they lived), no file under
    the run directory changes after, nothing partial stays; a resume completes the run, and every
    log holds the same messages on every channel, and the same metadata records, as an
    uninterrupted run's."""
    spec = _write_spec(tmp_path, hold=0.1)
    reference = tmp_path / "reference"
    done = subprocess.run([*FORCELAB, "run", str(spec), "--out", str(reference), "--workers", "2"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    expected = {p.stem: _messages(p) for p in (reference / "trials").glob("*.mcap")}
    assert len(expected) == 4
    for attempt in range(20):
        out = tmp_path / f"run{attempt}"
        lead = subprocess.Popen([*FORCELAB, "run", str(spec), "--out", str(out), "--workers", "2"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        family = _Family(lead, out / "trials")
        _wait_for(lambda: family.partials_seen and len(family.workers) == 2, 120, "a trial being written")
        time.sleep((attempt % 5) * 0.05)
        holders = [pid for pid in family.workers if _running(family.seen[pid]) and any(
            f.path == str(out / ".lock") for f in family.seen[pid].open_files())]
        lead.kill()
        lead.wait()
        family.stop()
        left = _still_running(family.seen.values(), KILLED_RUN_ENDS_S)
        assert not left, f"left running: {left} (workers {sorted(family.workers)})"
        assert holders, "no worker held the run's lock"
        before = _files(out)
        time.sleep(0.3)
        assert _files(out) == before
        assert not list((out / "trials").glob("*.partial"))
        again = subprocess.run([*FORCELAB, "run", str(spec), "--out", str(out), "--workers", "2"],
                               capture_output=True, text=True, timeout=300)
        assert again.returncode == 0, again.stderr
        assert "took over a stale lock" in again.stdout
        assert _check_consistent(out) == sorted(expected)
        for trial_id, messages in expected.items():
            assert _messages(trial_paths(out, trial_id)[0]) == messages, trial_id


def test_a_trial_whose_parent_is_killed_ends_and_removes_its_partial_files(tmp_path):
    """``forcelab trial`` started by a shell that is SIGKILLed mid-trial: the trial ends within a
    second (SIGTERM from the kernel), its partial files removed, its lock released."""
    out = tmp_path / "out"
    command = " ".join([*(f"'{part}'" for part in FORCELAB), "trial", "--out", str(out), "--scene", "plate",
                        "--tilt-deg", "1.5", "--hold-s", "20"])
    shell = subprocess.Popen(["sh", "-c", f"{command} 2>{tmp_path / 'err.txt'}; sleep 60"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_for(lambda: list((out / "trials").glob("*.partial")) if (out / "trials").is_dir() else False, 60,
                  "the trial's partial files")
        trial = psutil.Process(shell.pid).children()[0]
        shell.kill()
        shell.wait()
        assert not _still_running([trial], 1.0), f"the trial outlived its parent: {(tmp_path / 'err.txt').read_text()[-2000:]}"
        assert sorted(p.name for p in (out / "trials").iterdir()) == []
        assert (out / ".lock").read_text() == ""
    finally:
        os.killpg(shell.pid, signal.SIGKILL)


def test_a_lock_still_held_by_a_killed_runs_processes_is_refused(tmp_path):
    """A run directory whose lead is dead but whose lock a process of that run still holds (a
    worker): refused in one line, exit 2; taken over once that process is gone."""
    out = tmp_path / "run"
    (out / "trials").mkdir(parents=True)
    dead = subprocess.Popen(["true"])
    dead.wait()
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.write(fd, f"{dead.pid} {socket.gethostname()}\n".encode())
    worker = subprocess.Popen(["sleep", "60"], pass_fds=[fd])  # shares the lock's open file
    os.close(fd)
    spec = _write_spec(tmp_path, hold=0.05)
    try:
        refused = subprocess.run([*FORCELAB, "run", str(spec), "--out", str(out), "--workers", "1"],
                                 capture_output=True, text=True, timeout=120)
        assert refused.returncode == 2
        assert refused.stderr.strip() == (f"forcelab run: --out {out}: processes of a killed forcelab run "
                                          f"(pid {dead.pid}) still hold it; wait for them to end or use another --out")
        assert sorted(p.name for p in out.rglob("*")) == [".lock", "trials"]
    finally:
        worker.kill()
        worker.wait()
    taken = subprocess.run([*FORCELAB, "run", str(spec), "--out", str(out), "--workers", "1"],
                           capture_output=True, text=True, timeout=120)
    assert taken.returncode == 0, taken.stderr
    assert f"took over a stale lock of a run that is gone ({dead.pid} " in taken.stdout
