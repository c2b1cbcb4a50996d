"""Every boundary that takes input refuses bad input the same way: one line on stderr naming the
field (or path, or address) and the value, exit status 2, and no file that existed changed, moved
or appeared, beside a finished run directory that must survive every one of them."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from trials.batch import run_batch
from forcelab.cli import main
from trials.rundir import RunLock
from trials.spec import PRESETS, load, parse

from specs import plate_spec

SHORT = plate_spec()
GRID = '[[grid]]\ncontroller = ["impedance_inner"]\n'
SPECS = {
    "non_utf8.toml": b'name = "caf\xe9"\n' + GRID.encode(),
    "not_toml.toml": b"[defaults\nseed = 1\n",
    "empty.toml": b"",
    "bare_grid.toml": b"[[grid]]\n",
    "defaults_only.toml": b"[defaults]\nseed = 1\n",
    "typo.toml": b"[defaults]\nclearence_mm = 1.0\n" + GRID.encode(),
    "negative.toml": b"[defaults]\nclearance_mm = -1.0\n" + GRID.encode(),
    "wide.toml": b"[defaults]\nclearance_mm = 'wide'\n" + GRID.encode(),
    "zero_md.toml": b"[gains.impedance]\nmd = [0.0, 0.0, 0.0]\n[[grid]]\ncontroller = ['impedance']\n",
    "steps.toml": b"[gains.hybrid_pf]\nswitch_steps = 2.7\n[[grid]]\ncontroller = ['hybrid_pf']\n",
    "time_step.toml": b"[gains.hybrid_pf]\nswitch_step_s = 0.1\n[[grid]]\ncontroller = ['hybrid_pf']\n",
    "unread_gain.toml": b"[gains.hybrid_impedance]\nkpf = 1\n[[grid]]\ncontroller = ['hybrid_impedance']\n",
    "pid.toml": b"[[grid]]\ncontroller = ['pid']\n",
    "gain_set.toml": b"[[grid]]\ncontroller = ['hybrid_pf']\ngain_set = ['tuned']\n",
    "stop.toml": b"[defaults]\nprotective_stop_n = -5.0\n" + GRID.encode(),
    "short_path.toml": b"[defaults]\nscene = 'plate'\napproach_mm = 1.0\npress_mm = 1.0\n" + GRID.encode(),
    "other.toml": SHORT.replace("[1.0, 2.0]", "[3.0]").encode(),
    "recordings.toml": b"recordings = 'yes'\n" + GRID.encode(),
    "delay.toml": SHORT.replace("[[grid]]", "sensor_delay_ticks = 1000000000\n[[grid]]").encode(),
    "delay_fraction.toml": b"[defaults]\nsensor_delay_ticks = 2.5\n" + GRID.encode(),
    "hold.toml": b"[defaults]\nhold_s = 1e9\n" + GRID.encode(),
    "slow.toml": b"[defaults]\nspeed_mps = 1e-5\n" + GRID.encode(),
    "substeps.toml": b"[defaults]\nsubsteps = 100000\n" + GRID.encode(),
    "engine.toml": b"[defaults]\nengine = 'bullet'\n" + GRID.encode(),
    "rotor_negative.toml": b"[defaults]\nengine = 'mujoco'\nrotor_inertia_j2_kgm2 = -0.1\n" + GRID.encode(),
    "rotor_chipmunk.toml": b"[defaults]\nrotor_inertia_j1_kgm2 = 0.1\n" + GRID.encode(),
    # 10^6 trials: refused from the axes' lengths, before one is expanded (which would take minutes)
    "million.toml": ("[defaults]\nscene = 'plate'\n" + GRID + "seed = [" + ", ".join(map(str, range(1000))) + "]\ntilt_deg = ["
                     + ", ".join(f"{t}.0" for t in range(1000)) + "]\n").encode(),
}

# (case id, command line with {run}, {spec:NAME}, {file}, {tmp}, {empty} placeholders, expected text)
CASES = [
    ("workers-zero", "run {spec:short.toml} --out {run} --workers 0", "--workers: must be an integer >= 1, got 0"),
    ("workers-text", "run {spec:short.toml} --out {run} --workers two", "must be an integer >= 1, got 'two'"),
    ("scale-zero", "run {spec:short.toml} --out {run} --scale 0", "--scale: must be an integer >= 1, got 0"),
    ("scale-large", "run {spec:short.toml} --out {run} --scale 100000", "its grids name 200000 trials at --scale 100000, above the limit of 10000"),
    ("grid-large", "run {spec:million.toml} --out {run}", "its grids name 1000000 trials, above the limit of 10000 (hours of the machine, gigabytes of logs); pass --large-grid"),
    ("executor", "run {spec:short.toml} --out {run} --executor slurm", "--executor must be one of local, ray, got 'slurm'"),
    ("address-alone", "run {spec:short.toml} --out {run} --address 127.0.0.1:6379", "--address 127.0.0.1:6379: only with --executor ray"),
    ("address-form", "run {spec:short.toml} --out {run} --executor ray --address nowhere", "--address must be HOST:PORT"),
    ("address-dead", "run {spec:short.toml} --out {run} --executor ray --address 127.0.0.1:1", "--address 127.0.0.1:1: no Ray cluster answers there"),
    ("spec-missing", "run {tmp}/missing.toml --out {run}", "no such file or preset"),
    ("spec-directory", "run {tmp} --out {run}", "no such file or preset"),
    ("spec-not-utf8", "run {spec:non_utf8.toml} --out {run}", "not UTF-8 text (byte 0xe9"),
    ("spec-not-toml", "run {spec:not_toml.toml} --out {run}", "not valid TOML"),
    ("spec-empty", "run {spec:empty.toml} --out {run}", "no [[grid]] table"),
    ("spec-bare-grid", "run {spec:bare_grid.toml} --out {run}", "grid[0] is empty"),
    ("spec-no-grid", "run {spec:defaults_only.toml} --out {run}", "no [[grid]] table"),
    ("spec-unknown-field", "run {spec:typo.toml} --out {run}", "unknown field defaults.clearence_mm"),
    ("spec-negative", "run {spec:negative.toml} --out {run}", "clearance_mm must be a finite number > 0, got -1.0"),
    ("spec-type", "run {spec:wide.toml} --out {run}", "clearance_mm must be a float, got 'wide'"),
    ("spec-zero-divisor", "run {spec:zero_md.toml} --out {run}", "gains.md must be > 0 (the law divides by it), got (0.0, 0.0, 0.0)"),
    ("spec-fraction", "run {spec:steps.toml} --out {run}", "gains.switch_steps must be an integer, got 2.7"),
    ("spec-removed-gain", "run {spec:time_step.toml} --out {run}", "gains.switch_step_s is not a gain of this controller"),
    ("spec-unread-gain", "run {spec:unread_gain.toml} --out {run}", "gains.kpf is not a gain of this controller"),
    ("spec-controller", "run {spec:pid.toml} --out {run}", "controller must be one of"),
    ("spec-engine", "run {spec:engine.toml} --out {run}", "spec field engine must be one of chipmunk, mujoco, got 'bullet'"),
    ("spec-rotor-negative", "run {spec:rotor_negative.toml} --out {run}", "spec field rotor_inertia_j2_kgm2 must be >= 0, got -0.1"),
    ("spec-rotor-chipmunk", "run {spec:rotor_chipmunk.toml} --out {run}",
     "spec field rotor_inertia_j1_kgm2 must be 0 on the chipmunk engine (it cannot model a rotor's reflected inertia), got 0.1"),
    ("spec-gain-set", "run {spec:gain_set.toml} --out {run}", "gain_set 'tuned' is not defined"),
    ("spec-stop", "run {spec:stop.toml} --out {run}", "protective_stop_n must be >= 0, got -5.0"),
    ("spec-path", "run {spec:short_path.toml} --out {run}", "speed_mps 0.01 cannot be reached on a 2 mm path"),
    ("spec-delay", "run {spec:delay.toml} --out {run}", "spec field sensor_delay_ticks must be at most the trial's 1250 ticks (the controller would see only its first reading), got 1000000000"),
    ("spec-int", "run {spec:delay_fraction.toml} --out {run}", "spec field sensor_delay_ticks must be an int, got 2.5"),
    ("spec-hold", "run {spec:hold.toml} --out {run}", "spec field hold_s must be <= 60 (the longest trial, s), got 1000000000.0"),
    ("spec-duration", "run {spec:slow.toml} --out {run}", "the trial would last 5702 s (a 57 mm path at speed_mps 1e-05, then hold_s 1), above the limit of 60 s"),
    ("spec-substeps", "run {spec:substeps.toml} --out {run}", "spec field substeps must be from 1 to 100, got 100000"),
    ("spec-recordings", "run {spec:recordings.toml} --out {run}", "spec: recordings must be true or false, got 'yes'"),
    ("recordings-value", "run {spec:short.toml} --out {run} --recordings=no", "--recordings/--no-recordings: ignored explicit argument 'no'"),
    ("recordings-both", "run {spec:short.toml} --out {run} --recordings --no-recordings", "--recordings and --no-recordings contradict each other"),
    ("recordings-resume", "run {spec:short.toml} --out {run} --no-recordings", "--no-recordings: {run} was started with recordings = true"),
    ("out-file", "run {spec:short.toml} --out {file}", "exists and is not a directory"),
    ("out-under-file", "run {spec:short.toml} --out {file}/sub", "cannot create it"),
    ("out-empty", "run {spec:short.toml} --out {empty}", "--out: must name a path, got ''"),
    ("out-in-run-trials", "run {spec:short.toml} --out {run}/trials/x", "--out {run}/trials/x: inside the run directory {run}"),
    ("out-in-run-report", "run {spec:short.toml} --out {run}/report", "inside the run directory {run}"),
    ("out-other-spec", "run {spec:other.toml} --out {run}", "holds a run of a different spec"),
    ("out-locked", "run {spec:short.toml} --out {run} --workers 1", "in use by another forcelab run (pid"),
    ("spawn-no-viewer", "run {spec:short.toml} --out {run} --spawn --viewer-port 9", "--spawn: no Rerun viewer is listening on port 9"),
    ("trial-controller", "trial --out {tmp}/t --controller nope", "controller must be one of"),
    ("trial-negative", "trial --out {tmp}/t --clearance-mm -1", "clearance_mm must be a finite number > 0, got -1.0"),
    ("trial-iterations", "trial --out {tmp}/t --solver-iterations 0", "spec field solver_iterations must be from 1 to 300, got 0"),
    ("trial-iterations-max", "trial --out {tmp}/t --solver-iterations 100000", "spec field solver_iterations must be from 1 to 300, got 100000"),
    ("trial-seed-max", "trial --out {tmp}/t --seed 100000000000000000000", "spec field seed must be from 0 to 9223372036854775807"),
    ("trial-recordings-both", "trial --out {tmp}/t --no-recordings --recordings", "--no-recordings and --recordings contradict each other"),
    ("trial-adc-bits", "trial --out {tmp}/t --sensor-adc-bits 40", "spec field sensor_adc_bits must be from 0 (none) to 32, got 40"),
    ("trial-damping", "trial --out {tmp}/t --env-damping-ratio -1", "spec field env_damping_ratio must be >= 0, got -1.0"),
    ("trial-switch-margin", "trial --out {tmp}/t --switch-margin-mm -1", "spec field switch_margin_mm must be >= 0, got -1.0"),
    ("trial-peg-tilt", "trial --out {tmp}/t --peg-tilt-deg 50", "spec field peg_tilt_deg must be within (-45, 45), got 50.0"),
    ("trial-out-file", "trial --out {file} --scene plate", "exists and is not a directory"),
    ("trial-out-empty", "trial --out {empty} --scene plate", "--out: must name a path, got ''"),
    ("trial-out-in-run", "trial --out {run}/trials --scene plate", "inside the run directory {run}"),
    ("trial-gain-set", "trial --out {tmp}/t --gain-set tuned", "unrecognized arguments: --gain-set"),
    ("trial-zero-md", "trial --out {tmp}/t --controller impedance --gains {zero_md}", "gains.md must be > 0"),
    ("trial-gains-json", "trial --out {tmp}/t --gains nope", "--gains: must be a JSON object of gain names"),
    ("trial-boolean", "trial --out {tmp}/t --friction maybe", "expected true or false, got 'maybe'"),
    ("view-missing", "view {tmp}/nowhere", "{tmp}/nowhere: no such run directory or log"),
    ("view-no-trial-id", "view {run}", "a run directory; name the trial too"),
    ("view-unknown-trial", "view {run} plate-t9deg-impedance_inner-s0", "no log of trial 'plate-t9deg-impedance_inner-s0'"),
    ("view-unknown-trial-file", "view {run} plate-t9deg-impedance_inner-s0.mcap", "no log of trial 'plate-t9deg-impedance_inner-s0' ("),
    ("view-trial-id-path", "view {run} ../../notes", "TRIAL_ID '../../notes': not a trial id"),
    ("view-not-mcap", "view {file}", "not a .mcap log (nor a run directory)"),
    ("view-log-and-id", "view {tmp}/fake.mcap plate-t1deg-impedance_inner-s0", "only with a run directory"),
    ("view-not-a-log", "view {tmp}/fake.mcap", "fake.mcap: not an MCAP file (bad magic bytes)"),
    ("view-port", "view {run} plate-t1deg-impedance_inner-s0 --spawn --viewer-port 0", "--viewer-port: must be an integer >= 1, got 0"),
    ("report-missing", "report {tmp}/nowhere", "no such run directory"),
    ("report-empty", "report {empty}", "rundir: must name a path, got ''"),
    ("report-file", "report {file}", "not a directory"),
    ("tune-controller", "tune pid --out {tmp}/g.toml", "controller must be one of"),
    ("tune-gain", "tune hybrid_pf --out {tmp}/g.toml --gains kpff", "kpff is not a gain of hybrid_pf"),
    ("tune-clearance", "tune hybrid_pf --out {tmp}/g.toml --clearance-mm -1", "--clearance-mm must be > 0"),
    ("tune-large", "tune hybrid_pf --out {tmp}/g.toml --maxiter 100000", "the search runs up to 3200036 trials, above the limit of 10000; pass --large-grid"),
]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> dict[str, Path]:
    """A finished run directory, the spec files above and an ordinary file."""
    tmp = tmp_path_factory.mktemp("bad-input")
    (tmp / "short.toml").write_text(SHORT)
    for name, data in SPECS.items():
        (tmp / name).write_bytes(data)
    (tmp / "notes.txt").write_text("not a run directory\n")
    (tmp / "fake.mcap").write_text("not a log\n")
    run = tmp / "run"
    summary = run_batch(parse(SHORT), run, workers=1)
    assert summary.ok == 2
    return {"tmp": tmp, "run": run, "file": tmp / "notes.txt"}


def snapshot(root: Path) -> dict[str, tuple]:
    """Every file's mtime and content; the run's lock file by content only (a refused run holds
    the lock while it checks the directory, and leaves it as it found it: empty)."""
    return {str(p.relative_to(root)): (None if p.name == ".lock" else p.stat().st_mtime_ns,
                                       hashlib.sha1(p.read_bytes()).hexdigest())
            for p in sorted(root.rglob("*")) if p.is_file()}


def command(template: str, ws: dict[str, Path]) -> list[str]:
    out = []
    for word in template.split():
        if word.startswith("{spec:"):
            word = str(ws["tmp"] / word[len("{spec:"):-1])
        word = word.format(run=ws["run"], file=ws["file"], tmp=ws["tmp"], zero_md='{"md":[0,0,0]}', empty="")
        out.append(word)
    return out


@pytest.mark.parametrize("case, template, message", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(case, template, message, workspace, capsys, monkeypatch):
    if case == "address-dead":
        pytest.importorskip("ray", reason="the Ray executor is optional")
    if case == "spawn-no-viewer":  # the viewer this starts cannot open a window
        for name in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
            monkeypatch.delenv(name, raising=False)
    before = snapshot(workspace["tmp"])
    lock = RunLock(workspace["run"]).acquire() if case == "out-locked" else None
    try:
        status = main(command(template, workspace))
    finally:
        if lock is not None:
            lock.release()
    err = capsys.readouterr().err
    assert status == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert message.replace("{run}", str(workspace["run"])).replace("{tmp}", str(workspace["tmp"])) in err, err
    if lock is not None:
        assert str(os.getpid()) in err  # the holder is named
    assert snapshot(workspace["tmp"]) == before


def _read_only(command_line: list[str], directory: Path) -> list[str]:
    """The command run with ``directory`` read-only: chmod for a user, a private read-only bind
    mount for root (whom permission bits do not stop)."""
    if os.geteuid() != 0:
        return command_line
    if shutil.which("unshare") is None:
        pytest.skip("root without unshare: cannot make a directory read-only")
    quoted = " ".join(f"'{w}'" for w in command_line)
    return ["unshare", "-m", "sh", "-c",
            f"mount --bind '{directory}' '{directory}' && mount -o remount,bind,ro '{directory}' && exec {quoted}"]


def test_a_read_only_run_directory_is_one_line_exit_2(workspace):
    """Even with every trial done: the run cannot write its index or take its lock there."""
    run = workspace["run"]
    before = snapshot(run)
    cli = [sys.executable, "-m", "forcelab", "run", str(workspace["tmp"] / "short.toml"), "--out", str(run),
           "--workers", "1"]
    mode = run.stat().st_mode
    if os.geteuid() != 0:
        run.chmod(0o555)
    try:
        result = subprocess.run(_read_only(cli, run), capture_output=True, text=True, timeout=120)
    finally:
        run.chmod(mode)
    if "mount" in result.stderr and "permission denied" in result.stderr.lower():
        pytest.skip(f"cannot mount here: {result.stderr.strip()}")
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "not writable" in result.stderr, result.stderr
    assert snapshot(run) == before


def test_run_help_lists_every_preset(capsys):
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the help
    assert all(name in text for name in PRESETS), text


def test_a_spec_with_a_byte_order_mark_is_read(tmp_path):
    """As other tools read UTF-8 with a BOM (Windows editors write one): the mark is not content."""
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbfname = 'bom'\n" + GRID.encode())
    spec = load(str(path))
    assert spec.name == "bom" and [t.controller for t in spec.trials()] == ["impedance_inner"]
    assert not spec.text.startswith("\ufeff")  # nor does RUNDIR/spec.toml get one


def test_view_takes_the_trial_s_file_name(workspace, capsys):
    """``forcelab view RUNDIR <id>.mcap``, as a shell completes it, names the trial <id>."""
    before = snapshot(workspace["tmp"])
    for name in ("plate-t1deg-impedance_inner-s0.mcap", "plate-t1deg-impedance_inner-s0.rrd"):
        assert main(["view", str(workspace["run"]), name]) == 0, capsys.readouterr().err
        assert "plate-t1deg-impedance_inner-s0.rrd exists, kept" in capsys.readouterr().out
    assert snapshot(workspace["tmp"]) == before


def test_a_large_grid_runs_when_confirmed_and_the_count_comes_before_the_first_trial(
        workspace, tmp_path, capsys, monkeypatch):
    """With the limit lowered to 1, the 2-trial spec needs --large-grid; the run says how many
    trials there are before the first one starts."""
    import trials.runner
    import trials.spec

    monkeypatch.setattr(trials.spec, "GRID_LIMIT", 1)
    out = tmp_path / "run"
    cli = ["run", str(workspace["tmp"] / "short.toml"), "--out", str(out), "--workers", "1", "--no-recordings"]
    assert main(cli) == 2
    assert "pass --large-grid" in capsys.readouterr().err and not out.exists()
    real, printed = trials.runner.run_trial, []

    def first_trial(*args, **kwargs):
        printed.append(capsys.readouterr().out)
        return real(*args, **kwargs)

    monkeypatch.setattr(trials.runner, "run_trial", first_trial)
    assert main([*cli, "--large-grid"]) == 0
    assert "short.toml: 2 trials" in printed[0] and "2 to run in" in printed[0], printed[0]


def test_the_report_of_a_half_killed_run_counts_the_trials_that_never_started(workspace, tmp_path, capsys):
    """A run killed before its second trial: one index row and one log for a spec of two."""
    import polars as pl

    run = tmp_path / "run"
    shutil.copytree(workspace["run"], run)
    index = pl.read_parquet(run / "index.parquet")
    index.filter(pl.col("trial_id") == "plate-t1deg-impedance_inner-s0").write_parquet(run / "index.parquet")
    for path in (run / "trials").glob("plate-t2deg-*"):
        path.unlink()
    assert main(["report", str(run)]) == 1
    captured = capsys.readouterr()
    assert "1 of the spec's 2 trials never started" in captured.out, captured.out
    assert "1 trials have no complete log" in captured.err
    text = (run / "report" / "report.md").read_text()
    assert "1 of the spec's 2 never started" in text
    assert "1 of the spec's 2 trials never started" in text and "plate-t2deg-impedance_inner-s0" in text
