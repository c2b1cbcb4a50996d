"""The Chipmunk plant: the paper's arm and its environment in Pymunk, stepped one control tick at a time.

(Longer than most modules: one space and everything that builds, steps and reads it; split, the
hot path of a tick would run across module boundaries.)

Everything that runs per physics substep runs inside Chipmunk, in C:

- each joint's actuator and viscous friction are one damped rotary spring between adjacent links:
  its stiffness is negligible and its rest angle is set once per tick so that it applies the
  commanded torque, equal and opposite on the two links; its damping is the viscous coefficient;
- Coulomb friction with true stiction is a zero-rate motor between adjacent links whose maximum
  torque is the Coulomb level;
- joint limits are rotary limit joints;
- the environment is rigid, or each of its surfaces a body on a damped spring (``Mount``): the
  compliance of the fixture and of the contact, which makes jam forces a matter of stiffness rather
  than of how far the contact solver converged.

Chipmunk's internals (its C step, batched readers, struct fields) are reached only through
``chipmunk.py``, which proves each layout when imported. Readings are the tick's means, as the
arm's momentum balance over the tick needs them: the contact wrench from the contact impulses of
all its substeps (per contact point wherever a contact has two, so its moment is exact), the
friction torques from the stiction motors' impulses of all its substeps; the wrist wrench from the
tool's momentum balance over the tick (``tool.wrist_wrench``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from . import chipmunk as cp
from .arm import N_JOINTS, ArmParams
from .plant import PhysicsParams, PlantState, check_plant_inputs, resting_state
from .scenes import Mount, Scene, surface_origin
from .sensor import SensorParams, WristSensor
from .tool import Disc, in_sensor_frame, tool_collision_shapes, wrist_wrench

# A torque source as a rotary spring: torque = K (rest - q); with K this small, the change of q
# within one tick alters the torque by ~1e-11 N m.
_ACTUATOR_STIFFNESS = 1e-9
# where each link's state is in a cp.BodyStates read (links are the first bodies added)
_A1, _A2, _A3 = (cp.at(i, cp.ANGLE) for i in range(N_JOINTS))
_W1, _W2, _W3 = (cp.at(i, cp.OMEGA) for i in range(N_JOINTS))
_Y2, _Z2, _Y3, _Z3 = cp.at(1, cp.Y), cp.at(1, cp.Z), cp.at(2, cp.Y), cp.at(2, cp.Z)
_VY3, _VZ3 = cp.at(2, cp.VY), cp.at(2, cp.VZ)
_IMPULSE = cp.MOTOR_IMPULSE_WORD  # cp.motor_impulse, inlined: it runs per joint per tick
_TOOL_CATEGORY = 0b01
_ENV_CATEGORY = 0b10


def solver_settings(physics: PhysicsParams) -> dict:
    """What the log's ``physics`` record says of Chipmunk's solver."""
    return {"iterations": physics.iterations, "collision_slop_m": physics.collision_slop_m}


class ChipmunkPlant:
    """The arm of ``arm`` in ``scene``, starting at rest at joint angles ``q0`` (``sim2d.Plant``)."""

    engine = "chipmunk"
    version = cp.PYMUNK_VERSION

    def __init__(
        self,
        arm: ArmParams,
        scene: Scene,
        q0: np.ndarray,
        *,
        physics: PhysicsParams = PhysicsParams(),
        sensor: SensorParams = SensorParams(),
        seed: int = 0,
    ) -> None:
        q0 = check_plant_inputs(arm, scene, q0)
        check_buildable(arm, scene)
        self.arm, self.scene, self.physics = arm, scene, physics
        self.t = 0.0
        self._h = physics.dt / physics.substeps
        self.sensor = WristSensor(sensor, physics.dt, seed)

        self.space = space = pymunk.Space()
        space.gravity = (0.0, -arm.gravity_mps2)
        space.iterations = physics.iterations
        space.collision_slop = physics.collision_slop_m
        space.sleep_time_threshold = float("inf")
        # Chipmunk keeps a pair's arbiter, with its last contacts and impulses, for this many steps
        # after the shapes part; the readers would count those stale impulses again. One: gone at once.
        space.collision_persistence = 1
        self._shape_count = 0
        self._build_arm()
        self._build_environment()
        self._arbiters = cp.ArbiterRows(space)
        self._collect_arbiters = self._arbiters.collector()
        self._bodies = cp.BodyStates(space, N_JOINTS + len(self.environment_bodies))
        # each compliant surface's body: where its (y, z) is in a BodyStates read, and its rest
        self._surfaces = {body.id: (cp.at(N_JOINTS + n, cp.Y), *body.position)
                          for n, body in enumerate(self.environment_bodies)}
        self._tool_body_id = self.links[2].id
        self.set_state(q0, np.zeros(N_JOINTS))
        self._tau = np.zeros(N_JOINTS)
        self._brakes: list[pymunk.SimpleMotor] | None = None

    # --- construction -------------------------------------------------------------------------

    def _build_arm(self) -> None:
        arm, space = self.arm, self.space
        tool = arm.tool
        l3 = arm.links[2]
        self.links: list[pymunk.Body] = []
        for i, link in enumerate(arm.links):
            if i < 2:
                body = pymunk.Body(link.mass_kg, link.inertia_kgm2)
                body.center_of_gravity = (link.com_m, 0.0)
            else:  # link 3 carries the tool: one rigid body, the tool's share tracked for the sensor
                tool_com = l3.length_m + tool.com_m
                mass = l3.mass_kg + tool.mass_kg
                com = (l3.mass_kg * l3.com_m + tool.mass_kg * tool_com) / mass
                inertia = (
                    l3.inertia_kgm2 + l3.mass_kg * (l3.com_m - com) ** 2
                    + tool.inertia_kgm2 + tool.mass_kg * (tool_com - com) ** 2
                )
                body = pymunk.Body(mass, inertia)
                body.center_of_gravity = (com, 0.0)
            self.links.append(body)
        space.add(*self.links)

        self._tcp_local = (l3.length_m + tool.length_m, 0.0)
        self._flange_local = (l3.length_m, 0.0)
        self._tool_com_from_cog_m = l3.length_m + tool.com_m - self.links[2].center_of_gravity.x
        self._tool_shapes = self._tool_collision_shapes()
        self._line_contacts = any(isinstance(shape, pymunk.Poly) for shape in self._tool_shapes)  # circles touch at a point
        for shape in self._tool_shapes:
            shape.friction = self.scene.contact_mu
            shape.filter = pymunk.ShapeFilter(categories=_TOOL_CATEGORY, mask=_ENV_CATEGORY)
        for shape in self._tool_shapes:
            self._add_shape(shape)

        # every zero-rate motor on a joint (stiction; the brakes once engaged): its joint and its
        # struct words, whose impulse is summed over each tick's substeps
        self._pivots, self._actuators, self._viscous = [], [], []
        self._holding_joints, self._holding_words = [], []
        friction = arm.friction
        for i in range(N_JOINTS):
            parent = space.static_body if i == 0 else self.links[i - 1]
            child = self.links[i]
            # anchors in each body's frame: the joint is the parent's distal end and the child's origin
            anchor_parent = arm.base_yz_m if i == 0 else (arm.links[i - 1].length_m, 0.0)
            pivot = pymunk.PivotJoint(parent, child, anchor_parent, (0.0, 0.0))
            viscous = friction.viscous_nms[i] if friction.enabled else 0.0
            actuator = pymunk.DampedRotarySpring(child, parent, 0.0, _ACTUATOR_STIFFNESS, viscous)
            limit = pymunk.RotaryLimitJoint(parent, child, arm.q_min_rad[i], arm.q_max_rad[i])
            space.add(pivot, actuator, limit)
            self._pivots.append(pivot)
            self._actuators.append(actuator._constraint)
            if viscous > 0:
                self._viscous.append((i, viscous))
            if friction.enabled and friction.coulomb_nm[i] > 0:
                motor = pymunk.SimpleMotor(child, parent, 0.0)
                motor.max_force = friction.coulomb_nm[i]
                space.add(motor)
                self._holding_joints.append(i)
                self._holding_words.append(cp.motor_words(motor))

    def _add_shape(self, shape: pymunk.Shape) -> None:
        """Chipmunk numbers shapes from a process-wide counter and orders contacts by those numbers,
        so a trial would depend on what its process ran before: number them per plant, before they
        enter the space (renumbering an indexed shape corrupts the index)."""
        self._shape_count += 1
        cp.set_shape_hash_id(shape, self._shape_count)
        self.space.add(shape)

    def _tool_collision_shapes(self) -> list[pymunk.Shape]:
        """The tool's collision geometry (``tool.tool_collision_shapes``) on link 3."""
        body = self.links[2]
        return [pymunk.Circle(body, shape.radius_m, shape.center) if isinstance(shape, Disc)
                else pymunk.Poly(body, list(shape.vertices))
                for shape in tool_collision_shapes(self.arm.tool, self.arm.links[2].length_m)]

    def _build_environment(self) -> None:
        """Each of the scene's surfaces (its convex polygons) on the ground, rigidly, or each on its
        own spring-damper in Y and Z with its rotation locked (``Mount``): a tool wedged between two
        surfaces then deflects each by its share of the force over k, where a rigid jam would leave
        the split to the solver."""
        scene, space = self.scene, self.space
        mount = scene.mount
        self.environment_bodies = []
        for name, vertices in scene.polygons().items():
            if mount.rigid:
                body, origin = space.static_body, (0.0, 0.0)
            else:
                origin = surface_origin(vertices)
                body = self._sprung_body(origin, mount)
                self.environment_bodies.append(body)
            local = [(y - origin[0], z - origin[1]) for y, z in vertices]
            shape = pymunk.Poly(body, local)
            shape.friction = 1.0  # Chipmunk multiplies the two shapes' coefficients
            shape.filter = pymunk.ShapeFilter(categories=_ENV_CATEGORY, mask=_TOOL_CATEGORY)
            self._add_shape(shape)

    def _sprung_body(self, origin: tuple[float, float], mount: Mount) -> pymunk.Body:
        """A body of ``mount.mass_kg`` at ``origin`` held by two damped springs, along Y and Z,
        preloaded against its weight so that it rests at ``origin``; it cannot rotate."""
        space, k, m = self.space, mount.stiffness_n_per_m, mount.moving_mass_kg
        body = pymunk.Body(m, math.inf)  # it cannot turn: no constraint to solve for that
        body.position = origin
        space.add(body)
        c = mount.damping_ns_per_m
        lever = 1.0  # springs anchored 1 m away act along Y and Z for deflections of microns
        sag = m * self.arm.gravity_mps2 / k
        y_spring = pymunk.DampedSpring(space.static_body, body, (origin[0] - lever, origin[1]), (0.0, 0.0),
                                       lever, k, c)
        z_spring = pymunk.DampedSpring(space.static_body, body, (origin[0], origin[1] - lever), (0.0, 0.0),
                                       lever + sag, k, c)
        space.add(y_spring, z_spring)
        return body

    # --- state -------------------------------------------------------------------------------

    def set_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Place every link at joint angles ``q`` with joint velocities ``qd`` (consistent with the
        joints, so the solver starts with no error to correct)."""
        joint = np.array(self.arm.base_yz_m, dtype=float)
        angle = omega = 0.0
        joint_vel = np.zeros(2)
        for i, body in enumerate(self.links):
            angle += q[i]
            omega += qd[i]
            body.angle = angle
            body.position = tuple(joint)
            body.angular_velocity = omega
            c, s = math.cos(angle), math.sin(angle)
            r_cog = np.array([c * body.center_of_gravity.x, s * body.center_of_gravity.x])
            body.velocity = tuple(joint_vel + omega * np.array([-r_cog[1], r_cog[0]]))
            length = self.arm.links[i].length_m
            r_next = np.array([c * length, s * length])
            joint_vel = joint_vel + omega * np.array([-r_next[1], r_next[0]])
            joint = joint + r_next
        self.space.reindex_shapes_for_body(self.links[2])
        self._q, self._qd = [float(v) for v in q], [float(v) for v in qd]
        self._tool_motion = self._tool_motion_of(self._read_links())

    def _read_links(self) -> list[float]:
        """Each link's (y, z, angle, vy, vz, omega), link after link, from one call into Chipmunk
        (Pymunk's body properties cost ~0.5 us each). (y, z) is the link's origin, its proximal
        joint; (vy, vz) is its centre of gravity's velocity."""
        return self._bodies.read()

    def _tool_motion_of(self, links: list[float]) -> tuple[float, float, float]:
        """(vy, vz) of the tool's centre of mass and link 3's angular rate, from ``_read_links``."""
        angle, vy, vz, omega = links[_A3], links[_VY3], links[_VZ3], links[_W3]
        r = self._tool_com_from_cog_m
        return vy - omega * r * math.sin(angle), vz + omega * r * math.cos(angle), omega

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        links = self._read_links()
        a1, a2, a3, w1, w2, w3 = links[_A1], links[_A2], links[_A3], links[_W1], links[_W2], links[_W3]
        return np.array([a1, a2 - a1, a3 - a2]), np.array([w1, w2 - w1, w3 - w2])

    def joint_points(self) -> list[tuple[float, float]]:
        """(Y, Z) of the base, joint 2, joint 3, the flange and the TCP: the arm as a polyline."""
        links = self._read_links()
        y3, z3, a3 = links[_Y3], links[_Z3], links[_A3]
        c, s = math.cos(a3), math.sin(a3)
        flange, reach = self._flange_local[0], self._tcp_local[0]
        return [tuple(self.arm.base_yz_m), (links[_Y2], links[_Z2]), (y3, z3),
                (y3 + flange * c, z3 + flange * s), (y3 + reach * c, z3 + reach * s)]

    def tcp_pose(self) -> np.ndarray:
        links = self._read_links()
        y3, z3, a3 = links[_Y3], links[_Z3], links[_A3]
        reach = self._tcp_local[0]
        return np.array([y3 + reach * math.cos(a3), z3 + reach * math.sin(a3), a3])

    def initial_state(self) -> PlantState:
        """The state at t = 0: ``resting_state``."""
        q, qd = self.joint_state()
        return resting_state(self.arm, self.sensor, self.t, q, qd, self._tau, self.tcp_pose())

    # --- stepping ----------------------------------------------------------------------------

    @property
    def braked(self) -> bool:
        """Whether the joint brakes are engaged (``engage_brakes``)."""
        return self._brakes is not None

    def engage_brakes(self) -> None:
        """A protective stop: the drives are cut (later commanded torques are ignored) and each
        joint's brake holds it with up to ``arm.brake_nm``, as a zero-rate motor between adjacent
        links, solved in Chipmunk like the stiction. A moving joint slides on its brake until it
        stops; the arm then holds its pose against gravity and contact."""
        if self._brakes is not None:
            return
        self._brakes = []
        for i in range(N_JOINTS):
            parent = self.space.static_body if i == 0 else self.links[i - 1]
            brake = pymunk.SimpleMotor(self.links[i], parent, 0.0)
            brake.max_force = self.arm.brake_nm[i]
            self.space.add(brake)
            self._brakes.append(brake)
            self._holding_joints.append(i)
            self._holding_words.append(cp.motor_words(brake))

    def step(self, tau: np.ndarray, external_wrench: np.ndarray | None = None) -> PlantState:
        """Apply joint torques ``tau`` (N m, clipped to the actuator limits) for one tick, and
        optionally an ``external_wrench`` (fy, fz, mx; world frame, at the TCP) on the tool, as a
        hand or a disturbance would push it. It counts as part of the environment's wrench on the
        tool (``contact_wrench``) and the sensor feels it. With the brakes engaged the drives apply
        no torque."""
        m0, m1, m2 = self.arm.tau_max_nm
        if self._brakes is not None:
            tau = (0.0, 0.0, 0.0)
        t0, t1, t2 = float(tau[0]), float(tau[1]), float(tau[2])
        tau = [min(max(t0, -m0), m0), min(max(t1, -m1), m1), min(max(t2, -m2), m2)]
        if not math.isfinite(tau[0] + tau[1] + tau[2]):
            raise FloatingPointError(f"non-finite joint torque commanded: {tau!r}")
        q = self._q
        set_rest = cp.set_rest_angle  # pymunk's property setter costs ~1 us each
        for i, actuator in enumerate(self._actuators):
            set_rest(actuator, q[i] + tau[i] / _ACTUATOR_STIFFNESS)
        self._tau = np.array(tau)  # as applied, after saturation
        link3 = self.links[2]
        # Chipmunk's step directly: Pymunk's Space.step only adds bookkeeping for objects added or
        # removed during a step, which the plant never does.
        h, raw_space, arbiters, step = self._h, self.space._space, self._arbiters, cp.step
        arbiters.clear()
        collect, count = self._collect_arbiters, arbiters.count
        push = None if external_wrench is None else tuple(float(v) for v in external_wrench)
        holding = self._holding_words
        held = [0.0] * len(holding)  # each holding motor's impulse over the tick
        line_substeps = []  # (first row, end row, exact moment about the world origin)
        line_contacts = self._line_contacts
        start = 0
        for _ in range(self.physics.substeps):
            if push is not None:  # body forces reset after every step
                link3.apply_force_at_world_point(push[:2], link3.local_to_world(self._tcp_local))
                link3.torque += push[2]
            step(raw_space, h)
            collect()
            for n, words in enumerate(holding):
                held[n] += words[_IMPULSE]
            end = count()
            if end > start and line_contacts and arbiters.has_line_contact(start, end):
                line_substeps.append((start, end, self._substep_moment()))
            start_of_last, start = start, end
        self.t += self.physics.dt
        return self._observe(start_of_last, line_substeps, push, held)

    def _contacts(self, rows_before_last: int, line_substeps: list[tuple[int, int, float]],
                  tcp: tuple[float, float], links: list[float]) -> tuple[list[float], int, float]:
        """The tick's mean contact wrench on the tool (world, moment about the TCP), the number of
        contact points at its end, and the deepest penetration over all its substeps (m): how far
        the tool is into the environment's undeformed surface, i.e. the shapes' overlap plus, on a
        compliant surface, its deflection along the contact normal (its modelled deformation).

        Each arbiter's impulse is summed over the substeps and applied at the midpoint of its
        contacts, which is exact for one-point contacts. A substep with a two-point (line) contact
        (``line_substeps``: its rows and its moment from each point's own impulse) contributes
        that moment instead, so the moment is exact at every substep."""
        # Plain floats (a tick has ~10 rows, where numpy's per-call overhead costs 5x a loop), summed
        # with math.fsum: Chipmunk lists arbiters in an order set by memory addresses, and only an
        # exactly rounded sum makes a trial independent of the process it runs in.
        if self._arbiters.empty():
            return [0.0, 0.0, 0.0], 0, 0.0
        rows = self._arbiters.rows()  # in the order of cp.ARBITER_WORDS and cp.ARBITER_FLOATS
        tool = self._tool_body_id
        exact = {row for first, end, _ in line_substeps for row in range(first, end)} if line_substeps else ()
        j_y, j_z = [], []
        torque = [moment for _, _, moment in line_substeps]  # about the world origin
        depth, count = 0.0, 0
        surfaces = self._surfaces
        for row, ((body_a, body_b, n_points), (iy, iz, ny, nz, ya1, za1, yb1, zb1, d1, ya2, za2, yb2, zb2, d2)) \
                in enumerate(rows):
            if n_points == 0:
                continue
            if body_a != tool:  # the impulse acts on body A, the normal points from A to B
                iy, iz, ny, nz, body_b = -iy, -iz, -ny, -nz, body_a
            if n_points == 1:
                py, pz, deepest = (ya1 + yb1) / 2, (za1 + zb1) / 2, d1
            else:
                py, pz, deepest = (ya1 + yb1 + ya2 + yb2) / 4, (za1 + zb1 + za2 + zb2) / 4, min(d1, d2)
            j_y.append(iy)
            j_z.append(iz)
            if row not in exact:
                torque.append(py * iz - pz * iy)
            if body_b in surfaces:  # its deflection away from the tool
                at, rest_y, rest_z = surfaces[body_b]
                deepest -= (links[at] - rest_y) * ny + (links[at + 1] - rest_z) * nz
            if -deepest > depth:
                depth = -deepest
            if row >= rows_before_last:
                count += n_points
        if not j_y:
            return [0.0, 0.0, 0.0], 0, 0.0
        force_y, force_z = math.fsum(j_y), math.fsum(j_z)
        moment = math.fsum(torque) - (tcp[0] * force_z - tcp[1] * force_y)
        dt = self.physics.dt
        return [force_y / dt, force_z / dt, moment / dt], count, depth

    def _substep_moment(self) -> float:
        """The last substep's contact impulse moment on the tool about the world origin, from each
        contact point's own impulse (Chipmunk's jnAcc, jtAcc), which Pymunk's API does not expose."""
        return math.fsum(py * jz - pz * jy for py, pz, jy, jz in cp.contact_point_impulses(self.links[2]))

    def _friction_torques(self, held: list[float], qd: list[float]) -> list[float]:
        """Each joint's friction torque averaged over the tick (N m), as the contact wrench is: the
        holding motors' impulses over the tick (``held``, acting on the child link, hence the
        sign), plus the viscous term at the tick's mean rate."""
        tau_f = [0.0, 0.0, 0.0]
        for i, impulse in zip(self._holding_joints, held):
            tau_f[i] -= impulse
        dt = self.physics.dt
        tau_f = [t / dt for t in tau_f]
        for i, damping in self._viscous:
            tau_f[i] -= damping * (qd[i] + self._qd[i]) / 2
        return tau_f

    def _observe(self, rows_before_last: int, line_substeps: list[tuple[int, int, float]],
                 push: tuple[float, float, float] | None, held: list[float]) -> PlantState:
        links = self._read_links()
        a1, a2, a3, w1, w2, w3 = links[_A1], links[_A2], links[_A3], links[_W1], links[_W2], links[_W3]
        self._q = q = [a1, a2 - a1, a3 - a2]
        qd = [w1, w2 - w1, w3 - w2]
        cos, sin = math.cos(a3), math.sin(a3)
        reach = self._tcp_local[0]
        tcp = (links[_Y3] + reach * cos, links[_Z3] + reach * sin)
        contact, count, depth = self._contacts(rows_before_last, line_substeps, tcp, links)
        if push is not None:
            contact = [c + p for c, p in zip(contact, push)]
        before, self._tool_motion = self._tool_motion, self._tool_motion_of(links)
        wy, wz, wm = wrist_wrench(self.arm, self.physics.dt, contact, cos, sin, before, self._tool_motion)
        tau_friction, self._qd = self._friction_torques(held, qd), qd
        reported, saturated = self.sensor.read(in_sensor_frame((wy, wz, wm), cos, sin))
        return PlantState(
            t=self.t,
            q=np.array(q),
            qd=np.array(qd),
            tau=self._tau,
            tau_friction=np.array(tau_friction),
            ee=np.array([tcp[0], tcp[1], a3]),
            contact_wrench=np.array(contact),
            wrist_wrench_world=np.array([wy, wz, wm]),
            wrench_sensor=reported,
            sensor_saturated=saturated,
            n_contacts=count,
            max_penetration_m=depth,
        )

    def energy(self) -> float:
        """Kinetic plus gravitational potential energy of the arm (J): a check on the integrator."""
        g = self.arm.gravity_mps2
        # not Body.kinetic_energy: Chipmunk's omits the factor 1/2
        return sum(
            0.5 * (b.mass * b.velocity.dot(b.velocity) + b.moment * b.angular_velocity**2)
            + b.mass * g * b.local_to_world(b.center_of_gravity).y
            for b in self.links
        )


PLANT = ChipmunkPlant
VERSION = cp.PYMUNK_VERSION


def check_buildable(arm: ArmParams, scene: Scene) -> None:
    """Chipmunk's constraints join two bodies each: a joint's rotor, which turns with the joint's
    rate relative to the previous link, has no place among them."""
    for i, inertia in enumerate(arm.rotor_inertia_kgm2):
        if inertia != 0:
            raise ValueError(f"arm.rotor_inertia_kgm2[{i}] must be 0 on the chipmunk engine (it cannot model a "
                             f"rotor's reflected inertia), got {inertia!r}")
