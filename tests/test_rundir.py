"""The run directory's files: an index that holds whatever the trials return, recovery from an
index that cannot be read or written, and files a colleague can read."""

from __future__ import annotations

import json

from trials.batch import index_row
from trials.params import TrialParams
from trials.rundir import read_index, write_index


def _row(seed: int, status: str = "ok") -> dict:
    diverged = status == "diverged"
    result = {"trial_id": TrialParams(seed=seed).trial_id, "status": status,
              "reason": "runaway: a joint passed 50 rad/s at t = 2.298 s" if diverged else "",
              "stop_t_s": 2.298 if diverged else None, "wall_s": 0.5, "sim_s": 2.3 if diverged else 3.4,
              "ticks": 2298 if diverged else 3400}
    return index_row(TrialParams(seed=seed, gains={"kd": [1.0, 2.0, 3.0]}), result)


def test_the_index_takes_a_diverged_trial_after_more_than_a_hundred_ok_ones(tmp_path):
    """A column null in every early row (stop_t_s) still takes a number later: the schema is
    stated, not inferred from the first rows."""
    rows = {row["trial_id"]: row for row in (_row(seed) for seed in range(150))}
    late = _row(150, "diverged")
    rows[late["trial_id"]] = late
    write_index(tmp_path, rows)
    index = read_index(tmp_path)
    assert len(index) == 151
    assert index[late["trial_id"]]["stop_t_s"] == 2.298 and index[late["trial_id"]]["status"] == "diverged"
    assert {index[k]["stop_t_s"] for k in index if k != late["trial_id"]} == {None}
    assert json.loads(index[late["trial_id"]]["gains"]) == {"kd": [1.0, 2.0, 3.0]}
    assert index[late["trial_id"]]["friction"] is True and index[late["trial_id"]]["ticks"] == 2298
