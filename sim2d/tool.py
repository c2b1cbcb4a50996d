"""The tool as both engines build and read it: its colliding end as plain geometry, and the wrench
it puts on the wrist flange from its momentum balance over a tick.

Frames: the tool's own frame has its origin at the flange and its x axis along the tool axis (the
continuation of link 3's); world Y, Z, moments about +X (``arm.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .arm import ArmParams, ToolParams

PLATE_CORNER_RADIUS_M = 0.001


def tool_outline(tool: ToolParams) -> tuple[tuple[float, float, float], ...]:
    """The colliding end of the tool in its TCP frame, as discs (along the tool axis, across it,
    radius; m): the peg's chamfered tip as polygon vertices (radius 0), the plate's two rounded
    corners. The plants build the tool's collision shapes from it; a controller gets it as plain
    data in its task (the point of it that leads along the approach drives the hybrid switch)."""
    r = tool.width_m / 2
    if tool.shape == "peg":
        c = min(tool.tip_chamfer_m, r / 2)
        return ((-c, -r, 0.0), (0.0, -r + c, 0.0), (0.0, r - c, 0.0), (-c, r, 0.0))
    corner = PLATE_CORNER_RADIUS_M
    return tuple((-corner, side * (r - corner), corner) for side in (-1, 1))


@dataclass(frozen=True)
class Polygon:
    """A convex polygon, counter-clockwise, (along, across) in the tool's frame (m)."""

    vertices: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Disc:
    center: tuple[float, float]
    radius_m: float


def tool_collision_shapes(tool: ToolParams, flange_m: float = 0.0) -> tuple[Polygon | Disc, ...]:
    """The tool's collision geometry in its own frame, or, with ``flange_m``, in that of a link
    whose flange is ``flange_m`` along its axis.

    The peg is one convex polygon with a chamfered tip. The plate meets a flat wall only at the
    rounded corners of its outer face, so it collides through two small discs there: each contact
    is then a single point and its moment about the TCP exact."""
    r, tcp = tool.width_m / 2, flange_m + tool.length_m
    end = tool_outline(tool)
    if tool.shape == "peg":
        return (Polygon(((flange_m, -r), *((tcp + along, across) for along, across, _ in end), (flange_m, r))),)
    return tuple(Disc((tcp + along, across), radius) for along, across, radius in end)


def wrist_wrench(arm: ArmParams, dt: float, contact: list[float], cos: float, sin: float,
                 before: tuple[float, float, float], after: tuple[float, float, float]) -> tuple[float, float, float]:
    """The wrench the tool exerts on the flange over a tick of ``dt`` (world frame, moment about the
    flange), from the tool's momentum balance: m_t a_c = F_contact + m_t g + F_wrist->tool and
    I_t alpha = M_contact + M_wrist->tool, moments about the tool's centre of mass c.

    ``contact``: the tick's mean wrench of the environment on the tool (moment about the TCP);
    ``cos``, ``sin``: the tool axis's direction at the tick's end; ``before``, ``after``: the tool's
    motion (vy, vz of its centre of mass, its angular rate) at the tick's start and end."""
    tool = arm.tool
    (vy0, vz0, w0), (vy1, vz1, w1) = before, after
    m = tool.mass_kg
    fy = m * (vy1 - vy0) / dt - contact[0]
    fz = m * (vz1 - vz0) / dt + m * arm.gravity_mps2 - contact[1]
    com_to_tcp = tool.length_m - tool.com_m  # distances along the tool axis
    m_contact_c = contact[2] + com_to_tcp * (cos * contact[1] - sin * contact[0])
    mx = tool.inertia_kgm2 * (w1 - w0) / dt - m_contact_c + tool.com_m * (cos * fz - sin * fy)
    return -fy, -fz, -mx


def resting_wrist_wrench(arm: ArmParams, theta: float) -> tuple[float, float, float]:
    """What the flange carries of a tool at rest at angle ``theta``, touching nothing: its weight."""
    weight = arm.tool.mass_kg * arm.gravity_mps2
    return 0.0, -weight, -weight * arm.tool.com_m * math.cos(theta)


def in_sensor_frame(wrench: tuple[float, float, float], cos: float, sin: float) -> tuple[float, float, float]:
    """A world-frame flange wrench in the sensor's frame (the world rotated by the tool angle)."""
    fy, fz, mx = wrench
    return cos * fy + sin * fz, -sin * fy + cos * fz, mx

