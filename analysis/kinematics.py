"""The planar arm's TCP Jacobian from the log's ``arm`` record, for metrics that need the joint
torque a contact wrench exerts (J^T F, eq. 1's contact term) without the law's model.

Frames as the log states them: world Y horizontal, Z up; q_1 is link 1's angle from world +Y,
q_i link i's relative to link i-1, all about +X; the tool continues link 3's axis and its TCP lies
``tool.length_m`` beyond the flange. Imports numpy only.
"""

from __future__ import annotations

import numpy as np


def reach_m(arm: dict) -> np.ndarray:
    """(3,) the distance along each link's axis from its proximal joint to the next one, the last
    to the TCP: link lengths with the tool's added to link 3."""
    lengths = np.array([float(link["length_m"]) for link in arm["links"]])
    lengths[-1] += float(arm["tool"]["length_m"])
    return lengths


def tcp_jacobian(arm: dict, q: np.ndarray) -> np.ndarray:
    """J(q) of the TCP pose (y, z, theta), dX = J dq (eq. 3), for joint angles ``q`` of shape
    (..., 3): an array (..., 3, 3), rows d(y, z, theta) / dq."""
    q = np.asarray(q, dtype=float)
    phi = np.cumsum(q, axis=-1)  # each link's absolute angle
    lengths = reach_m(arm)
    dy = -lengths * np.sin(phi)  # d(link i's end - start) / d(phi_i)
    dz = lengths * np.cos(phi)
    # joint j moves every link from j on: sum over i >= j
    jy = np.flip(np.cumsum(np.flip(dy, -1), -1), -1)
    jz = np.flip(np.cumsum(np.flip(dz, -1), -1), -1)
    return np.stack([jy, jz, np.ones_like(jy)], axis=-2)


def contact_torque_nm(arm: dict, q: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """(..., 3) joint torques J(q)^T F of a wrench F = (fy, fz, mx) on the tool at the TCP."""
    jac = tcp_jacobian(arm, q)
    return np.einsum("...ij,...i->...j", jac, np.asarray(wrench, dtype=float))
