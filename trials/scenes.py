"""Scenes as the trial layer sees them: what a spec's ``scene = "..."`` means for a trial.

A scene kind supplies its environment and tool (``build``), the desired path and wrench
(``path``), the task's axes (``task``), the part of the trial id that names its condition
(``id_fragment``, from its ``condition`` field) and what the log's ``scene`` record holds beyond
the scene's own fields (``record``). ``SCENE_KINDS`` registers them by name; ``register`` adds
one, which is how a new scene joins without an edit elsewhere (``tests/test_scene_protocol.py``
does it with a scene of its own). The simulator is imported when a trial is built, not when a spec
is parsed.

peg (section 3.2): the tool starts ``approach_mm`` before the bore's entry face, on a path
``misalignment_mm`` off the bore axis in Z and tilted by ``peg_tilt_deg`` about X, and cruises along
+Y at ``speed_mps`` to 0.5 mm short of the bottom. Y is position-controlled and Z force-controlled
with F_d = 0 (comply laterally); theta is held at the tilt. The contact surface is the bore's entry
face (where the chamfer begins).
plate (section 3.3): the plate, tilted by ``tilt_deg``, cruises along +Y onto the wall and its
desired path continues ``press_mm`` past the face; Z is position-controlled, Y and theta force-
controlled with F_d = (force_n, -, 0). The contact surface is the wall's face.

Both hybrid switches start by one rule (``switch_start_m``): ``switch_margin_mm`` before the
scene's contact surface along the approach axis.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Protocol

from contract.vocabulary import JR3_RANGE

BOTTOM_MARGIN_M = 0.0005


class SceneKind(Protocol):
    name: str  # the spec's scene value
    condition: str  # the trial field its trials are compared across (clearance_mm, tilt_deg)

    def id_fragment(self, params) -> str: ...

    def build(self, params, mount, scene_overrides: dict) -> tuple[Any, Any]:
        """(scene for sim2d, the tool that meets it)."""

    def path(self, params, scene) -> tuple[list, list, list]:
        """(X_d at t = 0, X_d once the cruise is over, F_d once in contact)."""

    def task(self, params, scene):
        """The controllers.Task: force axes, approach axis, where the hybrid switch starts
        (``switch_start_m``)."""

    def record(self, scene) -> dict:
        """The log's ``scene`` record: kind, the scene's fields, polygons, and derived geometry."""


def switch_start_m(params, surface_m: float) -> float:
    """Where the hybrid switch begins on the approach axis: ``switch_margin_mm`` before the contact
    surface at ``surface_m``."""
    return surface_m - params.switch_margin_mm / 1000


def base_record(scene) -> dict:
    record = {"kind": scene.kind, **dataclasses.asdict(scene), "polygons": scene.polygons()}
    mount = scene.mount  # derived values too, for a reader checking the dynamics
    record["mount"].update(moving_mass_kg=mount.moving_mass_kg, damping_ns_per_m=mount.damping_ns_per_m)
    return record


class PegInHole:
    name, condition = "peg", "clearance_mm"

    def id_fragment(self, params) -> str:
        return f"c{params.clearance_mm:g}mm"

    def build(self, params, mount, scene_overrides):
        from sim2d import PegScene, peg_tool

        scene = PegScene(clearance_mm=params.clearance_mm, chamfer_mm=params.chamfer_mm, mount=mount, **scene_overrides)
        return scene, peg_tool(scene.peg_diameter_mm)

    def path(self, params, scene):
        z, tilt = scene.axis_z_m + params.misalignment_mm / 1000, math.radians(params.peg_tilt_deg)
        return ([scene.entry_y_m - params.approach_mm / 1000, z, tilt], [scene.bottom_y_m - BOTTOM_MARGIN_M, z, tilt],
                [0.0, 0.0, 0.0])

    def task(self, params, scene):
        import controllers as C

        return C.Task(force_axes=C.PEG_TASK.force_axes, switch_start_m=switch_start_m(params, scene.entry_y_m),
                      sensor_range=JR3_RANGE)

    def record(self, scene) -> dict:
        return {**base_record(scene), "bore_diameter_mm": scene.bore_diameter_mm, "bottom_y_m": scene.bottom_y_m}


class PlateOnWall:
    name, condition = "plate", "tilt_deg"

    def id_fragment(self, params) -> str:
        return f"t{params.tilt_deg:g}deg"

    def build(self, params, mount, scene_overrides):
        from sim2d import PlateScene, plate_tool

        return PlateScene(tilt_deg=params.tilt_deg, mount=mount, **scene_overrides), plate_tool()

    def path(self, params, scene):
        tilt = math.radians(params.tilt_deg)
        return ([scene.wall_y_m - params.approach_mm / 1000, scene.wall_center_z_m, tilt],
                [scene.wall_y_m + params.press_mm / 1000, scene.wall_center_z_m, tilt], [params.force_n, 0.0, 0.0])

    def task(self, params, scene):
        import controllers as C

        return C.Task(force_axes=C.PLATE_TASK.force_axes, switch_start_m=switch_start_m(params, scene.wall_y_m),
                      sensor_range=JR3_RANGE)

    def record(self, scene) -> dict:
        return base_record(scene)


SCENE_KINDS: dict[str, SceneKind] = {kind.name: kind for kind in (PegInHole(), PlateOnWall())}


def register(kind: SceneKind) -> SceneKind:
    """Add a scene kind (its ``name`` becomes a valid spec ``scene``)."""
    if kind.name in SCENE_KINDS:
        raise ValueError(f"scene {kind.name!r} is registered already")
    SCENE_KINDS[kind.name] = kind
    return kind
