"""External loads as data: nodal load patterns, each scaled by a scalar time profile.

A ``LoadPattern`` holds (n, 6) nodal loads (force N, moment N m) on n nodes, in the world
axes (``frame="world"``: fixed directions, the node frames rotate under them) or in the
node frames (``frame="node"``: follower loads that turn with the node). At time t it
contributes ``profile.value(t) * values``.

Gravity is the consistent nodal load of a uniform acceleration field: M times the field
(g on every translational DOF, 0 on the rotational ones). For Hermite frame elements this
is exactly the work-equivalent load of the distributed weight, end moments included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rodsim.config.common import ProfileConfig
from rodsim.config.scenario import ScenarioConfig
from rodsim.errors import InputError
from rodsim.geometry.graph import RodGraph

DOF_PER_NODE = 6


@dataclass(frozen=True)
class Profile:
    """s(t), its rate s'(t) (1/s) and its integral from 0 (s) for one ``ProfileConfig``.

    Ramps and pulses have kinks and steps: their rate is the one-sided slope (the impulse
    of a step is not represented), so drive supports with ramps, smooth ramps or sines.
    """

    config: ProfileConfig = ProfileConfig()

    def value(self, t: float) -> float:
        c = self.config
        if c.kind == "constant":
            return 1.0
        if c.kind == "sine":
            return math.sin(2.0 * math.pi * c.frequency * t + c.phase)
        u = (t - c.start) / c.duration
        if c.kind == "pulse":
            return 1.0 if 0.0 <= u < 1.0 else 0.0
        u = min(max(u, 0.0), 1.0)
        return u if c.kind == "ramp" else u * u * (3.0 - 2.0 * u)

    def rate(self, t: float) -> float:
        c = self.config
        if c.kind in ("constant", "pulse"):
            return 0.0
        if c.kind == "sine":
            omega = 2.0 * math.pi * c.frequency
            return omega * math.cos(omega * t + c.phase)
        u = (t - c.start) / c.duration
        if not 0.0 <= u < 1.0:
            return 0.0
        return 1.0 / c.duration if c.kind == "ramp" else 6.0 * u * (1.0 - u) / c.duration

    def integral(self, t: float) -> float:
        c = self.config
        if c.kind == "constant":
            return t
        if c.kind == "sine":
            omega = 2.0 * math.pi * c.frequency
            return (math.cos(c.phase) - math.cos(omega * t + c.phase)) / omega
        if t <= c.start:
            return 0.0
        u = min((t - c.start) / c.duration, 1.0)
        after = max(t - c.start - c.duration, 0.0)
        if c.kind == "pulse":
            return c.duration * u
        inside = 0.5 * u * u if c.kind == "ramp" else u**3 - 0.5 * u**4
        return c.duration * inside + after


@dataclass(frozen=True, eq=False)
class LoadPattern:
    """Nodal loads on ``nodes`` (n,) int64: ``values`` (n, 6) = (force N, moment N m).

    ``frame`` is "world" or "node"; ``name`` ("gravity", "point[0]", ...) is for messages.
    """

    name: str
    nodes: np.ndarray
    values: np.ndarray
    frame: str
    profile: Profile


@dataclass(frozen=True, eq=False)
class LoadSet:
    """All loads of a scenario.

    Attributes:
        patterns: the load patterns.
        gravity: (3,) m/s^2, the gravity acceleration at full profile (zeros when none).
        gravity_load: (node_count, 6) the consistent nodal load of that gravity (N, N m),
            for the gravity potential; zeros when none.
        gravity_profile: the profile of gravity.
    """

    patterns: tuple[LoadPattern, ...]
    gravity: np.ndarray
    gravity_load: np.ndarray
    gravity_profile: Profile = Profile()

    def nodal(self, t: float, *, frame: str) -> np.ndarray:
        """(node_count, 6) sum of the patterns in ``frame`` at time t (N, N m)."""
        total = np.zeros_like(self.gravity_load)
        for pattern in self.patterns:
            if pattern.frame == frame:
                total[pattern.nodes] += pattern.profile.value(t) * pattern.values
        return total


def uniform_acceleration_load(mass, acceleration: np.ndarray) -> np.ndarray:
    """(node_count, 6) consistent nodal load M a of a uniform acceleration (m/s^2) field.

    ``mass`` is the (6N, 6N) sparse mass matrix, node-major DOFs.
    """
    node_count = mass.shape[0] // DOF_PER_NODE
    field = np.zeros((node_count, DOF_PER_NODE))
    field[:, :3] = acceleration
    return (mass @ field.ravel()).reshape(node_count, DOF_PER_NODE)


def select_scenario_nodes(item, graph: RodGraph, *, source: str) -> np.ndarray:
    """(n,) sorted node indices of a scenario entry's ``nodes``/``select`` (all when None)."""
    from rodsim.geometry.build import select_nodes

    if item.selector is None:
        return np.arange(graph.node_count, dtype=np.int64)
    return select_nodes(item, graph.node_position, source=source)


