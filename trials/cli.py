"""The ``forcelab`` command line.

    forcelab run [SPEC] --out RUNDIR [--workers N] [--executor local|ray] [--address A] [--force] [--spawn] [--scale N]
    forcelab report RUNDIR
    forcelab tune CONTROLLER --out GAINS.toml [--gains a,b] [--clearance-mm ...] [--misalignment-mm ...] [--maxiter N] ...
    forcelab trial --out DIR [--controller ID] [--scene peg|plate] [--clearance-mm X] ... (any trial field)

Bad input gives one line on stderr naming the problem and exit status 2; nothing already written
is lost.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

from .params import TrialParams

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        print(f"forcelab: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="forcelab", description="Force-controlled peg-in-hole and contact-stability trials.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run a spec's whole grid into a run directory (resumable)")
    run.add_argument("spec", nargs="?", default=None, help="a TOML spec or a preset name (default: paper)")
    run.add_argument("--out", required=True, type=Path, help="the run directory")
    run.add_argument("--workers", type=int, default=None, help="parallel trials (default: all cores)")
    run.add_argument("--executor", default="local", help="local (process pool) or ray")
    run.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    run.add_argument("--force", action="store_true", help="run again even if RUNDIR holds another spec's run")
    run.add_argument("--spawn", action="store_true", help="also stream each trial to a live Rerun viewer")
    run.add_argument("--scale", type=int, default=1,
                     help="make the study N times denser: each grid's seeds x N (Spec.scaled)")
    tune = sub.add_parser("tune", help="search one controller's gains (trials/tune.py) and write a [gains.<id>] fragment")
    tune.add_argument("controller", help="the controller id")
    tune.add_argument("--out", required=True, type=Path, help="the TOML fragment to write")
    tune.add_argument("--scratch", type=Path, default=None, help="run directory of the evaluations (default: OUT's name + .runs)")
    tune.add_argument("--gains", default=None, help="comma-separated gain names (default: the controller's tunable set)")
    tune.add_argument("--clearance-mm", type=float, nargs="+", default=[1.0, 0.5])
    tune.add_argument("--misalignment-mm", type=float, nargs="+", default=[-4.0, -14.0])
    tune.add_argument("--speed-mps", type=float, default=0.03)
    tune.add_argument("--time-limit-s", type=float, default=3.0, help="slower insertions count as failures")
    tune.add_argument("--popsize", type=int, default=4, help="differential evolution: population = popsize x gains")
    tune.add_argument("--maxiter", type=int, default=2, help="differential evolution generations")
    tune.add_argument("--seed", type=int, default=0, help="the optimiser's seed (the trials use seed 0)")
    tune.add_argument("--workers", type=int, default=None, help="parallel trials per candidate")
    report = sub.add_parser("report", help="metrics and the report of a run directory")
    report.add_argument("rundir", type=Path)
    trial = sub.add_parser("trial", help="one trial from flags, for exploring")
    trial.add_argument("--out", required=True, type=Path, help="where its logs go (DIR/trials/<id>.mcap)")
    for f in dataclasses.fields(TrialParams):
        if f.name in ("gains", "label"):
            continue
        kind = {"bool": _boolean, "int": int, "float": float, "str": str}.get(f.type if isinstance(f.type, str) else f.type.__name__, str)
        trial.add_argument(f"--{f.name.replace('_', '-')}", dest=f.name, type=kind, default=None)
    return parser


def _boolean(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def _run(args) -> int:
    if args.executor == "local" and (args.workers or os.cpu_count() or 1) > 1:
        from . import pool

        pool.start_early()  # its imports overlap ours
    from tqdm import tqdm

    from .batch import EXECUTORS, run_batch
    from .spec import SpecError, load

    if args.workers is not None and args.workers < 1:
        raise SpecError(f"--workers must be >= 1, got {args.workers}")
    if args.executor not in EXECUTORS:
        raise SpecError(f"--executor must be one of {', '.join(EXECUTORS)}, got {args.executor!r}")
    spec = load(args.spec).scaled(args.scale)
    trials = spec.validate()
    bar = tqdm(total=len(trials), unit="trial", desc=f"forcelab {spec.name}", dynamic_ncols=True)
    counts = {"ok": 0, "failed": 0}

    def progress(row: dict) -> None:
        counts[row["status"]] += 1
        bar.set_postfix(done=counts["ok"], failed=counts["failed"], refresh=False)
        bar.update(1)

    try:
        summary = run_batch(spec, args.out, workers=args.workers, executor=args.executor, address=args.address,
                            force=args.force, spawn=args.spawn, progress=progress)
    finally:
        bar.close()
    print(f"forcelab run: {summary.total} trials in {args.out}: {summary.ok} ran ok, {summary.failed} failed, "
          f"{summary.skipped} already done; {summary.wall_s:.1f} s")
    for trial_id, error in summary.failures:
        print(f"  failed {trial_id}: {error}")
    return 0


def _trial(args) -> int:
    from .runner import run_trial
    from .spec import SpecError
    from .tasks import build

    fields = {k: v for k, v in vars(args).items() if k in TrialParams.__dataclass_fields__ and v is not None}
    try:
        params = TrialParams(**fields)
        build(params)
    except ValueError as error:
        raise SpecError(str(error)) from None
    started = time.perf_counter()
    row = run_trial(params, args.out)
    print(f"forcelab trial {row['trial_id']}: {row['status']} {row['error']} "
          f"({row['sim_s']:.2f} s simulated in {time.perf_counter() - started:.2f} s) -> {args.out / 'trials'}")
    return 0 if row["status"] == "ok" else 1


def _tune(args) -> int:
    from .spec import SpecError
    from .tune import Problem, fragment, tune

    if args.popsize < 1 or args.maxiter < 0:
        raise SpecError("--popsize must be >= 1 and --maxiter >= 0")
    if args.workers is not None and args.workers < 1:
        raise SpecError(f"--workers must be >= 1, got {args.workers}")
    if any(c < 0 for c in args.clearance_mm) or args.speed_mps <= 0:
        raise SpecError("--clearance-mm must be >= 0 and --speed-mps > 0")
    names = tuple(n.strip() for n in args.gains.split(",") if n.strip()) if args.gains else ()
    problem = Problem(args.controller, names, tuple(args.clearance_mm), tuple(args.misalignment_mm),
                      speed_mps=args.speed_mps, time_limit_s=args.time_limit_s)
    scratch = args.scratch or args.out.with_name(args.out.name + ".runs")
    result = tune(problem, scratch, popsize=args.popsize, maxiter=args.maxiter, seed=args.seed,
                  workers=args.workers, log=print)
    text = fragment(problem, result)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(args.out)
    print(f"forcelab tune {args.controller}: objective {result.objective:.4g} (defaults "
          f"{result.default_objective:.4g}) after {result.evaluations} candidates in {result.wall_s:.0f} s -> {args.out}")
    return 0


def _report(args) -> int:
    from analysis.report import main as report_main

    return report_main(str(args.rundir))


def main(argv: list[str] | None = None) -> int:
    from .spec import SpecError

    args = _parser().parse_args(argv)
    try:
        return {"run": _run, "trial": _trial, "report": _report, "tune": _tune}[args.command](args)
    except SpecError as error:
        print(f"forcelab {args.command}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"forcelab {args.command}: interrupted; completed trials are kept, run again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
