"""Shared by every test module."""

import signal

# Tests that stop a run as a terminal would send SIGINT to its process. A runner that starts the
# suite as a background job (``cmd &`` in a script) ignores SIGINT, every child inherits that, and
# Python then installs no KeyboardInterrupt handler: the runs under test would not stop. The suite
# restores the default, so that its children start as they would from a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