def build_loads(scenario: ScenarioConfig, graph: RodGraph, mass) -> LoadSet:
    """The ``LoadSet`` of a scenario on ``graph`` with mass matrix ``mass`` (6N, 6N)."""
    node_count = graph.node_count
    patterns = []
    gravity = np.zeros(3)
    gravity_load = np.zeros((node_count, DOF_PER_NODE))
    gravity_profile = Profile()
    if scenario.loads.gravity is not None:
        gravity = np.asarray(scenario.loads.gravity.acceleration, dtype=np.float64)
        gravity_profile = Profile(scenario.loads.gravity.profile)
        gravity_load = uniform_acceleration_load(mass, gravity)
        if np.any(gravity):
            patterns.append(LoadPattern("gravity", np.arange(node_count), gravity_load,
                                        "world", gravity_profile))
    for point in scenario.loads.point:
        nodes = select_scenario_nodes(point, graph, source=scenario.source)
        values = np.zeros((nodes.size, DOF_PER_NODE))
        values[:, :3] = point.force
        values[:, 3:] = point.torque
        if not np.any(values):
            raise InputError(f"{scenario.source}: {point.key_path}: force and torque are both "
                             "zero; give a force [fx, fy, fz] (N) or a torque (N m)")
        patterns.append(LoadPattern(point.key_path.removeprefix("loads."), nodes, values,
                                    point.frame, Profile(point.profile)))
    return LoadSet(patterns=tuple(patterns), gravity=gravity, gravity_load=gravity_load,
                   gravity_profile=gravity_profile)


def initial_velocity(scenario: ScenarioConfig, graph: RodGraph) -> np.ndarray:
    """(node_count, 6) initial DOF velocities (m/s, rad/s) in world axes; later entries win."""
    velocity = np.zeros((graph.node_count, DOF_PER_NODE))
    for entry in scenario.initial_velocity:
        nodes = select_scenario_nodes(entry, graph, source=scenario.source)
        omega = np.asarray(entry.angular_velocity)
        arm = graph.node_position[nodes] - np.asarray(entry.center)
        velocity[nodes, :3] = np.asarray(entry.velocity) + np.cross(omega, arm)
        velocity[nodes, 3:] = omega
    return velocity


