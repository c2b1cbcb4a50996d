"""The ``forcelab`` command line.

    forcelab run [SPEC] --out RUNDIR [--workers N] [--executor local|ray] [--address A] [--force] [--spawn]
    forcelab report RUNDIR
    forcelab trial --out DIR [--controller ID] [--scene peg|plate] [--clearance-mm X] ... (any trial field)

Bad input gives one line on stderr naming the problem and exit status 2; nothing already written
is lost.
"""

from __future__ import annotations

import argparse
import dataclasses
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
    from tqdm import tqdm

    from .batch import EXECUTORS, run_batch
    from .spec import SpecError, load

    if args.workers is not None and args.workers < 1:
        raise SpecError(f"--workers must be >= 1, got {args.workers}")
    if args.executor not in EXECUTORS:
        raise SpecError(f"--executor must be one of {', '.join(EXECUTORS)}, got {args.executor!r}")
    spec = load(args.spec)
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


def _report(args) -> int:
    from analysis.report import main as report_main

    return report_main(str(args.rundir))


def main(argv: list[str] | None = None) -> int:
    from .spec import SpecError

    args = _parser().parse_args(argv)
    try:
        return {"run": _run, "trial": _trial, "report": _report}[args.command](args)
    except SpecError as error:
        print(f"forcelab {args.command}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"forcelab {args.command}: interrupted; completed trials are kept, run again to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
