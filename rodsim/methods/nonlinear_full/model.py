"""The geometrically exact model of a rod graph: residual forces and their tangents.

``NonlinearModel`` binds the elements, the mass, the loads, the damping and the fixed
DOFs of one graph; ``NonlinearModel.evaluate`` gives, at one configuration (and, for
dynamics, velocities and accelerations), the residual

    r = f_elastic + grad V_gravity - f_nodal + f_inertial + f_damping      (N, 6)

and, when asked, the blocks of its derivative (``Evaluation.blocks``). Damping is the
linear model's Rayleigh damping made frame-indifferent: a M(d) v (mass part, with the
mass of ``inertia``) plus b B^T K_local B v (stiffness part, B the derivative of the
local deformations: the elastic rates in the corotated frame, so a rigid motion is not
damped by it). Its tangent holds the derivative in v; the change of B with the
configuration, a term of the size b |v| K, is left out (Newton still converges, at a
slightly lower rate when b is large).

``Supports`` holds the prescribed DOFs: the constrained nodes at rest, or riding a rigid
motion x_i(t) = Q(t) (x_i0 - p) + p + d(t), R_i(t) = Q(t), with the exact velocities and
accelerations of that motion (the model works in the world frame, so a moving support
needs no inertial loads of its own).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rodsim.config.scenario import DampingConfig
from rodsim.errors import InputError
from rodsim.geometry.graph import RodGraph
from rodsim.methods.nonlinear_full.element import (
    ElementProperties,
    elastic_stress,
    element_residual,
    kinematics,
    strain_energy,
    variations,
)
from rodsim.methods.nonlinear_full.external import ExternalLoads, LoadFactors, add_stress
from rodsim.methods.nonlinear_full.inertia import (
    MassCoefficients,
    inertial_force,
    inertial_jacobians,
    kinetic_energy,
)
from rodsim.methods.nonlinear_full.system import Scatter
from rodsim.rotations import log_map, skew
from rodsim.scene.loads import LoadSet
from rodsim.scene.supports import MotionState

_MOTION_STEP = 1e-4  # s: central differences of a motion given as bare poses
CHUNK_EDGES = 1024


def _pose_function(motion):
    """t -> ``MotionState`` (``rodsim.scene.supports``) for a motion given as an object
    with ``state(t)``, a callable returning a ``MotionState``, or a callable returning
    (Q, pivot, offset); for the last, rates come from central differences (error ~
    (1e-4 s)^2 times the motion's third derivative)."""

    def sample(t):
        return motion.state(t) if hasattr(motion, "state") else motion(t)

    if isinstance(sample(0.0), MotionState):
        return sample

    def poses(t):
        return [tuple(np.asarray(v, dtype=np.float64) for v in motion(t + k * _MOTION_STEP))
                for k in (-2, -1, 0, 1, 2)]

    def omega(a, b, h):  # spatial angular velocity between two rotations h apart
        return log_map(b @ a.T) / h

    def from_poses(t):
        (q2m, _, d2m), (q1m, _, d1m), (q, p, d), (q1, _, d1), (q2, _, d2) = poses(t)
        h = _MOTION_STEP
        alpha = (omega(q, q2, 2 * h) - omega(q2m, q, 2 * h)) / (2 * h)
        return MotionState(q, log_map(q), p, d, (d1 - d1m) / (2 * h),
                           (d1 - 2 * d + d1m) / h**2, omega(q1m, q1, 2 * h), alpha)

    return from_poses


@dataclass(frozen=True)
class Prescribed:
    """Prescribed values at one time for every node (used where ``Supports`` fixes them):
    positions (N, 3) m, the rotations (N, 3, 3) of the rotation-fixed nodes, velocities
    and accelerations (N, 6) (m/s, rad/s; m/s^2, rad/s^2)."""

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def _rigid(pose: MotionState, points: np.ndarray):
    """(positions (n, 3), velocities (n, 6), accelerations (n, 6)) of body points at rest
    positions ``points`` (n, 3) carried by the rigid motion ``pose``."""
    arm = (points - pose.pivot) @ pose.rotation.T
    omega, alpha = pose.angular_velocity, pose.angular_acceleration
    velocity = np.empty((points.shape[0], 6))
    acceleration = np.empty((points.shape[0], 6))
    velocity[:, :3] = np.cross(omega, arm) + pose.velocity
    velocity[:, 3:] = omega
    acceleration[:, :3] = (np.cross(alpha, arm) + np.cross(omega, np.cross(omega, arm))
                           + pose.acceleration)
    acceleration[:, 3:] = alpha
    return arm + pose.pivot + pose.offset, velocity, acceleration


class Supports:
    """The fixed DOFs ``fixed`` (N, 6) of nodes at ``rest`` (N, 3), at rest or carried by
    ``motion`` (see ``_pose_function``), and the handles ``handles`` ((nodes (n,), motion)
    pairs: those nodes carried by their own motion instead). Rotations are fixed all
    three or none."""

    def __init__(self, rest: np.ndarray, fixed: np.ndarray, motion=None,
                 handles: tuple = ()) -> None:
        rotation = fixed[:, 3:]
        partial = np.flatnonzero(rotation.any(axis=1) & ~rotation.all(axis=1))
        if partial.size:
            raise InputError(f"node {int(partial[0])}: only some of its rotation DOFs are "
                             "fixed; nonlinear_full fixes a node's rotation whole (fix: "
                             "rotation or all) or not at all")
        self.rest = rest
        self.position_mask = fixed[:, :3]
        self.rotation_nodes = rotation.all(axis=1)
        self.moving = motion is not None or bool(handles)
        self._pose = _pose_function(motion) if motion is not None else None
        self._handles = tuple((np.asarray(nodes), _pose_function(handle_motion))
                              for nodes, handle_motion in handles)

    def at(self, t: float) -> Prescribed:
        """The prescribed values at time t (s)."""
        count = self.rest.shape[0]
        if self._pose is None:
            position, rotation = self.rest.copy(), np.repeat(np.eye(3)[None], count, axis=0)
            velocity, acceleration = np.zeros((count, 6)), np.zeros((count, 6))
        else:
            pose = self._pose(t)
            position, velocity, acceleration = _rigid(pose, self.rest)
            rotation = np.repeat(pose.rotation[None], count, axis=0)
        for nodes, handle_pose in self._handles:
            pose = handle_pose(t)
            position[nodes], velocity[nodes], acceleration[nodes] = _rigid(pose, self.rest[nodes])
            rotation[nodes] = pose.rotation
        return Prescribed(position, rotation, velocity, acceleration)

    def impose(self, prescribed: Prescribed, position: np.ndarray, rotation: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Copies of ``position`` (N, 3) and ``rotation`` (N, 3, 3) with the fixed DOFs set."""
        position = np.where(self.position_mask, prescribed.position, position)
        rotation = rotation.copy()
        rotation[self.rotation_nodes] = prescribed.rotation[self.rotation_nodes]
        return position, rotation


class NonlinearModel:
    """The elements, mass, loads, damping and fixed DOFs of one rod graph.

    Args:
        graph: the rod graph (rest state: its node positions, R = I).
        loads: the scenario's loads (``rodsim.scene.loads.build_loads``).
        fixed_dof: (N, 6) bool, the DOFs the constraints fix
            (``rodsim.fem.assembly.fixed_dof_mask``).
        damping: Rayleigh coefficients (mass 1/s, stiffness s).
    """

    def __init__(self, graph: RodGraph, *, loads: LoadSet, fixed_dof: np.ndarray,
                 damping: DampingConfig | None = None) -> None:
        self.graph = graph
        self.rest = np.asarray(graph.node_position, dtype=np.float64)
        self.node_count = graph.node_count
        self.props = ElementProperties.from_graph(graph)
        self.mass = MassCoefficients.from_properties(self.props)
        self.loads = ExternalLoads(loads, self.props, self.node_count)
        self.fixed = np.asarray(fixed_dof, dtype=bool).reshape(self.node_count, 6)
        self.free = ~self.fixed.ravel()
        self.free_index = np.flatnonzero(self.free)
        self.scatter = Scatter(self.props.edge_nodes, self.free)
        count = self.props.edge_count
        self.chunks = [(edges, self.props.take(edges), self.mass.take(edges))
                       for edges in (slice(start, min(count, start + CHUNK_EDGES))
                                     for start in range(0, count, CHUNK_EDGES))]
        self.damping = damping or DampingConfig()
        # Moments are compared with forces over the mean rod length.
        self.length_scale = float(np.mean(self.props.rest_length))
        row = np.array([1.0, 1.0, 1.0] + [1.0 / self.length_scale] * 3)
        self.node_weights = np.tile(row, (self.node_count, 1))
        self.weights = self.node_weights.reshape(-1)[self.free]
        # A Newton correction this small (m) is at the positions' rounding.
        self.rounding = 64.0 * np.finfo(float).eps * (
            float(np.abs(self.rest).max()) + float(np.ptp(self.rest, axis=0).max()))
        # Updates: rotations (rad) times the length compare with displacements (m).
        self._kept_kinematics = None  # (position, rotation, Kinematics)
        self.update_weights = np.tile(np.array([1.0] * 3 + [self.length_scale] * 3),
                                      self.node_count)[self.free]

    def evaluate(self, position: np.ndarray, rotation: np.ndarray, factors: LoadFactors, *,
                 velocity: np.ndarray | None = None, acceleration: np.ndarray | None = None
                 ) -> Evaluation:
        """The residual at one state; ``velocity``/``acceleration`` (N, 6) for dynamics."""
        return Evaluation(self, position, rotation, factors, velocity, acceleration)

    def element_values(self, nodal: np.ndarray) -> np.ndarray:
        """(E, 12) the values (N, 6) of each edge's two nodes."""
        nodes = self.props.edge_nodes
        return np.concatenate([nodal[nodes[:, 0]], nodal[nodes[:, 1]]], axis=1)

    def _energy_kinematics(self, position: np.ndarray, rotation: np.ndarray):
        """``kinematics`` (unchecked) of a configuration, the last one kept: a stored frame's
        strain and gravity energies and the next step's work ask for the same one."""
        kept = self._kept_kinematics
        if (kept is not None and np.array_equal(kept[0], position)
                and np.array_equal(kept[1], rotation)):
            return kept[2]
        kin = kinematics(self.props, position, rotation, check=False)
        self._kept_kinematics = (position.copy(), rotation.copy(), kin)
        return kin

    def strain_energy(self, position: np.ndarray, rotation: np.ndarray) -> float:
        """Elastic energy (J) of a configuration."""
        kin = self._energy_kinematics(position, rotation)
        return float(np.sum(strain_energy(self.props, kin)))

    def kinetic_energy(self, position: np.ndarray, velocity: np.ndarray) -> float:
        """Kinetic energy (J) for node velocities (N, 6) (m/s, spatial rad/s)."""
        nodes = self.props.edge_nodes
        chord = position[nodes[:, 1]] - position[nodes[:, 0]]
        direction = chord / np.linalg.norm(chord, axis=1, keepdims=True)
        return float(np.sum(kinetic_energy(self.mass, direction,
                                           self.element_values(velocity))))

    def gravity_energy(self, position: np.ndarray, rotation: np.ndarray,
                       factors: LoadFactors) -> float:
        """Gravity's potential (J) relative to the rest state."""
        kin = self._energy_kinematics(position, rotation)
        return self.loads.gravity_energy(factors, position - self.rest, kin)


class Evaluation:
    """The model at one state: ``residual`` (N, 6) (N, N m), ``scale`` (N: the largest
    weighted norm over the free DOFs of the element, applied and inertial forces),
    ``element_residual`` (E, 12) the elastic and gravity element forces, ``nodal_load``
    (N, 6) the world and follower loads, and the tangent blocks on demand (``blocks``).

    Elements are evaluated ``CHUNK_EDGES`` at a time, so that their temporaries stay in
    the cache (measured 1.45 times faster on cgal_dino's tangent than all at once).
    """

    def __init__(self, model: NonlinearModel, position, rotation, factors: LoadFactors,
                 velocity, acceleration) -> None:
        self.model, self.position, self.rotation, self.factors = (model, position, rotation,
                                                                  factors)
        self.velocity, self.acceleration = velocity, acceleration
        loads, scatter, damping = model.loads, model.scatter, model.damping
        edge_count = model.props.edge_count
        self.element_residual = np.empty((edge_count, 12))
        inertial = np.empty((edge_count, 12)) if velocity is not None else None
        if velocity is not None:
            self._velocity = model.element_values(velocity)
            self._rate = model.element_values(acceleration) + damping.mass * self._velocity
        self._chunks = []
        for edges, props, mass in model.chunks:
            kin = kinematics(props, position, rotation)
            var = variations(kin) if velocity is not None and damping.stiffness else None
            stress = elastic_stress(props, kin, None)
            if loads.has_gravity:
                stress = add_stress(stress, loads.gravity_stress(factors, kin, None,
                                                                 edges=edges))
            self.element_residual[edges] = element_residual(kin, stress, None)[0]
            if velocity is not None:
                inertial[edges] = inertial_force(mass, kin.frame[:, :, 0], kin.length,
                                                 self._velocity[edges], self._rate[edges])
                if var is not None:
                    inertial[edges] += damping.stiffness * _stiffness_damping(
                        props, var, self._velocity[edges])
            self._chunks.append((edges, props, mass, kin, var))
        applied, _ = loads.nodal(factors, rotation, tangent=False)
        self.nodal_load = applied
        parts = [scatter.gather(self.element_residual)]
        if loads.has_gravity:
            applied = applied - scatter.gather(loads.gravity_end_forces(factors))
        parts.append(-applied)
        if inertial is not None:
            parts.append(scatter.gather(inertial))
        self.residual = np.sum(parts, axis=0)
        free = model.free_index
        self.scale = max(float(np.linalg.norm(part.reshape(-1)[free] * model.weights))
                         for part in parts)

    @cached_property
    def blocks(self) -> dict[str, np.ndarray | None]:
        """The residual's derivative, as blocks: "config" (E, 12, 12) along spatial
        increments of the configuration, "velocity" and "mass" (E, 12, 12) along v and
        vdot (dynamics; else None), "follower" (n_f, 6, 6) at ``loads.follower_nodes``."""
        model, loads = self.model, self.model.loads
        edge_count = model.props.edge_count
        dynamic = self.velocity is not None
        config = np.empty((edge_count, 12, 12))
        by_velocity = np.empty((edge_count, 12, 12)) if dynamic else None
        mass_blocks = np.empty((edge_count, 12, 12)) if dynamic else None
        damping = model.damping
        for edges, props, mass, kin, var in self._chunks:
            var = var if var is not None else variations(kin)
            stress = elastic_stress(props, kin, var)
            if loads.has_gravity:
                stress = add_stress(stress, loads.gravity_stress(self.factors, kin, var,
                                                                 edges=edges))
            config[edges] = element_residual(kin, stress, var)[1]
            if dynamic:
                _, velocity, position, mass_blocks[edges] = inertial_jacobians(
                    mass, kin.frame[:, :, 0], kin.length, self._velocity[edges],
                    self._rate[edges] - damping.mass * self._velocity[edges],
                    mass_damping=damping.mass)
                if damping.stiffness:
                    b, local = _local_rates(props, var)
                    velocity += damping.stiffness * (np.swapaxes(b, 1, 2) @ local @ b)
                config[edges] += position
                by_velocity[edges] = velocity
        _, follower = loads.nodal(self.factors, self.rotation, tangent=True)
        return {"config": config, "velocity": by_velocity, "mass": mass_blocks,
                "follower": follower}

    def free_residual(self) -> np.ndarray:
        """(n_free,) the residual at the free DOFs."""
        return self.residual.reshape(-1)[self.model.free_index]


def _local_rates(props: ElementProperties, var) -> tuple[np.ndarray, np.ndarray]:
    """B (e, 7, 12): the local deformations' variation maps, and K_local (e, 7, 7)."""
    b = np.concatenate([var.length[:, None, :], var.theta.reshape(-1, 6, 12)], axis=1)
    local = np.zeros((props.edge_count, 7, 7))
    local[:, 0, 0] = props.axial
    local[:, 1:, 1:] = props.bending
    return b, local


def _stiffness_damping(props: ElementProperties, var, element_velocity) -> np.ndarray:
    """(e, 12) B^T K_local B v (before the factor b): the elastic force of the rates of
    the local deformations."""
    b, local = _local_rates(props, var)
    rates = (b @ element_velocity[:, :, None])[..., 0]
    return (np.swapaxes(b, 1, 2) @ (local @ rates[:, :, None]))[..., 0]


def rigid_motion_check(model: NonlinearModel) -> None:
    """Refuse a static solve where a connected part can move rigidly (its tangent is then
    singular), naming the part's first node and what is free."""
    from scipy import sparse
    from scipy.sparse import csgraph

    nodes = model.props.edge_nodes
    graph = sparse.coo_matrix((np.ones(len(nodes)), (nodes[:, 0], nodes[:, 1])),
                              shape=(model.node_count,) * 2)
    count, label = csgraph.connected_components(graph, directed=False)
    for component in range(count):
        members = np.flatnonzero(label == component)
        arm = model.rest[members] - model.rest[members].mean(axis=0)
        modes = np.zeros((members.size, 6, 6))  # node, DOF, rigid mode
        modes[:, :3, :3] = np.eye(3)
        modes[:, :3, 3:] = -skew(arm)  # rotation about e_j: u = e_j x arm
        modes[:, 3:, 3:] = np.eye(3)
        held = modes[model.fixed[members]]
        rank = np.linalg.matrix_rank(held) if held.size else 0
        if rank < 6:
            _, _, vt = np.linalg.svd(held if held.size else np.zeros((1, 6)))
            free_mode = vt[-1]
            what = ("translate" if np.linalg.norm(free_mode[:3]) > np.linalg.norm(free_mode[3:])
                    else "rotate")
            raise InputError(
                f"static solve: the part of node {int(members[0])} ({members.size} nodes) "
                f"is free to {what} (its constraints leave {6 - rank} rigid motion"
                f"{'s' if 6 - rank > 1 else ''} free), so it has no unique equilibrium; "
                "fix more of its DOFs or simulate it with the time stepper")