@dataclass(frozen=True, eq=False)
class Forcing:
    """The loads of a run ready for stepping, in the frame the run is computed in.

    World-frame patterns (fixed directions; in body axes when a support moves) are stacked
    on the union of their nodes, node-frame (follower) patterns likewise:

    Attributes:
        world_nodes: (n_w,) int64; world_values: (P_w, n_w, 6) N, N m.
        node_nodes: (n_n,) int64; node_values: (P_n, n_n, 6) N, N m, in the node frames.
        world_profiles, node_profiles: one ``Profile`` per pattern, or None for the
            inertial patterns of a moving support (their scalars come from ``motion``).
        motion: the support motion (``rodsim.scene.supports``), or None.
        gravity: (3,) m/s^2 and gravity_profile: gravity at full profile (world axes).
        gravity_load: (node_count, 6) consistent nodal load of ``gravity`` (world axes).
    """

    world_nodes: np.ndarray
    world_values: np.ndarray
    world_profiles: tuple
    node_nodes: np.ndarray
    node_values: np.ndarray
    node_profiles: tuple
    motion: object
    gravity: np.ndarray
    gravity_profile: Profile
    gravity_load: np.ndarray

    @cached_property
    def _constant(self) -> tuple[np.ndarray, np.ndarray] | None:
        profiles = (*self.world_profiles, *self.node_profiles)
        if self.motion is None and all(p.config.kind == "constant" for p in profiles):
            return np.ones(len(self.world_profiles)), np.ones(len(self.node_profiles))
        return None

    @property
    def steady(self) -> bool:
        """Whether the loads are the same at every time (constant profiles, no support)."""
        return self._constant is not None

    def coefficients(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """((P_w,), (P_n,)) scalars of the world and node patterns at time t (read-only)."""
        if self._constant is not None:
            return self._constant
        world = np.array([p.value(t) if p is not None else 0.0 for p in self.world_profiles])
        if self.motion is not None:
            inertial = self.motion.state(t).body_coefficients(
                self.gravity * self.gravity_profile.value(t))
            world[len(world) - inertial.size:] = inertial
        node = np.array([p.value(t) for p in self.node_profiles])
        return world, node

    @cached_property
    def world_span(self) -> np.ndarray:
        """(r, P_w) orthonormal rows V spanning the world coefficients at every time:
        the loads c . W equal (V c) . (V W), a kernel's loads then r patterns, not P_w
        (with a support, ``coefficient_span`` of its motion for the 15 inertial ones;
        the identity otherwise)."""
        count = self.world_values.shape[0]
        if self.motion is None:
            return np.eye(count)
        inertial = self.motion.coefficient_span(self.gravity)
        static = count - inertial.shape[1]
        span = np.zeros((static + inertial.shape[0], count))
        span[:static, :static] = np.eye(static)
        span[static:, static:] = inertial
        return span

    def body_angular_velocity(self, t: float) -> np.ndarray | None:
        """(3,) rad/s the support's angular velocity in body axes, or None without support."""
        if self.motion is None:
            return None
        return self.motion.state(t).body_angular_velocity()


def _stack(patterns: list[LoadPattern], node_count: int) -> tuple[np.ndarray, np.ndarray]:
    if not patterns:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 0, DOF_PER_NODE))
    nodes = np.unique(np.concatenate([p.nodes for p in patterns]))
    where = np.full(node_count, -1, dtype=np.int64)
    where[nodes] = np.arange(nodes.size)
    values = np.zeros((len(patterns), nodes.size, DOF_PER_NODE))
    for index, pattern in enumerate(patterns):
        np.add.at(values[index], where[pattern.nodes], pattern.values)
    return nodes, values


def build_forcing(loads: LoadSet, *, motion=None, inertial: np.ndarray | None = None
                  ) -> Forcing:
    """Stack a ``LoadSet`` for stepping; with a support ``motion``, its (15, N, 6)
    ``inertial`` patterns (``rodsim.scene.supports.inertial_patterns``) replace gravity."""
    node_count = loads.gravity_load.shape[0]
    world = [p for p in loads.patterns if p.frame == "world"
             and not (motion is not None and p.name == "gravity")]
    follower = [p for p in loads.patterns if p.frame == "node"]
    world_nodes, world_values = _stack(world, node_count)
    profiles = [p.profile for p in world]
    if motion is not None:
        if world:
            # Put point loads and inertial patterns on all nodes (the inertial ones are).
            full = np.zeros((len(world), node_count, DOF_PER_NODE))
            full[:, world_nodes] = world_values
            world_values = full
        else:
            world_values = np.zeros((0, node_count, DOF_PER_NODE))
        world_nodes = np.arange(node_count, dtype=np.int64)
        world_values = np.concatenate([world_values, inertial], axis=0)
        profiles += [None] * inertial.shape[0]
    node_nodes, node_values = _stack(follower, node_count)
    return Forcing(world_nodes=world_nodes, world_values=world_values,
                   world_profiles=tuple(profiles), node_nodes=node_nodes,
                   node_values=node_values, node_profiles=tuple(p.profile for p in follower),
                   motion=motion, gravity=loads.gravity, gravity_profile=loads.gravity_profile,
                   gravity_load=loads.gravity_load)
