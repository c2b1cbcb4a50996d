"""sim2d: the plant. A Pymunk model of the paper's planar 3-link arm, its wrist force/torque sensor
and the peg-in-hole and plate-on-wall scenes. The only package that imports Pymunk."""

from .arm import ArmParams, JointFriction, LinkParams, ToolParams, peg_tool, plate_tool, uniform_link
from .plant import PhysicsParams, Plant, PlantState, tool_outline
from .scenes import PAPER_CLEARANCES_MM, Mount, PegScene, PlateScene
from .sensor import SensorParams

__all__ = [
    "ArmParams", "JointFriction", "LinkParams", "ToolParams", "peg_tool", "plate_tool", "uniform_link",
    "PhysicsParams", "Plant", "PlantState", "PAPER_CLEARANCES_MM", "Mount", "PegScene", "PlateScene",
    "SensorParams", "tool_outline",
]
