"""Per condition and law, whether the two engines agree on success and the ratio of their peak
contact forces (mujoco over chipmunk), from a run directory's metrics.parquet with trials on both
engines (any spec with an ``engine`` axis). Prints ``name value unit``
lines, the pairs' medians over seeds, then the totals.
Run: ``python benchmarks/engines_agreement.py RUNDIR`` (after ``forcelab report RUNDIR``).
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

import polars as pl

from contract.files import read_parquet


def pairs(metrics: pl.DataFrame) -> dict[str, dict[str, list[dict]]]:
    """{trial id without its engine: {engine: rows}}."""
    out: dict[str, dict[str, list[dict]]] = {}
    for row in metrics.filter(pl.col("engine").is_not_null()).iter_rows(named=True):
        label = "-".join(part for part in row["label"].split("-") if not part.startswith("engine"))
        key = f"{row['scene']}-{row['clearance_mm'] if row['scene'] == 'peg' else row['tilt_deg']}-{row['controller']}"
        out.setdefault(f"{key}-{label}".rstrip("-"), {}).setdefault(row["engine"], []).append(row)
    return out


def main(rundir: str) -> None:
    metrics = read_parquet(Path(rundir) / "metrics.parquet")
    agree = total = 0
    ratios = []
    for key, by_engine in sorted(pairs(metrics).items()):
        if set(by_engine) != {"chipmunk", "mujoco"}:
            continue
        chipmunk = {r["seed"]: r for r in by_engine["chipmunk"]}
        mujoco = {r["seed"]: r for r in by_engine["mujoco"]}
        seeds = sorted(set(chipmunk) & set(mujoco))
        same = sum(chipmunk[s]["success"] == mujoco[s]["success"] for s in seeds)
        peaks = [mujoco[s]["peak_contact_force_n"] / chipmunk[s]["peak_contact_force_n"] for s in seeds
                 if chipmunk[s]["peak_contact_force_n"] and mujoco[s]["peak_contact_force_n"] is not None]
        agree, total = agree + same, total + len(seeds)
        print(f"success_agreement[{key}] {same}/{len(seeds)} seeds")
        if peaks:
            ratios.append(statistics.median(peaks))
            print(f"peak_force_ratio[{key}] {ratios[-1]:.3f} ratio")
    print(f"success_agreement {agree}/{total} trials")
    if ratios:
        print(f"peak_force_ratio_range {min(ratios):.3f}-{max(ratios):.3f} ratio")


if __name__ == "__main__":
    main(sys.argv[1])
