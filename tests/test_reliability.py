"""What a user meets first: Ctrl-C, two runs into one directory, --force, a live viewer, a
concurrently replaced index, exit statuses that say what happened, and trials that end 'diverged'
with the reason in the index and the log."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from analysis.logs import read_trial
from trials.batch import run_batch
from forcelab.cli import _parser, main
from trials.rundir import read_index, trial_is_complete, trial_paths, write_index
from trials.spec import parse
from forcelab.viewer import _listening

import specs

INTERRUPT_EXIT_S = 5.0  # the bound tested; measured here ~0.4 s (was 22-33 s)


def plate_spec(tilts=(1.0, 3.0), hold=0.1) -> str:
    return specs.plate_spec(tilts, hold, controllers=("impedance_inner", "hybrid_impedance"))


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "forcelab", *args]


def wait_for(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def test_ctrl_c_to_the_process_group_kills_the_workers_at_once(tmp_path):
    """SIGINT to the whole process group, as a terminal sends it, a trial into a 2-worker run of
    eight: exit 130 within the bound, no worker left, nothing partial, every final-named log in the
    index with its .rrd, and a second run finishes exactly the rest."""
    spec = tmp_path / "spec.toml"
    spec.write_text(plate_spec(tilts=(1.0, 2.0, 3.0, 4.0), hold=0.8))
    out = tmp_path / "run"
    process = subprocess.Popen(cli("run", str(spec), "--out", str(out), "--workers", "2"),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    wait_for(lambda: len(read_index(out)) >= 1 if (out / "index.parquet").exists() else False, 120,
             "the first trial")
    family = psutil.Process(process.pid).children(recursive=True)
    workers = [p for p in family if p.ppid() != process.pid]  # forked by the fork server
    assert len(workers) == 2 and all(str(out / ".lock") in [f.path for f in p.open_files()] for p in workers)
    sent = time.monotonic()
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    took = time.monotonic() - sent
    assert process.returncode == 130, stderr
    assert "interrupted; completed trials are kept" in stderr
    assert took < INTERRUPT_EXIT_S, f"exit took {took:.1f} s"
    gone, alive = psutil.wait_procs(family, timeout=2)
    assert not alive, f"left running: {[p.pid for p in alive]} (workers {[p.pid for p in workers]})"
    done = read_index(out)
    finals = sorted(p.stem for p in (out / "trials").glob("*.mcap"))
    assert sorted(done) == finals and 1 <= len(done) < 8, (sorted(done), finals)
    assert not list((out / "trials").glob("*.partial"))
    for trial_id in finals:
        mcap, rrd = trial_paths(out, trial_id)
        assert trial_is_complete(mcap) and rrd.exists(), trial_id
    assert sorted(p.stem for p in (out / "trials").glob("*.rrd")) == finals
    again = subprocess.run(cli("run", str(spec), "--out", str(out), "--workers", "2"), capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{len(done)} already done" in again.stdout and len(read_index(out)) == 8


def test_a_second_run_into_a_held_directory_is_refused_and_a_dead_runs_lock_is_taken_over(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(plate_spec(tilts=(1.0, 2.0, 3.0), hold=0.8))
    out = tmp_path / "run"
    first = subprocess.Popen(cli("run", str(spec), "--out", str(out), "--workers", "1"),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: (out / ".lock").exists() and (out / ".lock").read_text().strip(), 60, "the lock")
        second = subprocess.run(cli("run", str(spec), "--out", str(out), "--workers", "1"),
                                capture_output=True, text=True, timeout=60)
        assert second.returncode == 2, second.stderr
        assert f"in use by another forcelab run (pid {first.pid} on " in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
    finally:
        first.kill()  # dies holding the lock: its file still names it
        first.wait()
    assert (out / ".lock").read_text().startswith(f"{first.pid} ")
    third = subprocess.run(cli("run", str(spec), "--out", str(out), "--workers", "1"), capture_output=True,
                           text=True, timeout=300)
    assert third.returncode == 0, third.stderr
    assert f"took over a stale lock of a run that is gone ({first.pid} " in third.stdout
    assert len(read_index(out)) == 6 and not list((out / "trials").glob("*.partial"))
    assert (out / ".lock").read_text() == ""  # released


def test_force_with_another_spec_removes_the_previous_trials_and_says_how_many(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(_write(tmp_path / "a.toml", plate_spec())), "--out", str(out), "--workers", "1"]) == 0
    assert main(["report", str(out)]) == 0
    other = _write(tmp_path / "b.toml", plate_spec(tilts=(2.0,)))
    assert main(["run", str(other), "--out", str(out), "--workers", "1"]) == 2  # refused without --force
    assert len(list((out / "trials").glob("*.mcap"))) == 4
    capsys.readouterr()
    assert main(["run", str(other), "--out", str(out), "--workers", "1", "--force"]) == 0
    assert "--force removed the logs of 4 trials of the previous run" in capsys.readouterr().out
    files = sorted(p.name for p in (out / "trials").iterdir())
    assert files == sorted(f"plate-t2deg-{c}-s0.{ext}" for c in ("impedance_inner", "hybrid_impedance")
                           for ext in ("mcap", "rrd"))
    assert not (out / "metrics.parquet").exists() and not (out / "report").exists()
    assert sorted(read_index(out)) == sorted(Path(f).stem for f in files if f.endswith(".mcap"))


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_the_index_reads_whole_while_another_thread_replaces_it(tmp_path):
    """300 reads against continuous atomic replacement of a 64-row index: not one read fails
    or sees a mixture (every read has exactly one version's rows). Read by path instead, about a
    quarter of the reads fail, the first of them within the first 40."""
    def rows(version: int) -> dict[str, dict]:
        return {f"t{k}": {"trial_id": f"t{k}", "status": "ok", "reason": "x" * (version % 50),
                          "ticks": version, "wall_s": float(k)} for k in range(64)}

    write_index(tmp_path, rows(0))
    stop, failures, versions = threading.Event(), [], set()

    def writer() -> None:
        version = 1
        while not stop.is_set():
            write_index(tmp_path, rows(version))
            version += 1

    thread = threading.Thread(target=writer)
    thread.start()
    try:
        for _ in range(300):
            try:
                index = read_index(tmp_path)
            except Exception as error:  # noqa: BLE001 - counted, then reported
                failures.append(repr(error))
                continue
            seen = {row["ticks"] for row in index.values()}
            assert len(index) == 64 and len(seen) == 1, seen
            versions |= seen
    finally:
        stop.set()
        thread.join()
    assert failures == []
    assert len(versions) > 10  # the reads really raced the writer


def test_ray_gets_absolute_paths_and_starts_its_own_instance_beside_a_running_one(tmp_path, monkeypatch):
    """With a Ray cluster already running on this machine and a relative --out: a new local
    instance runs the trials, two at once, and the logs land in the run directory, not in the
    workers' own; through either instance they are the local executor's, message for message.
    (The suite's only Ray test: each Ray instance costs seconds to start and stop.)"""
    ray = pytest.importorskip("ray", reason="the Ray executor is optional")
    port = _free_port()
    try:  # a start that fails or times out may have left the cluster's first processes running
        started = subprocess.run(["ray", "start", "--head", f"--port={port}", "--num-cpus=1",
                                  "--include-dashboard=false"], capture_output=True, text=True, timeout=120)
        if started.returncode != 0:
            pytest.skip(f"ray start failed here: {started.stderr.strip()[-200:]}")
        monkeypatch.chdir(tmp_path)
        spec = parse(plate_spec(tilts=(2.0,), hold=0.05))
        summary = run_batch(spec, Path("relative/run"), workers=2, executor="ray")
        assert (summary.ok, summary.diverged, summary.error) == (2, 0, 0)
        assert len(list((tmp_path / "relative" / "run" / "trials").glob("*.mcap"))) == 2
        assert not ray.is_initialized()
        summary = run_batch(spec, Path("relative/cluster"), workers=1, executor="ray", address=f"127.0.0.1:{port}")
        assert (summary.ok, summary.diverged, summary.error) == (2, 0, 0)
        assert len(list((tmp_path / "relative" / "cluster" / "trials").glob("*.mcap"))) == 2
    finally:
        subprocess.run(["ray", "stop", "--force"], capture_output=True, timeout=120)
    run_batch(spec, tmp_path / "local", workers=1)
    local = specs.run_payloads(tmp_path / "local")
    assert specs.run_payloads(tmp_path / "relative" / "run") == local
    assert specs.run_payloads(tmp_path / "relative" / "cluster") == local


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_spawn_streams_to_a_listening_viewer(tmp_path):
    """A gRPC viewer server on a free port: every trial is streamed to it and the run ends."""
    rerun = Path(sys.executable).with_name("rerun")
    if not rerun.exists():
        pytest.skip("the rerun executable is not beside this Python")
    port = _free_port()
    # its own process group: the rerun script starts the server binary as a child, which a kill
    # of the script alone would leave running
    server = subprocess.Popen([str(rerun), "--serve-grpc", "--port", str(port)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_for(lambda: _listening(port), 30, "the viewer server")
        spec = _write(tmp_path / "s.toml", plate_spec(tilts=(2.0,), hold=0.05))
        result = subprocess.run(cli("run", str(spec), "--out", str(tmp_path / "run"), "--spawn",
                                    "--viewer-port", str(port)), capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stderr
        assert "2 ok" in result.stdout and server.poll() is None
    finally:
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()


# --- outcomes ------------------------------------------------------------------------------------

def test_a_protective_stop_brakes_the_arm_and_the_trial_ends_diverged(tmp_path, capsys):
    """joint_pd pressed into the bore with a 40 N protective stop: tripped, the drives are cut,
    the arm stops within the logged 0.2 s, and the run still exits 0 (a physical result)."""
    spec = _write(tmp_path / "s.toml", """
[defaults]
speed_mps = 0.04
hold_s = 0.5
protective_stop_n = 40.0
[[grid]]
controller = ["joint_pd"]
""")
    out = tmp_path / "run"
    assert main(["run", str(spec), "--out", str(out), "--workers", "1"]) == 0
    stdout = capsys.readouterr().out
    assert "0 ok, 1 diverged, 0 error" in stdout
    row = next(iter(read_index(out).values()))
    assert row["status"] == "diverged" and row["reason"].startswith("protective stop: wrist force")
    log = read_trial(trial_paths(out, row["trial_id"])[0], topics=["/joint_state", "/wrench"])
    assert log.complete and log.outcome["status"] == "diverged" and log.outcome["reason"] == row["reason"]
    joints = log.topics["/joint_state"]
    t = joints["t"].to_numpy()
    assert t[-1] == pytest.approx(row["stop_t_s"] + 0.2, abs=2e-3)
    braked = joints.filter(joints["t"] > row["stop_t_s"])
    assert np.all(braked.select("tau0", "tau1", "tau2").to_numpy() == 0.0)  # the drives are cut
    last = joints.tail(20).select("qd0", "qd1", "qd2").to_numpy()
    assert np.abs(last).max() < 1e-3  # at rest on its brakes
    force = np.hypot(log.topics["/wrench"]["fy"].to_numpy(), log.topics["/wrench"]["fz"].to_numpy())
    tripped_at = np.flatnonzero(force > 40.0)
    assert tripped_at.size and t[tripped_at[0]] <= row["stop_t_s"]


def test_a_controller_fault_held_past_its_limit_ends_the_trial_diverged(tmp_path, monkeypatch, capsys):
    """The wrist sensor starts reporting NaN at 0.3 s: the law holds its torque and logs the fault
    each tick; 20 ms later the trial ends diverged, naming the fault."""
    from sim2d.sensor import WristSensor

    real_read = WristSensor.read
    ticks = {"n": 0}

    def failing_read(self, wrench):
        ticks["n"] += 1
        reported, clipped = real_read(self, wrench)
        return (reported * np.nan if ticks["n"] > 300 else reported), clipped

    monkeypatch.setattr(WristSensor, "read", failing_read)
    out = tmp_path / "run"
    assert main(["run", str(_write(tmp_path / "s.toml", plate_spec(tilts=(2.0,))[:-1].replace(
        '"impedance_inner", "hybrid_impedance"', '"impedance_inner"'))), "--out", str(out), "--workers", "1"]) == 0
    row = next(iter(read_index(out).values()))
    assert row["status"] == "diverged"
    assert row["reason"] == "controller fault non_finite_wrench held for 20 ms from t = 0.300 s"
    status = read_trial(trial_paths(out, row["trial_id"])[0], topics=["/controller_status"]).topics["/controller_status"]
    faults = status.filter(status["fault"] != "")
    assert faults["fault"].unique().to_list() == ["non_finite_wrench"]
    assert faults["t"].min() == pytest.approx(0.3) and faults.height == 21
    assert "1 diverged" in capsys.readouterr().out


def test_a_software_failure_is_an_error_and_the_run_exits_1(tmp_path, monkeypatch, capsys):
    from sim2d.chipmunk_plant import ChipmunkPlant

    def broken(self, tau, external_wrench=None):
        raise RuntimeError("a bug")

    monkeypatch.setattr(ChipmunkPlant, "step", broken)
    out = tmp_path / "run"
    assert main(["run", str(_write(tmp_path / "s.toml", plate_spec())), "--out", str(out), "--workers", "1"]) == 1
    stdout = capsys.readouterr().out
    assert "0 ok, 0 diverged, 4 error" in stdout and "error plate-t1deg-impedance_inner-s0: RuntimeError: a bug" in stdout
    assert {r["status"] for r in read_index(out).values()} == {"error"}
    assert not list((out / "trials").iterdir())  # no log of a failed program
    monkeypatch.undo()
    assert main(["run", str(tmp_path / "s.toml"), "--out", str(out), "--workers", "1"]) == 0  # errors are retried
    assert {r["status"] for r in read_index(out).values()} == {"ok"}


def test_every_flag_of_every_command_has_help():
    parser = _parser()
    commands = parser._subparsers._group_actions[0].choices
    for name, sub in commands.items():
        for action in sub._actions:
            if action.dest == "help":
                continue
            assert action.help and action.help.strip(), f"forcelab {name} {action.option_strings or action.dest}"


def test_tune_leaves_no_scratch_behind_unless_asked(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["tune", "impedance_inner", "--gains", "kd_compliant", "--clearance-mm", "1", "--misalignment-mm", "-4",
            "--speed-mps", "0.05", "--popsize", "1", "--maxiter", "0", "--workers", "1"]
    assert main([*args, "--out", "g.toml"]) == 0
    assert "in a temporary directory, removed at the end" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.toml"]
    assert main([*args, "--out", "h.toml", "--scratch", "evals"]) == 0
    assert f"kept in {tmp_path / 'evals'}" in capsys.readouterr().out
    assert list((tmp_path / "evals").glob("eval-*/trials/*.mcap"))


def test_a_run_with_every_trial_done_rewrites_nothing(tmp_path):
    spec = parse(plate_spec(tilts=(2.0,), hold=0.05))
    out = tmp_path / "run"
    run_batch(spec, out, workers=1)
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*") if p.is_file() and p.name != ".lock"}
    summary = run_batch(spec, out, workers=1)
    assert (summary.skipped, summary.ok) == (2, 0)
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*") if p.is_file() and p.name != ".lock"}
    assert after == before


def test_ctrl_c_stops_a_report_on_the_pool_and_leaves_nothing_partial(tmp_path):
    """SIGINT to ``forcelab report --workers 2``'s process group while its workers read logs:
    exit 130 at once, no process of it left, no metrics.parquet (it had none), nothing partial."""
    spec = tmp_path / "spec.toml"
    spec.write_text(specs.plate_spec(tilts=(1.0,), hold=0.05))
    out = tmp_path / "run"
    assert main(["run", str(spec), "--out", str(out), "--workers", "1"]) == 0
    log = next((out / "trials").glob("*.mcap"))
    for k in range(150):  # logs no index row names: each analysed, enough to keep two workers busy
        os.link(log, out / "trials" / f"copy-{k}.mcap")
    process = subprocess.Popen(cli("report", str(out), "--workers", "2"), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    me = psutil.Process(process.pid)
    wait_for(lambda: len([p for p in me.children(recursive=True) if p.ppid() != process.pid]) >= 2, 120,
             "the report's workers")
    family = me.children(recursive=True)
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "forcelab report: interrupted; nothing half-written is left" in stderr
    _, alive = psutil.wait_procs(family, timeout=2)
    assert not alive, f"left running: {[p.pid for p in alive]}"
    assert not (out / "metrics.parquet").exists()
    assert [p.name for p in out.rglob("*") if p.name.endswith((".tmp", ".partial"))] == []
