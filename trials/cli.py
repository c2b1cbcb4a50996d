"""The ``forcelab`` command line. Subcommands arrive with the trial runner (issue 4) and the
analysis (issue 5); until then ``forcelab run`` says so and exits non-zero."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="forcelab", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("run", "report", "trial"):
        sub.add_parser(name, help=f"forcelab {name} (not yet available)")
    args = parser.parse_args(argv)
    print(f"forcelab {args.command}: not yet: the trial runner is being built (issue 4)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
