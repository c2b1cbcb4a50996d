"""The local executor's worker processes and how they start.

Workers fork from a fork server that has imported the trial runner once (rerun, pymunk, numpy:
about half a second of imports). ``spawn`` would re-import all of that in every worker; a plain ``fork`` of the
batch process would copy the threads of polars and tqdm. The server's imports are the batch's
start-up cost, so ``start_early`` lets the command line start it before its own imports, and the
two overlap on separate cores.
"""

from __future__ import annotations

import multiprocessing.forkserver
from multiprocessing import get_context
from multiprocessing.context import BaseContext

PRELOAD = ["trials.runner"]


def context() -> BaseContext:
    """The multiprocessing context the local process pool runs in."""
    forkserver = get_context("forkserver")
    forkserver.set_forkserver_preload(PRELOAD)
    return forkserver


def start_early() -> None:
    """Start the fork server now; it imports ``PRELOAD`` while the caller goes on."""
    context()
    multiprocessing.forkserver.ensure_running()
