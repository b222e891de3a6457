"""Moving supports: the constrained nodes ride a rigid body with a prescribed motion.

The rod is simulated in the body's frame, where the constrained nodes stay put, with the
inertial forces of that frame. A body point x_b is at x_w = Q(t) (x_b - p) + p + d(t) in
the world (p: the pivot, Q: the body's rotation, d: its displacement). In body axes a
particle at x_b with velocity v_b feels, per unit mass,

    Q^T (g - d'') - alpha_b x (x_b - p) + (|omega_b|^2 I - omega_b omega_b^T)(x_b - p)
    - 2 omega_b x v_b

(gravity with the translational, Euler, centrifugal and Coriolis terms; omega_b = Q^T
omega, alpha_b = Q^T alpha). The first three are linear in x_b with time-dependent
coefficients, so their consistent nodal loads are 15 fixed patterns M a_k evaluated once on
the rest positions (3 uniform, 3 Euler, 9 centrifugal) times 15 scalars per step. Those
patterns use rest positions; their first-order change with the displacement (the
centrifugal softening) and the geometric stiffness of the prestress they cause (the
centrifugal stiffening) are added by the methods from ``rodsim.scene.spin_stiffness``.
Initial velocities are world velocities; ``support_frame_velocity`` takes them into the
support's frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from rodsim.config.motion import SupportConfig
from rodsim.rotations import compose, exp_map, left_jacobian, skew
from rodsim.scene.loads import DOF_PER_NODE, Profile

INERTIAL_PATTERN_COUNT = 15


@dataclass(frozen=True)
class MotionState:
    """The support body at one time; all vectors in world axes, SI units.

    Attributes:
        rotation: (3, 3) Q; rotation_vector: (3,) its rotation vector (rad).
        pivot: (3,) p, m.  offset: (3,) d, m.  velocity, acceleration: d', d'' (m/s, m/s^2).
        angular_velocity, angular_acceleration: omega (rad/s), alpha (rad/s^2).
    """

    rotation: np.ndarray
    rotation_vector: np.ndarray
    pivot: np.ndarray
    offset: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    angular_velocity: np.ndarray
    angular_acceleration: np.ndarray

    def to_world(self, body_position: np.ndarray) -> np.ndarray:
        """(n, 3) world positions of body-frame positions (n, 3): Q (x - p) + p + d, as
        Q x plus one shift (blub_fish: 0.2 ms a frame against 0.77 ms)."""
        world = body_position @ self.rotation.T
        world += self.pivot + self.offset - self.rotation @ self.pivot
        return world

    def velocity_to_world(self, body_position: np.ndarray, body_velocity: np.ndarray):
        """(n, 3) world velocities of points at body positions moving at body velocities."""
        arm = (body_position - self.pivot) @ self.rotation.T
        return (np.cross(self.angular_velocity, arm) + self.velocity
                + body_velocity @ self.rotation.T)

    def body_coefficients(self, gravity: np.ndarray) -> np.ndarray:
        """(15,) the scalars that multiply the inertial patterns (see ``inertial_patterns``)."""
        transpose = self.rotation.T
        omega = transpose @ self.angular_velocity
        alpha = transpose @ self.angular_acceleration
        centrifugal = (omega @ omega) * np.eye(3) - np.outer(omega, omega)
        return np.concatenate([transpose @ (gravity - self.acceleration), alpha,
                               centrifugal.ravel()])

    def body_angular_velocity(self) -> np.ndarray:
        return self.rotation.T @ self.angular_velocity


def _remembered(state):
    """``state(self, t)`` remembering its last few times: a step asks for the same time
    three or four times (the loads, the spin, the frame), 30-90 us each."""

    @functools.wraps(state)
    def remembered(self, t: float) -> MotionState:
        memo = self._recent_states
        found = memo.get(t)
        if found is None:
            if len(memo) >= 4:
                memo.clear()
            found = memo[t] = state(self, t)
        return found

    return remembered


@dataclass(frozen=True)
class AxisMotion:
    """Rotation at ``rate`` * s_r(t) about ``axis`` through ``pivot``, plus a translation at
    ``velocity`` * s_t(t) (either may be absent: rate 0 or velocity 0)."""

    axis: np.ndarray
    rate: float
    pivot: np.ndarray
    rate_profile: Profile
    velocity: np.ndarray
    velocity_profile: Profile
    _recent_states: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def coefficient_span(self, gravity: np.ndarray) -> np.ndarray:
        """(r, 15) orthonormal rows spanning ``MotionState.body_coefficients`` at every
        time under ``gravity`` (3,) (any profile): Q turns about the fixed axis n, so the
        body-frame omega and alpha stay along n and the centrifugal matrix along I - n n^T,
        and the uniform part Q^T (g s(t) - d'') keeps to the plane and axis the turns of
        g and the velocity's direction reach. A fish rocking about one axis with neither
        gravity nor translation needs 2 patterns, not 15."""
        directions = [v for v in (np.asarray(gravity, dtype=np.float64), self.velocity)
                      if np.any(v)]
        spins = self.rate != 0.0
        if spins and any(np.linalg.norm(np.cross(v, self.axis)) > 1e-14 * np.linalg.norm(v)
                         for v in directions):
            directions = list(np.eye(3))  # turned about n, they reach every direction
        rows = [np.concatenate([v, np.zeros(12)]) for v in directions]
        if spins:
            rows.append(np.concatenate([np.zeros(3), self.axis, np.zeros(9)]))
            centrifugal = np.eye(3) - np.outer(self.axis, self.axis)
            rows.append(np.concatenate([np.zeros(6), centrifugal.ravel()]))
        return _orthonormal_rows(rows, INERTIAL_PATTERN_COUNT)

    @functools.cached_property
    def _cross(self) -> tuple[np.ndarray, np.ndarray]:
        """([n]x, [n]x^2) of the axis: Q = I + sin t [n]x + (1 - cos t) [n]x^2."""
        cross = skew(self.axis)
        return cross, cross @ cross

    @_remembered
    def state(self, t: float) -> MotionState:
        angle = self.rate * self.rate_profile.integral(t)
        rotation_vector = angle * self.axis
        cross, square = self._cross
        return MotionState(
            rotation=np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * square,
            rotation_vector=rotation_vector,
            pivot=self.pivot,
            offset=self.velocity * self.velocity_profile.integral(t),
            velocity=self.velocity * self.velocity_profile.value(t),
            acceleration=self.velocity * self.velocity_profile.rate(t),
            angular_velocity=self.rate * self.rate_profile.value(t) * self.axis,
            angular_acceleration=self.rate * self.rate_profile.rate(t) * self.axis,
        )


class KeyframeMotion:
    """C2 cubic splines through keyframed displacements and rotation vectors (about the
    world origin), with zero velocity at the first and last keyframe and held after it:
    at rest there, with zero acceleration (the spline's end acceleration is the left
    limit at the last keyframe only; kept after it, it loaded a held rod, 4e-5 L off
    the rest pose for the stiff paper rod, tests/test_support_rigid.py)."""

    def __init__(self, times: np.ndarray, positions: np.ndarray, rotations: np.ndarray):
        from scipy.interpolate import CubicSpline

        self.end = float(times[-1])
        self._recent_states: dict = {}
        self.position = CubicSpline(times, positions, axis=0, bc_type="clamped")
        self.rotation = CubicSpline(times, rotations, axis=0, bc_type="clamped")

    def coefficient_span(self, gravity: np.ndarray) -> np.ndarray:
        """(15, 15): keyframed turns reach every direction, so every pattern is needed."""
        return np.eye(INERTIAL_PATTERN_COUNT)

    def _omega(self, t: float) -> np.ndarray:
        # Q = exp([theta]): Q' Q^T = [J_l(theta) theta']x, the world angular velocity.
        return left_jacobian(self.rotation(t)) @ self.rotation(t, 1)

    @_remembered
    def state(self, t: float) -> MotionState:
        held = t > self.end
        t = min(max(t, 0.0), self.end)
        theta = self.rotation(t)
        h = 1e-6 * max(self.end, 1.0)  # alpha by central difference: O(h^2) ~ 1e-12 relative
        alpha = (self._omega(min(t + h, self.end)) - self._omega(max(t - h, 0.0))) / (
            min(t + h, self.end) - max(t - h, 0.0))
        acceleration = self.position(t, 2)
        if held:
            alpha, acceleration = np.zeros(3), np.zeros(3)
        return MotionState(
            rotation=exp_map(theta), rotation_vector=np.asarray(theta), pivot=np.zeros(3),
            offset=self.position(t), velocity=self.position(t, 1),
            acceleration=acceleration, angular_velocity=self._omega(t),
            angular_acceleration=alpha,
        )


def _orthonormal_rows(rows: list[np.ndarray], width: int) -> np.ndarray:
    """(r, width) orthonormal rows spanning ``rows`` (r = their rank; (0, width) if none)."""
    if not rows:
        return np.zeros((0, width))
    _, values, vt = np.linalg.svd(np.array(rows), full_matrices=False)
    return vt[values > 1e-12 * values[0]]


def support_motion(config: SupportConfig) -> AxisMotion | KeyframeMotion:
    """The motion of a ``support:`` section."""
    if config.keyframes:
        frames = config.keyframes
        return KeyframeMotion(np.array([f.time for f in frames]),
                              np.array([f.position for f in frames], dtype=np.float64),
                              np.array([f.rotation for f in frames], dtype=np.float64))
    rotation, translation = config.rotation, config.translation
    return AxisMotion(
        axis=np.asarray(rotation.axis if rotation else (0.0, 0.0, 1.0), dtype=np.float64),
        rate=rotation.rate if rotation else 0.0,
        pivot=np.asarray(rotation.center if rotation else (0.0, 0.0, 0.0), dtype=np.float64),
        rate_profile=Profile(rotation.profile) if rotation else Profile(),
        velocity=np.asarray(translation.velocity if translation else (0.0, 0.0, 0.0),
                            dtype=np.float64),
        velocity_profile=Profile(translation.profile) if translation else Profile(),
    )


def support_body(config):
    """The ``storage.support_record.SupportBody`` of a ``support.body`` section (None if
    absent); a mesh file is read here and its unused vertices dropped."""
    from rodsim.storage.support_record import SupportBody

    if config is None:
        return None
    if config.kind != "mesh":
        return SupportBody(kind=config.kind, radius=float(config.radius),
                           center=tuple(config.center), size=tuple(config.size))
    from rodsim.geometry.mesh_import import read_mesh

    mesh = read_mesh(config.mesh)
    used = np.unique(mesh.triangle)
    renumber = np.full(mesh.vertex_count, -1, dtype=np.int64)
    renumber[used] = np.arange(used.size)
    return SupportBody(kind="mesh", vertices=np.asarray(mesh.position[used], dtype=np.float64),
                       triangles=renumber[mesh.triangle])


def stored_support(config: SupportConfig | None, motion):
    """What a trajectory stores of a support: (the ``TrajectoryWriter``'s ``support``
    argument: its body, or True without one, or False without a support; time -> the
    support's pose at that time, ``support_record.pose_of``, or None)."""
    if config is None:
        return False, lambda time: None
    from rodsim.storage.support_record import pose_of

    body = support_body(config.body)
    return (True if body is None else body), lambda time: pose_of(motion.state(time))


def inertial_patterns(mass, rest_position: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """(15, node_count, 6) consistent nodal loads M a_k of the body-frame field basis.

    k = 0..2: uniform acceleration e_k; 3..5: Euler field -(e_k x (x - p)) with rotation
    rate -e_k; 6..14: centrifugal field e_j (x - p)_l for k = 6 + 3 j + l. Their
    coefficients are ``MotionState.body_coefficients``.
    """
    node_count = rest_position.shape[0]
    arm = rest_position - pivot
    fields = np.zeros((INERTIAL_PATTERN_COUNT, node_count, DOF_PER_NODE))
    for k in range(3):
        axis = np.eye(3)[k]
        fields[k, :, k] = 1.0
        fields[3 + k, :, :3] = -np.cross(axis, arm)
        fields[3 + k, :, 3 + k] = -1.0
        for j in range(3):
            fields[6 + 3 * k + j, :, k] = arm[:, j]
    flat = fields.reshape(INERTIAL_PATTERN_COUNT, -1)
    return np.asarray((mass @ flat.T).T).reshape(fields.shape)


def coriolis_matrices(mass_modes: np.ndarray, basis_matrix: np.ndarray) -> np.ndarray:
    """(3, mode_count, mode_count) G_j = Phi^T M T_j Phi, T_j: translational v -> e_j x v,
    as (M Phi)^T (T_j Phi) from ``mass_modes`` = M Phi (6 N, m) (M is symmetric).

    The modal Coriolis force is -2 sum_j omega_b,j G_j q'. Applying e_j x to the nodal
    DOFs and then the consistent M is not exactly the consistent Coriolis operator (whose
    field would also turn the slopes), and the difference is not skew: it does work and,
    measured on the paper helix, pumps energy in. So G_j is made skew-symmetric, like the
    true operator: the Coriolis force then does no work.
    """
    node_count = basis_matrix.shape[0] // DOF_PER_NODE
    shapes = basis_matrix.T.reshape(-1, node_count, DOF_PER_NODE)  # (m, N, 6)
    result = np.empty((3, shapes.shape[0], shapes.shape[0]))
    for j in range(3):
        turned = np.zeros_like(shapes)
        turned[:, :, :3] = np.cross(np.eye(3)[j], shapes[:, :, :3])
        result[j] = mass_modes.T @ turned.reshape(shapes.shape[0], -1).T
    return 0.5 * (result - np.swapaxes(result, 1, 2))


def support_frame_velocity(forcing, rest_position: np.ndarray, velocity: np.ndarray
                           ) -> np.ndarray:
    """(N, 6) the initial DOF velocities of a run in the frame it computes in: ``velocity``
    (N, 6) is in world axes (``initial.velocity``: m/s, rad/s) for every method; a method
    that computes in a moving support's frame (``forcing.motion`` set) takes the velocity
    relative to the support at t = 0, Q^T (v - omega x Q (x0 - p) - d') and Q^T (w - omega)
    at the rest positions x0, so a rod given the support's rigid velocity starts at rest
    in its frame. Unchanged without a support."""
    if forcing.motion is None:
        return velocity
    state = forcing.motion.state(0.0)
    arm = (rest_position - state.pivot) @ state.rotation.T
    body = np.empty_like(velocity, dtype=np.float64)
    body[:, :3] = (velocity[:, :3] - np.cross(state.angular_velocity, arm)
                   - state.velocity) @ state.rotation
    body[:, 3:] = (velocity[:, 3:] - state.angular_velocity) @ state.rotation
    return body


def world_rotation_vectors(state: MotionState, body_rotation: np.ndarray) -> np.ndarray:
    """(n, 3) rotation vectors of Q exp([w_i]) for body-frame node rotation vectors (n, 3)."""
    return compose(state.rotation_vector, body_rotation)

