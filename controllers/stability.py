"""Linear stability of every law in contact: the closed loop per tick, its margin and dominant mode.

Each law is linearised at an operating point (the tool at rest at pose X, in contact or not) in
task coordinates X = (y, z, theta), and the loop is closed in discrete time at the control period:

- the arm: Lambda X'' = u - F, with Lambda = J^-T M J^-1 the believed model's Cartesian mass at
  the pose (the model is taken as right) and u the Cartesian force the law commands, held over the
  tick (zero-order hold). Gravity and J' theta' are compensated by every law and vanish at rest;
  joint friction (stiction is not linear) is left out;
- the contact: frictionless points, each with an offset r from the TCP and a normal n into the
  environment, its penetration g^T X with g = (n_y, n_z, r_y n_z - r_z n_y) (the moment row is
  eq. 1's wrench at the TCP). Each surface is a body on a spring-damper (k, c) with a moving mass
  m_s: its first point carries the spring along g, the body's mass and damping; a second point on
  the same body is held rigidly against the first (the body does not rotate), so two-point contact
  on one surface makes that combination of axes rigid. A rigid environment (k None) holds every
  point's g rigidly: the constrained directions are removed and their force is the constraint's;
- F, the wrench on the environment, is what the arm's equation leaves: F = u - Lambda X''. The
  sensor sees its mean over the tick (the plant reports tick means; its tool-inertia compensation
  with the differenced J q' is exact for a held torque), through the JR3's first-order low-pass at
  ``sensor_lowpass_hz`` and ``delay_ticks`` whole ticks, then the law's own first-order low-pass
  at ``force_cutoff_hz`` and its backward-difference rate (``signals.ForceFilter``);
- the law: each one's eqs., in deviations from the operating point (X_d, F_d constant there).

The one-tick map of the whole state (arm, tick-mean force, both filters, the delay line, the law's
memory) is linear; ``margin = 1 - max |z|`` over its eigenvalues z, so a margin > 0 is a stable
loop and the margin is the fraction a mode loses per tick. A direction that neither the law nor
the contact restrains (a force-controlled axis the contact does not resist) has z = 1 exactly: it
drifts but neither grows nor oscillates, and is not counted. ``mode_hz`` is the dominant mode's
frequency, |arg z| / (2 pi dt): 0 for a real mode, 1 / (2 dt) for one that alternates each tick.

Numpy only; the contact's geometry and the environment come as plain data from the caller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .base import Task, per_axis
from .gains import HybridImpedanceGains, ImpedanceInnerGains, critical, force_cutoff_hz
from .model import ArmModel, jacobian, mass_matrix

DRIFT_TOLERANCE = 1e-9  # |z - 1| below this: a free direction, not a mode (see the module docstring)


@dataclass(frozen=True)
class ContactPoint:
    """A point of the tool touching a surface: its offset from the TCP ``r_m`` (y, z, world axes),
    the surface's normal ``normal`` (y, z, pointing into the environment) and which ``surface``
    (body) it touches."""

    r_m: tuple[float, float]
    normal: tuple[float, float]
    surface: int = 0


@dataclass(frozen=True)
class Environment:
    """Each surface's mount: ``stiffness_n_per_m`` None is rigid; else a spring of that stiffness,
    a damper ``damping_ns_per_m`` and a moving mass ``moving_mass_kg``."""

    stiffness_n_per_m: float | None
    damping_ns_per_m: float = 0.0
    moving_mass_kg: float = 0.0


@dataclass(frozen=True)
class Stability:
    """``margin`` = 1 - max |z| (> 0: stable), the dominant mode's ``mode_hz``."""

    margin: float
    mode_hz: float

    @property
    def stable(self) -> bool:
        return self.margin > 0.0


def cartesian_mass(model: ArmModel, q) -> np.ndarray:
    """Lambda = J^-T M J^-1 (eq. 9's Cartesian form of eq. 1)."""
    j_inv = np.linalg.inv(jacobian(model, q))
    return j_inv.T @ mass_matrix(model, q) @ j_inv


def contact_row(point: ContactPoint) -> np.ndarray:
    """g: the point's penetration per unit X, and the wrench at the TCP per unit of its force."""
    (ry, rz), (ny, nz) = point.r_m, point.normal
    return np.array([ny, nz, ry * nz - rz * ny])


