"""A Rerun viewer for ``forcelab run --spawn`` and ``forcelab view --spawn``: found listening, or
started, before any trial or recording is sent to it.

The trials, or a recording derived from a log, stream to the viewer's gRPC server at
``rerun+http://127.0.0.1:PORT/proxy``. A viewer that cannot be reached is a one-line error
before the run starts, never a hang in the workers: a viewer needs a display (or use
``rerun --serve-web`` and a browser, or ``rerun --serve-grpc``).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time

from trials.errors import BadInput

VIEWER_START_S = 5.0  # a native viewer listens well within this, or has failed
VIEWER_SETTLE_S = 1.0  # a viewer without a display listens for a moment before it exits


def _listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
    except OSError:
        return False
    return True


def _rerun_executable() -> str | None:
    return shutil.which("rerun", path=os.path.dirname(sys.executable)) or shutil.which("rerun")


def ensure_viewer(port: int) -> str:
    """The gRPC URL of a viewer on ``port``: one already listening, or a native viewer started now."""
    if not (isinstance(port, int) and 0 < port < 65536):
        raise BadInput(f"--viewer-port must be a TCP port (1-65535), got {port!r}")
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    if _listening(port):
        return url
    executable = _rerun_executable()
    if executable is None:
        raise BadInput("--spawn: no Rerun viewer is listening and the rerun executable is not on PATH")
    viewer = subprocess.Popen([executable, "--port", str(port)], stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + VIEWER_START_S
    settled_at = None
    while time.monotonic() < deadline:
        if viewer.poll() is not None:
            lines = [line for line in viewer.stderr.read().decode(errors="replace").splitlines() if line.strip()]
            why = re.sub(r" at /\S+:\d+:", ":", lines[-1].strip()) if lines else f"exit status {viewer.returncode}"
            raise BadInput(f"--spawn: no Rerun viewer is listening on port {port} and one could not be "
                           f"started ({why[:200]}); start one (rerun, rerun --serve-web) and run again")
        if settled_at is None and _listening(port):
            settled_at = time.monotonic() + VIEWER_SETTLE_S
        if settled_at is not None and time.monotonic() >= settled_at:
            return url
        time.sleep(0.05)
    os.killpg(viewer.pid, signal.SIGKILL)  # the rerun script and the viewer binary it started
    raise BadInput(f"--spawn: the Rerun viewer started did not listen on port {port} within {VIEWER_START_S:g} s")
