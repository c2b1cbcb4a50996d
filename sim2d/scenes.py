"""Scenes as small frozen descriptions: the environment the tool meets, and its geometry as data.

``PegScene``: a block with a horizontal bore along +Y (section 3.2). The bore's entry face is the
plane Y = ``entry_y_m``; its axis is the line Z = ``axis_z_m``; its diameter is the peg's plus
``clearance_mm`` (Table 2: 10, 1, 0.5, 0.01 mm); a 45-degree chamfer ``chamfer_mm`` wide opens the
entry; the bore ends in a bottom ``depth_mm`` in.

``PlateScene``: a vertical wall whose face is the plane Y = ``wall_y_m`` (section 3.3); the plate tool
starts tilted by ``tilt_deg`` about X relative to the wall.

Either environment is rigid or compliant (``Mount``): each surface on a spring-damper of its own, so
that contact forces, a jam's included, follow from the stiffness rather than from the solver. ``contact_mu`` is the Coulomb
friction coefficient between tool and environment.

A scene is anything with the ``Scene`` protocol's members: the plant needs nothing else of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from contract.checks import check_number

PAPER_CLEARANCES_MM = (10.0, 1.0, 0.5, 0.01)


def _finite(owner: str, name: str, value: float) -> None:
    check_number(f"{owner}.{name}", value)


def _positive(owner: str, name: str, value: float) -> None:
    check_number(f"{owner}.{name}", value, 0.0, strict=True)


def _check_mu(value: float) -> None:
    check_number("scene.contact_mu", value, 0.0)


#: Where a compliant surface's own mode sits when its moving mass is not given: well above the
#: controllers' bandwidth (tens of Hz) and resolved by 25 substeps of 0.1 ms per period. A contact
#: region's own mass is negligible; this one is the simulation's, chosen, not measured.
SURFACE_MODE_HZ = 400.0


@dataclass(frozen=True)
class Mount:
    """How the environment is held: rigid (``stiffness_n_per_m`` None), or compliant: each of its
    surfaces a rigid body on a spring-damper of ``stiffness_n_per_m`` in Y and in Z, damped at
    ``damping_ratio`` of critical, rotation locked. The spring lumps the fixture's stiffness and the
    local contact compliance of the tool-surface pair, so a tool pressed with F deflects the
    surface by F/k, and one wedged between two surfaces splits its force by their deflections.

    ``mass_kg``: the surface's moving mass; None gives it the mass that puts its mode at
    ``SURFACE_MODE_HZ``, which makes the surface a spring without inertia of its own as far as the
    arm and its controllers can tell (a fixture's real moving mass may be given instead)."""

    stiffness_n_per_m: float | None = None
    damping_ratio: float = 1.0
    mass_kg: float | None = None

    def __post_init__(self) -> None:
        if self.stiffness_n_per_m is not None:
            _positive("mount", "stiffness_n_per_m", self.stiffness_n_per_m)
        check_number("mount.damping_ratio", self.damping_ratio, 0.0)
        if self.mass_kg is not None:
            _positive("mount", "mass_kg", self.mass_kg)

    @property
    def rigid(self) -> bool:
        return self.stiffness_n_per_m is None

    @property
    def moving_mass_kg(self) -> float | None:
        if self.rigid:
            return None
        if self.mass_kg is not None:
            return self.mass_kg
        return self.stiffness_n_per_m / (2 * math.pi * SURFACE_MODE_HZ) ** 2

    @property
    def damping_ns_per_m(self) -> float:
        """c = 2 zeta sqrt(k m); 0 for a rigid mount."""
        return 0.0 if self.rigid else 2 * self.damping_ratio * math.sqrt(self.stiffness_n_per_m * self.moving_mass_kg)


@dataclass(frozen=True)
class PegScene:
    clearance_mm: float = 0.5
    peg_diameter_mm: float = 30.0
    entry_y_m: float = 0.55
    axis_z_m: float = 0.30
    depth_mm: float = 40.0
    chamfer_mm: float = 2.0
    wall_thickness_mm: float = 30.0
    contact_mu: float = 0.2
    mount: Mount = Mount()

    kind = "peg"
    tool_shape = "peg"

    def __post_init__(self) -> None:
        _positive("scene", "clearance_mm", self.clearance_mm)
        _positive("scene", "peg_diameter_mm", self.peg_diameter_mm)
        _finite("scene", "entry_y_m", self.entry_y_m)
        _finite("scene", "axis_z_m", self.axis_z_m)
        _positive("scene", "depth_mm", self.depth_mm)
        _positive("scene", "wall_thickness_mm", self.wall_thickness_mm)
        _check_mu(self.contact_mu)
        _finite("scene", "chamfer_mm", self.chamfer_mm)
        if not 0 <= self.chamfer_mm < self.wall_thickness_mm:
            raise ValueError(
                f"scene.chamfer_mm must be in [0, wall_thickness_mm), got {self.chamfer_mm!r}"
            )

    def check_tool(self, tool_width_m: float) -> None:
        """A bore narrower than the peg is an impossible scene, whatever the numbers say apart."""
        if abs(tool_width_m * 1000 - self.peg_diameter_mm) > 1e-9:
            raise ValueError(f"scene.peg_diameter_mm must equal the tool's width ({tool_width_m * 1000:g} mm), "
                             f"got {self.peg_diameter_mm!r}")

    @property
    def bore_diameter_mm(self) -> float:
        return self.peg_diameter_mm + self.clearance_mm

    @property
    def bore_radius_m(self) -> float:
        return self.bore_diameter_mm / 2000

    @property
    def bottom_y_m(self) -> float:
        return self.entry_y_m + self.depth_mm / 1000

    def polygons(self) -> dict[str, list[tuple[float, float]]]:
        """World-frame convex polygons (Y, Z) of the block: upper and lower walls with their
        chamfers, and the bottom. Listed counter-clockwise."""
        y0, z0, r = self.entry_y_m, self.axis_z_m, self.bore_radius_m
        ch, t, y1 = self.chamfer_mm / 1000, self.wall_thickness_mm / 1000, self.bottom_y_m
        upper = [(y0 + ch, z0 + r), (y1, z0 + r), (y1, z0 + r + t), (y0, z0 + r + t), (y0, z0 + r + ch)]
        lower = [(y0, z0 - r - t), (y1, z0 - r - t), (y1, z0 - r), (y0 + ch, z0 - r), (y0, z0 - r - ch)]
        bottom = [(y1, z0 - r - t), (y1 + t, z0 - r - t), (y1 + t, z0 + r + t), (y1, z0 + r + t)]
        return {"upper_wall": upper, "lower_wall": lower, "bottom": bottom}


@dataclass(frozen=True)
class PlateScene:
    tilt_deg: float = 3.0
    wall_y_m: float = 0.65
    wall_height_m: float = 0.40
    wall_thickness_m: float = 0.05
    wall_center_z_m: float = 0.30
    contact_mu: float = 0.3
    mount: Mount = Mount()

    kind = "plate"
    tool_shape = "plate"

    def __post_init__(self) -> None:
        _finite("scene", "tilt_deg", self.tilt_deg)
        if abs(self.tilt_deg) >= 45:
            raise ValueError(f"scene.tilt_deg must be within (-45, 45), got {self.tilt_deg!r}")
        _finite("scene", "wall_y_m", self.wall_y_m)
        _finite("scene", "wall_center_z_m", self.wall_center_z_m)
        _positive("scene", "wall_height_m", self.wall_height_m)
        _positive("scene", "wall_thickness_m", self.wall_thickness_m)
        _check_mu(self.contact_mu)

    def check_tool(self, tool_width_m: float) -> None:
        """Any plate fits a wall."""

    def polygons(self) -> dict[str, list[tuple[float, float]]]:
        y0, zc, h, t = self.wall_y_m, self.wall_center_z_m, self.wall_height_m / 2, self.wall_thickness_m
        return {"wall": [(y0, zc - h), (y0 + t, zc - h), (y0 + t, zc + h), (y0, zc + h)]}


def surface_origin(vertices: list[tuple[float, float]]) -> tuple[float, float]:
    """Where a compliant surface's body sits (its vertices' mean): its spring's rest point."""
    return (sum(v[0] for v in vertices) / len(vertices), sum(v[1] for v in vertices) / len(vertices))


class Scene(Protocol):
    """What the plant needs of an environment: world-frame convex polygons (Y, Z) of its surfaces,
    rigid or each on its spring (``mount``), the tool shape it is meant for, the tool-environment
    friction, and a check that a tool of a given width can meet it."""

    kind: str
    tool_shape: str
    contact_mu: float
    mount: Mount

    def polygons(self) -> dict[str, list[tuple[float, float]]]: ...

    def check_tool(self, tool_width_m: float) -> None: ...