def contact_terms(points, env: Environment) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(K, C, M_s, G_rigid): the contact's stiffness, damping and moving mass in X (3x3 each) and
    the rows of the directions it holds rigidly."""
    k_x, c_x, m_x, rigid = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), []
    by_surface: dict[int, list[np.ndarray]] = {}
    for point in points:
        by_surface.setdefault(point.surface, []).append(contact_row(point))
    for rows in by_surface.values():
        first = rows[0]
        if env.stiffness_n_per_m is None:
            rigid.extend(rows)
            continue
        outer = np.outer(first, first)
        k_x += env.stiffness_n_per_m * outer
        c_x += env.damping_ns_per_m * outer
        m_x += env.moving_mass_kg * outer
        rigid.extend(row - first for row in rows[1:])  # the body does not rotate
    return k_x, c_x, m_x, np.array(rigid).reshape(-1, 3)


def free_coordinates(rigid: np.ndarray) -> np.ndarray:
    """N: a basis of the directions the rigid rows leave free, X = N xi."""
    if len(rigid) == 0:
        return np.eye(3)
    _, sv, vt = np.linalg.svd(rigid)
    rank = int(np.sum(sv > 1e-9 * sv[0]))
    return vt[rank:].T


def plant(lam: np.ndarray, points, env: Environment):
    """The arm in contact, continuous time, in free coordinates xi: w' = A w + B u with
    w = (xi, xi'), and the wrench on the environment F = Cw w + D u (F = u - Lambda X''). Also N."""
    k_x, c_x, m_x, rigid = contact_terms(points, env)
    n = free_coordinates(rigid)
    m_r = n.T @ (lam + m_x) @ n
    k_r, c_r = n.T @ k_x @ n, n.T @ c_x @ n
    m_inv = np.linalg.inv(m_r)
    dim = n.shape[1]
    a = np.block([[np.zeros((dim, dim)), np.eye(dim)], [-m_inv @ k_r, -m_inv @ c_r]])
    b = np.vstack([np.zeros((dim, 3)), m_inv @ n.T])
    reach = lam @ n @ m_inv  # F = u - Lambda N xi''
    return a, b, reach @ np.hstack([k_r, c_r]), np.eye(3) - reach @ n.T, n


def expm(m: np.ndarray) -> np.ndarray:
    """e^m by scaling and squaring a Taylor series (to double precision for these small matrices)."""
    norm = np.linalg.norm(m, 1)
    squarings = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    scaled = m / 2.0**squarings
    term, total = np.eye(len(m)), np.eye(len(m))
    for i in range(1, 20):
        term = term @ scaled / i
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total


def hold(a, b, cw, d, dt: float):
    """The zero-order hold over one tick: w_k+1 = Phi w_k + Gam u_k, and the tick's mean wrench
    F_mean = Pm w_k + Gm u_k (the plant's tick-mean reading), from one exponential of the system
    augmented with u (held) and the integral of F."""
    nw = len(a)
    z = np.zeros((nw + 6, nw + 6))
    z[:nw, :nw], z[:nw, nw:nw + 3], z[nw + 3:, :nw] = a, b, cw
    e = expm(z * dt)
    return e[:nw, :nw], e[:nw, nw:nw + 3], e[nw + 3:, :nw] / dt, e[nw + 3:, nw:nw + 3] / dt + d


# --- the laws, linearised: (law parameters, X, X', F, F', memory) -> (u, memory), columnwise.


def law_parameters(law_id: str, gains, task: Task, model: ArmModel, q, lam: np.ndarray) -> dict:
    """Per-axis gains (numpy vectors) and the matrices each law's linear form needs."""
    if law_id in ("joint_pd", "implicit"):
        j_inv = np.linalg.inv(jacobian(model, q))
        stiffness = j_inv.T @ np.diag(gains.kp) @ j_inv if law_id == "joint_pd" else np.diag(
            per_axis(task, gains.kpx_stiff, gains.kpx_compliant))
        return {"stiffness": stiffness, "damping": j_inv.T @ np.diag(gains.kv) @ j_inv}  # eqs. 6, 7
    s = task.contact_selection
    if law_id in ("impedance", "impedance_inner"):
        return {"lam": lam, **impedance_parameters(gains, task)}
    if law_id in ("hybrid_pf", "hybrid_pf_abrupt"):
        return {"lam": lam, "s": s, "kpp": np.array(gains.kpp), "kdp": np.array(gains.kdp), "kpf": gains.kpf,
                "kdf": gains.kdf, "kvf": np.array(gains.kvf), "c": np.array(gains.force_compliance)}
    if law_id == "hybrid_impedance":
        return {"lam": lam, "s": s, "kpp": np.array(gains.kpp), "kdp": np.array(gains.kdp),
                **impedance_parameters(force_direction_gains(gains), task)}
    raise ValueError(f"no linear model of law {law_id!r}")


def impedance_parameters(gains, task: Task) -> dict:
    """Md, Kd, critical Bd of eqs. 8 and 11, and eq. 12's inner loop where the law has one (eq. 10
    has none: its entries are then absent)."""
    kd = np.array(per_axis(task, gains.kd_stiff, gains.kd_compliant))
    inner = {"kp": np.array(gains.inner_kp), "kv": np.array(gains.inner_kd)} if hasattr(gains, "inner_kp") else {}
    return {"md": np.array(gains.md), "kd": kd, "bd": np.array(critical(tuple(kd), gains.md)), **inner}


def force_direction_gains(gains: HybridImpedanceGains) -> ImpedanceInnerGains:
    """Hybrid impedance's force directions run eqs. 11-12 with its own target impedance and inner
    loop; its Kd is the compliant one on every axis (S keeps the position axes' share at 0)."""
    names = [f.name for f in fields(ImpedanceInnerGains) if f.name != "kd_stiff"]
    return ImpedanceInnerGains(kd_stiff=gains.kd_compliant, **{name: getattr(gains, name) for name in names})


def col(v) -> np.ndarray:
    return np.asarray(v, dtype=float)[:, None]


def spring_law(p, x, v, f, r, mem):
    """eqs. 6, 7 at rest: u = -K_x X - B_x X' (no force feedback)."""
    return -p["stiffness"] @ x - p["damping"] @ v, mem


def impedance_law(p, x, v, f, r, mem):
    """eq. 10: X'' from eq. 8, u = Lambda X'' + F_e."""
    a = (-col(p["bd"]) * v - col(p["kd"]) * x - f) / col(p["md"])
    return p["lam"] @ a + f, mem


def inner_loop_step(p, dt, x, v, f, mem):
    """eq. 11 integrated for X_r (semi-implicit Euler), eq. 12's acceleration (with X_r'')."""
    x_r, xd_r = mem[:3], mem[3:]
    xdd_r = (-col(p["bd"]) * xd_r - col(p["kd"]) * x_r - f) / col(p["md"])  # eq. 11
    xd_r = xd_r + xdd_r * dt
    x_r = x_r + xd_r * dt
    a = xdd_r + col(p["kp"]) * (x_r - x) + col(p["kv"]) * (xd_r - v)  # eq. 12
    return a, np.vstack([x_r, xd_r])


def impedance_inner_law(p, x, v, f, r, mem, dt):
    a, mem = inner_loop_step(p, dt, x, v, f, mem)
    return p["lam"] @ a + f, mem


def hybrid_pf_law(p, x, v, f, r, mem):
    """eqs. 13-15 with S at its contact value."""
    a_t = -col(p["kpp"]) * x - col(p["kdp"]) * v  # eq. 14
    a_n = col(p["c"]) * (-p["kpf"] * f - p["kdf"] * r) - col(p["kvf"]) * v  # eq. 15
    s = col(p["s"])
    return p["lam"] @ (s * a_t + (1 - s) * a_n) + f, mem


def hybrid_impedance_law(p, x, v, f, r, mem, dt):
    """eq. 14 on position axes, eqs. 11-12 on force axes; F_e compensated in the force subspace."""
    a_t = -col(p["kpp"]) * x - col(p["kdp"]) * v
    a_f, mem = inner_loop_step(p, dt, x, v, f, mem)
    s = col(p["s"])
    return p["lam"] @ (s * a_t + (1 - s) * a_f) + (1 - s) * f, mem


MEMORY = {"impedance_inner": 6, "hybrid_impedance": 6}


def law_step(law_id: str, dt: float):
    if law_id in ("joint_pd", "implicit"):
        return spring_law
    if law_id == "impedance":
        return impedance_law
    if law_id == "impedance_inner":
        return lambda *a: impedance_inner_law(*a, dt)
    if law_id in ("hybrid_pf", "hybrid_pf_abrupt"):
        return hybrid_pf_law
    if law_id == "hybrid_impedance":
        return lambda *a: hybrid_impedance_law(*a, dt)
    raise ValueError(f"no linear model of law {law_id!r}")


# --- the closed loop


@dataclass(frozen=True)
class Loop:
    """Everything but the contact: the law and its gains, the task, the control period ``dt``,
    the sensor chain (JR3 low-pass, None: none; whole ticks of delay) and the arm's model at ``q``."""

    law_id: str
    gains: object
    task: Task
    dt: float
    model: ArmModel
    q: tuple[float, float, float]
    sensor_lowpass_hz: float | None = 500.0
    delay_ticks: int = 0


def lowpass_gain(cutoff_hz: float | None, dt: float) -> float:
    """A first-order low-pass's gain per tick, y += a (u - y) (1: none)."""
    return 1.0 if cutoff_hz is None else 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


def closed_loop(loop: Loop, points, env: Environment) -> np.ndarray:
    """The one-tick transition matrix of the linearised loop, built column by column: each block
    of the state is advanced as the control tick and the plant's hold advance it."""
    dt, d = loop.dt, loop.delay_ticks
    lam = cartesian_mass(loop.model, loop.q)
    a, b, cw, dw, n = plant(lam, points, env)
    phi, gam, pm, gm = hold(a, b, cw, dw, dt)
    params = law_parameters(loop.law_id, loop.gains, loop.task, loop.model, loop.q, lam)
    step = law_step(loop.law_id, dt)
    sizes = {"w": len(a), "m": 3, "s": 3, "delay": 3 * d, "f": 3, "mem": MEMORY.get(loop.law_id, 0)}
    total = sum(sizes.values())
    state, at = {}, 0
    eye = np.eye(total)
    for name, size in sizes.items():
        state[name], at = eye[at:at + size], at + size
    # a law that reads no force (eqs. 6, 7) has no filter: its state passes the reading through unread
    cutoff_hz = force_cutoff_hz(loop.gains)
    a_s, alpha = lowpass_gain(loop.sensor_lowpass_hz, dt), 1.0 if cutoff_hz is None else lowpass_gain(cutoff_hz, dt)
    s = state["s"] + a_s * (state["m"] - state["s"])  # the JR3's low-pass of the tick-mean wrench
    line = state["delay"]
    y = line[-3:] if d else s
    f = state["f"] + alpha * (y - state["f"])  # the law's low-pass, and its backward-difference rate
    rate = alpha / dt * (y - state["f"])
    dim = n.shape[1]
    x, v = n @ state["w"][:dim], n @ state["w"][dim:]
    u, mem = step(params, x, v, f, rate, state["mem"])
    nxt = [phi @ state["w"] + gam @ u, pm @ state["w"] + gm @ u, s, np.vstack([s, line[:-3]]) if d else line, f, mem]
    return np.vstack(nxt)


def stability(matrix: np.ndarray, dt: float) -> Stability:
    """Margin and dominant mode of a one-tick transition matrix (see the module docstring)."""
    z = np.linalg.eigvals(matrix)
    z = z[np.abs(z - 1.0) > DRIFT_TOLERANCE]
    if len(z) == 0:
        return Stability(1.0, 0.0)
    dominant = z[np.argmax(np.abs(z))]
    return Stability(1.0 - float(abs(dominant)), abs(float(np.angle(dominant))) / (2 * math.pi * dt))


def analyse(loop: Loop, points, env: Environment) -> Stability:
    return stability(closed_loop(loop, points, env), loop.dt)


def perfect_inner_loop_roots(md: float, bd: float, kd: float, k: float, cutoff_hz: float) -> np.ndarray:
    """The continuous-time check of eqs. 11-12 with an inner loop that tracks X_r exactly, on a
    spring k, F_e through a first-order low-pass at a = 2 pi cutoff_hz:
    (Md s^2 + Bd s + Kd)(s + a) + k a = 0."""
    a = 2 * math.pi * cutoff_hz
    return np.roots([md, md * a + bd, kd + bd * a, (kd + k) * a])
