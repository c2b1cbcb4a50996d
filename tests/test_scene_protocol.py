"""A scene of this file's own, with no edit anywhere else: the peg pushed tip-first against a flat
wall. Registered here, it runs through the batch and the report like the paper's two, which shows
what a scene has to supply (sim2d's ``Scene`` protocol and trials' ``SceneKind``)."""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl
import pytest

import controllers as C
from analysis.report import main as report
from contract.vocabulary import JR3_RANGE
from sim2d import Mount, peg_tool
from trials import scenes
from trials.batch import run_batch
from trials.rundir import read_index
from trials.spec import parse


@dataclass(frozen=True)
class FlatWall:
    """sim2d's side: a wall whose face is the plane Y = wall_y_m, for the peg's tip."""

    wall_y_m: float = 0.60
    wall_center_z_m: float = 0.30
    contact_mu: float = 0.2
    mount: Mount = Mount()

    kind = "peg_wall"
    tool_shape = "peg"

    def polygons(self) -> dict[str, list[tuple[float, float]]]:
        y0, zc = self.wall_y_m, self.wall_center_z_m
        return {"wall": [(y0, zc - 0.1), (y0 + 0.05, zc - 0.1), (y0 + 0.05, zc + 0.1), (y0, zc + 0.1)]}

    def check_tool(self, tool_width_m: float) -> None:
        """Any peg meets a flat wall."""


class PegOnWall:
    """trials' side: the peg cruises along +Y onto the wall and presses press_mm past its face;
    Y is the force axis (F_d = force_n), Z and theta are held."""

    name, condition = "peg_wall", "press_mm"

    def id_fragment(self, params) -> str:
        return f"p{params.press_mm:g}mm"

    def build(self, params, mount, scene_overrides):
        return FlatWall(mount=mount, **scene_overrides), peg_tool()

    def path(self, params, scene):
        y0, zc = scene.wall_y_m, scene.wall_center_z_m
        return [y0 - params.approach_mm / 1000, zc, 0.0], [y0 + params.press_mm / 1000, zc, 0.0], [params.force_n, 0.0, 0.0]

    def task(self, params, scene):
        return C.Task(force_axes=(True, False, False), switch_start_m=scenes.switch_start_m(params, scene.wall_y_m),
                      sensor_range=JR3_RANGE)

    def record(self, scene) -> dict:
        return scenes.base_record(scene)


@pytest.fixture
def peg_wall():
    kind = scenes.register(PegOnWall())
    yield kind
    del scenes.SCENE_KINDS[kind.name]


def test_a_new_scene_runs_and_is_reported_like_the_paper_s(peg_wall, tmp_path, capsys):
    spec = parse("""
[defaults]
scene = "peg_wall"
approach_mm = 5.0
hold_s = 0.3
[[grid]]
controller = ["impedance_inner", "hybrid_impedance"]
press_mm = [3.0]
""")
    out = tmp_path / "run"
    summary = run_batch(spec, out, workers=1)
    assert (summary.ok, summary.diverged, summary.error) == (2, 0, 0)
    assert sorted(read_index(out)) == ["peg_wall-p3mm-hybrid_impedance-s0-press_mm3",
                                       "peg_wall-p3mm-impedance_inner-s0-press_mm3"]
    assert report(str(out)) == 0
    metrics = pl.read_parquet(out / "metrics.parquet")
    assert set(metrics["scene"]) == {"peg_wall"} and set(metrics["log"]) == {"complete"}
    steady = dict(metrics.select("controller", "steady_force_error_n").iter_rows())
    # both press with eq. 11's stiffness, 600 N/m x 3 mm, against F_d = 10 N: hybrid impedance's
    # force direction is impedance_inner's law
    assert steady["hybrid_impedance"] == pytest.approx(10.0 - 600.0 * 0.003, abs=0.3)
    assert steady["impedance_inner"] == pytest.approx(10.0 - 600.0 * 0.003, abs=0.3)
    assert metrics["success"].null_count() == 2  # the paper's success criteria are the peg's and the plate's
    assert metrics["insertion_time_s"].null_count() == 2  # a peg metric: not this scene's
    assert "peg_wall-p3mm-impedance_inner-s0-press_mm3" in (out / "report" / "report.md").read_text()


def test_an_unregistered_scene_is_refused_by_name():
    with pytest.raises(Exception, match="spec field scene must be one of peg, plate, got 'peg_wall'"):
        parse('[[grid]]\nscene = ["peg_wall"]\n').trials()
