"""Imported first by the local pool's fork server (``trials.pool.PRELOAD``), before its slow
imports. The server is started with Ctrl-C blocked: it ignores Ctrl-C from here on (the workers it
forks inherit that; the lead decides), and the kernel kills it when the lead's thread that started
it ends, whatever ends it. Its workers' own parent-death signal then ends them."""

import os
import signal

from trials.pool import LEAD_PID_ENV, die_with_parent

signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
die_with_parent(signal.SIGKILL)  # it writes nothing: no reason to let it clean up
if os.environ.pop(LEAD_PID_ENV, None) != str(os.getppid()):  # the lead died before the signal was armed
    os._exit(0)
