"""Where a run directory keeps a trial's logs, and whether they are complete: what the batch
needs to know about a trial without importing the simulation.

    RUNDIR/trials/<trial_id>.mcap   the log, the source of truth (under this name only when complete)
    RUNDIR/trials/<trial_id>.rrd    its Rerun recording
"""

from __future__ import annotations

from pathlib import Path


def trial_paths(rundir: Path, trial_id: str) -> tuple[Path, Path]:
    folder = Path(rundir) / "trials"
    return folder / f"{trial_id}.mcap", folder / f"{trial_id}.rrd"


def trial_is_complete(mcap_path: Path) -> bool:
    """A final-named log that still reads to its summary: a truncated copy is not done."""
    from mcap.reader import make_reader

    try:
        with open(mcap_path, "rb") as stream:
            summary = make_reader(stream).get_summary()
    except Exception:
        return False
    return summary is not None and summary.statistics is not None and summary.statistics.message_count > 0
