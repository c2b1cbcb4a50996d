"""What a benchmark's worker processes use, sampled from outside: ``Descendants``.

On a loaded machine (and under Linux's autogroup scheduling, where all processes of a session
share one slice) wall times say little about parallel work; the CPU each process used says what
it would take on free cores.
"""

from __future__ import annotations

import threading

import psutil


class Descendants:
    """Samples this process's descendants every ``every_s`` while in its ``with`` block: the
    largest resident set of any of them (``peak_mb``) and each one's CPU time, last seen
    (``cpu_s``: pid -> user + system seconds; a process is seen up to ``every_s`` before it ends)."""

    def __init__(self, every_s: float = 0.1) -> None:
        self._me, self._every = psutil.Process(), every_s
        self.peak_mb = 0.0
        self.cpu_s: dict[int, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self) -> None:
        while not self._stop.wait(self._every):
            for process in self._me.children(recursive=True):
                try:
                    with process.oneshot():
                        rss, times = process.memory_info().rss, process.cpu_times()
                except psutil.Error:  # ended between listing and reading
                    continue
                self.peak_mb = max(self.peak_mb, rss / 2**20)
                self.cpu_s[process.pid] = times.user + times.system

    def busiest_s(self) -> float:
        """The CPU time of the busiest descendant: a phase's length on free cores, one per worker."""
        return max(self.cpu_s.values(), default=0.0)

    def __enter__(self) -> "Descendants":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
