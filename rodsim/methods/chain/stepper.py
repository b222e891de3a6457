"""``modal_chain``: a geometrically exact reduced method for lines and trees of rods.

Why: modal warping solves a linear model in the nodes' frames, so its bending moments use
the undeformed lever arms; no mode count fixes that (about 5.5% of the length at the
paper rod's tip under 9.8 m/s^2). Here the kinematics are exact and only the strains are
small.

The model. The rod graph, cut into a forest at its clamped nodes (``fix: all``), is a
tree of rigid links, one per edge, hinged at the nodes (plus a virtual link of length 0 at
each branching node, the node's own frame, so that the branches share the parent's half
edge instead of each counting it). Each link carries the rotation vector theta_e of its
frame relative to its parent's (times the rest-state relative rotation; see
``rodsim.methods.chain.kernels``), so positions follow by forward kinematics along the tree:
lengths are exact and large rotations cost nothing in accuracy. Energies:

- elastic: 1/2 sum_e theta_e^T diag(G J, E I_y, E I_z) theta_e / lambda_e in the link's
  principal axes, lambda_e the rod length the joint stands for: the half edges beside it,
  plus the last half edge at a free end (quadratic in theta: the joint rotation vector is
  the same in both adjacent frames);
- kinetic: each link's exact rigid-body energy: its mass rho A l spread evenly
  (m/6 [[2, 1], [1, 2]] on its two nodes) plus the rotary inertia of its section about
  all three axes (twist rho I_p l; the bending part is the Rayleigh correction, tiny);
- loads: world node forces and moments (gravity as the link weights on their nodes, the
  consistent nodal load without its moments), follower loads turned by the frame of the
  link that carries the node; Rayleigh damping C = mass M(q) + stiffness K.

Reduction. theta = Theta q with, per tree, the lowest ``mode_count`` vibration modes of
the chain linearized at rest (K Theta = M0 Theta Lambda in joint space, M0 = J0^T M J0;
a degenerate pair cut by the count is kept whole; by default the modes file's count)
plus the static shapes K^-1 J0^T F of the scenario's load patterns (a Ritz basis,
re-diagonalized), so the linear static response of every load is in the basis. The
reduced stiffness stays the constant diagonal Lambda; the mass M(q) = J(q)^T M J(q), the
velocity terms and the loads are exact. Measured on the paper rod: 8 modes plus gravity's
shape settle as close to the elastica as every joint DOF (93) does, 5e-4 L.

Time stepping: generalized-alpha (Chung and Hulbert) on the reduced coordinates with the
spectral radius ``solver.spectral_radius`` (0.5 by default: the modes dt does not resolve
are damped out; 1 is the energy-conserving average-acceleration rule). Each step solves
for its acceleration by Newton iterations on the exact residual (``solver.tolerance``;
at most ``solver.iterations`` updates, ``iterations_per_step`` counts the residual
evaluations), from the acceleration extrapolated from the last two steps
(``State.previous_q_ddot``), shortened to turn no joint more than MAX_TURN. The matrix
holds the inertia, damping, gyroscopic, elastic and geometric terms and is renewed
while convergence is slow (an update shrinking the residual less than tenfold,
``REFRESH``); between renewals it is carried from step
to step (inverted, in ``State.solver_matrix``, so that a resumed run repeats the
uninterrupted one) and corrected by Broyden's secant updates; updates are shortened where
they would turn a joint far or fail to lower the residual; a step that still does not
converge is redone as two half steps (down to dt / 2^MAX_SPLIT; measured: needed only by
the joint-space and 16-mode variants under sudden tip loads, never by the default basis
on the paper cases). Under loads constant in time the steps are computed up to
``BLOCK_STEPS`` (within ``BLOCK_BYTES``) at a time in one compiled call, the same
arithmetic as one call per step (what costs is then the Newton iterations, not the Python
around them). The settled state solves the static equations exactly, so it does not
depend on dt. ``State.q``, ``q_dot`` and ``q_ddot`` hold the reduced coordinates, their
rates and the generalized-alpha acceleration, each (mode_count,).

Refused (``InputError``, with the fix): graphs with loops (closed chains of rods, or a
rod clamped at two places), parts with no clamped node, ``fix: position`` or
``fix: rotation`` constraints, moving supports and trees of more than
``MAX_TREE_EDGES`` edges: use ``modal_warping`` for those.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from rodsim.methods.base import State
from rodsim.methods.chain import layout
from rodsim.methods.chain.basis import chain_modes
from rodsim.methods.chain.kernels import ahead_ready, choose_kernels, kernel_modules
from rodsim.methods.chain.structure import METHOD, build_chain, refuse

REFRESH = 0.1  # renew the Newton matrix when an iteration shrinks the residual less than
# tenfold (a renewal costs ~20 residuals; paper rod, 10 s at dt = 1/30: 0.057 renewals and
# 3.64 residuals a step, 5% faster than 20-fold: 0.093 and 3.49)
MAX_TURN = 0.5  # rad: the largest joint turn of one Newton update
MAX_SPLIT = 4  # a step that does not converge is split in halves down to dt / 2^MAX_SPLIT
BLOCK_STEPS = 32  # steps computed ahead in one compiled call (constant loads)
BLOCK_BYTES = 16 * 2**20  # and no more than fit in this (states, matrices, positions)


# -- what a state looks like ------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ChainPose:
    """The chain at one state: node positions (N, 3) m, link frames (E, 3, 3) (columns),
    joint rotation vectors (E, 3) rad, and the kernels' joint data; node velocities (N, 3)
    m/s and the links' axis rates (E, 2, 3) 1/s when asked for."""

    position: np.ndarray
    frame: np.ndarray
    rotation: np.ndarray
    base: np.ndarray
    joint: np.ndarray
    coefficient: np.ndarray
    node_velocity: np.ndarray | None = None
    frame_velocity: np.ndarray | None = None


# -- the stepper ------------------------------------------------------------------------------
def generalized_alpha(spectral_radius: float) -> tuple[float, float, float, float]:
    """(alpha_m, alpha_f, beta, gamma) of Chung and Hulbert's method for rho_inf."""
    rho = float(spectral_radius)
    alpha_m = (2.0 * rho - 1.0) / (rho + 1.0)
    alpha_f = rho / (rho + 1.0)
    gamma = 0.5 - alpha_m + alpha_f
    return alpha_m, alpha_f, 0.25 * (1.0 - alpha_m + alpha_f) ** 2, gamma


class ChainStepper:
    """``modal_chain`` bound to one model (a ``methods.base.Model`` with its ``graph``).

    ``mode_count``: vibration modes per tree (default: the modal basis' count);
    ``joint_space=True`` keeps every joint DOF instead. ``static_shapes``: add the loads'
    static shapes to the basis.
    """

    method = METHOD

    def __init__(self, model, *, mode_count: int | None = None, joint_space: bool = False,
                 static_shapes: bool = True, kernels: str | None = None,
                 steps: int | None = None) -> None:
        graph = getattr(model, "graph", None)
        if graph is None:
            raise ValueError(f"{METHOD} needs the model's graph")
        forcing = model.forcing
        if forcing.motion is not None:
            raise refuse("moving supports are not supported; drop support: or use method "
                          "modal_warping")
        self.model = model
        self.dt = float(model.dt)
        self.chain = chain = build_chain(graph, model.basis.fixed_dof)
        # Gravity acts as the links' weights on their nodes: the consistent load's forces
        # without its (Hermite) end moments, which rigid links do not have.
        world_values = np.array(forcing.world_values, dtype=np.float64)
        load = forcing.gravity_load
        if np.any(forcing.gravity) and world_values.shape[0] and np.array_equal(
                world_values[0], load[forcing.world_nodes]):
            world_values[0, :, 3:] = 0.0
        gravity_load = load.copy()
        gravity_load[:, 3:] = 0.0
        self.forcing = replace(forcing, gravity_load=gravity_load)  # for the gravity energy
        self.world_values = world_values
        self.rest = chain.rest_position
        patterns = []
        for nodes, values in ((forcing.world_nodes, world_values),
                              (forcing.node_nodes, forcing.node_values)):
            for pattern in values:
                full = np.zeros((chain.node_count, 6))
                np.add.at(full, nodes, pattern)
                full[chain.clamped] = 0.0
                if np.any(full):
                    patterns.append(full)
        count = None if joint_space else (model.basis.mode_count if mode_count is None
                                          else mode_count)
        # The kernels: compiled, or their interpreted twins (the same arithmetic,
        # ``rodsim.methods.compiled``) while numba's cache lacks them (``kernels.py``).
        if kernels == "ahead" and not ahead_ready():
            kernels = None  # (a resumed run) every kind gives the same result bit for bit
        self.kernels = kernels or choose_kernels(
            chain, (3 * chain.edge_count if count is None else count) + len(patterns), steps)
        self._kinematics, self._mechanics, self._newton = kernel_modules(self.kernels)
        self.basis = chain_modes(chain, count,
                                 load_patterns=tuple(patterns) if static_shapes else (),
                                 kinematics=self._kinematics, mechanics=self._mechanics)
        self.mode_count = self.basis.mode_count
        self.alpha_m, self.alpha_f, self.beta, self.gamma = generalized_alpha(
            model.solver.spectral_radius)
        self.solver = model.solver
        self.damping = model.damping
        self._has_follower = forcing.node_values.shape[0] > 0
        self._load_key = self._load_value = None
        self._cache_key = self._cache_value = None
        # The block of steps computed ahead: (state before, state after, positions after,
        # residual evaluations, matrices built) per step; the next to hand out; the last
        # state; the steps simulate still plans (0: unknown) and the next unplanned size.
        self._block, self._block_index, self._block_last = None, 0, None
        self._planned, self._block_size = 0, 1
        # Node rotations and kinetic energy of every step, computed inside its compiled
        # call when every frame stores them (``plan_output``); else on demand.
        self._with_outputs = False
        self._outputs_key, self._outputs_value = None, None  # q -> (rotations, kinetic)
        self.block_steps = BLOCK_STEPS  # 1: step by step (the reference the tests compare with)
        self.unconverged_steps = 0
        self.iteration_count = 0
        self.refresh = REFRESH
        self.max_turn = MAX_TURN
        basis = self.basis
        self._structure = (chain.parent, chain.start, chain.end, chain.load_end, chain.length,
                           chain.relative, chain.rest_frame, basis.theta, chain.tree_edges,
                           basis.tree_modes, basis.eigenvalue, chain.edge_mass,
                           chain.section_inertia, chain.rest_position)
        self._work = layout.workspace(chain.node_count, chain.edge_count, self.mode_count)
        width = basis.theta.shape[2]
        # Stand-ins of the same types for an absent matrix and positions (one compiled step).
        self._no_matrix = np.zeros((chain.tree_count, width, width))
        self._no_position = np.zeros((chain.node_count, 3))
        self._no_acceleration = np.zeros(self.basis.mode_count)
        self._no_rotations, self._no_kinetic = np.zeros((1, chain.node_count, 3)), np.zeros(1)
        self._nodes = (np.ascontiguousarray(chain.clamped, dtype=np.bool_),
                       np.ascontiguousarray(chain.first_child, dtype=np.int64),
                       np.ascontiguousarray(chain.incoming, dtype=np.int64))
        self.matrix_count = 0
        values = {"alpha_m": self.alpha_m, "alpha_f": self.alpha_f, "beta": self.beta,
                  "gamma": self.gamma, "mass_damping": self.damping.mass,
                  "stiffness_damping": self.damping.stiffness,
                  "tolerance": self.solver.tolerance, "refresh": self.refresh,
                  "max_turn": self.max_turn}
        self.settings = np.array([values[name] for name in layout.SETTINGS])
        self._steady_loads = forcing.steady  # the loads are then computed once

    # -- loads ----------------------------------------------------------------------------------
    def loads(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(force (N, 3) N and moment (N, 3) N m in world axes, follower loads (N, 6) in
        the node frames) at time t."""
        if self._steady_loads and self._load_value is not None:
            return self._load_value
        world_c, node_c = self.forcing.coefficients(t)
        key = (tuple(world_c), tuple(node_c))
        if key == self._load_key:
            return self._load_value
        node_count = self.chain.node_count
        world = np.zeros((node_count, 6))
        if world_c.size:
            world[self.forcing.world_nodes] = np.tensordot(world_c, self.world_values, axes=1)
        follower = np.zeros((node_count, 6))
        if node_c.size:
            follower[self.forcing.node_nodes] = np.tensordot(node_c, self.forcing.node_values,
                                                             axes=1)
        value = (np.ascontiguousarray(world[:, :3]), np.ascontiguousarray(world[:, 3:]),
                 follower)
        self._load_key, self._load_value = key, value
        self._turning_loads = bool(self._has_follower or np.any(value[1]))
        return value

    def _world_loads(self, frame: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(force, moment) (N, 3) in world axes at time t, follower loads turned by
        ``frame`` (E, 3, 3)."""
        force, moment, follower = self.loads(t)
        force_out, moment_out = np.empty_like(force), np.empty_like(moment)
        self._mechanics.world_loads(self.chain.load_end, self.chain.rest_frame, frame, force,
                                    moment, follower, self._has_follower, force_out,
                                    moment_out)
        return force_out, moment_out

    # -- kinematics -----------------------------------------------------------------------------
    def pose(self, q: np.ndarray, rate: np.ndarray | None = None) -> ChainPose:
        """The chain at reduced coordinates ``q`` (M,), with point velocities for the
        coordinate rates ``rate`` (M,) when given."""
        chain, basis = self.chain, self.basis
        edges, nodes = chain.edge_count, chain.node_count
        out = (np.empty((nodes, 3)), np.empty((edges, 3, 3)), np.empty((edges, 3, 3)),
               np.empty((edges, 3, 3)), np.empty((edges, 3)), np.empty((edges, 5)))
        self._kinematics.pose(chain.parent, chain.start, chain.end, chain.length, chain.relative,
                     basis.theta, chain.tree_edges, basis.tree_modes,
                     np.ascontiguousarray(q, dtype=np.float64), chain.rest_position, *out)
        position, frame, base, joint, rotation, coefficient = out
        node_velocity = frame_velocity = None
        if rate is not None:
            node_velocity, frame_velocity = np.empty((nodes, 3)), np.empty((edges, 2, 3))
            rate = np.ascontiguousarray(rate, dtype=np.float64)
            self._kinematics.motion(chain.parent, chain.start, chain.end, chain.length, basis.theta,
                           chain.tree_edges, basis.tree_modes, frame, base, joint, rotation,
                           coefficient, rate, np.zeros_like(rate), node_velocity,
                           frame_velocity, np.empty((nodes, 3)), np.empty((edges, 2, 3)))
        return ChainPose(position=position, frame=frame, rotation=rotation, base=base,
                         joint=joint, coefficient=coefficient, node_velocity=node_velocity,
                         frame_velocity=frame_velocity)

    def _generalized(self, pose: ChainPose, node_load, frame_load, node_moment) -> np.ndarray:
        """(M,) J^T of point loads (see ``mechanics.generalized``)."""
        chain, basis = self.chain, self.basis
        out = np.empty(basis.mode_count)
        edges = chain.edge_count
        self._mechanics.generalized(
            chain.parent, chain.start, chain.end, chain.load_end, basis.theta,
            chain.tree_edges, basis.tree_modes, pose.position, pose.frame, pose.joint,
            np.ascontiguousarray(node_load), np.ascontiguousarray(frame_load),
            np.ascontiguousarray(node_moment), out, np.empty((edges, 3)), np.empty((edges, 3)))
        return out

    def _mass_matrix(self, pose: ChainPose) -> np.ndarray:
        """(T, m_max, m_max) J^T M J of each tree at ``pose``."""
        chain, basis = self.chain, self.basis
        width = basis.theta.shape[2]
        edges, nodes = chain.edge_count, chain.node_count
        axis, omega = np.zeros((edges, 3, width)), np.zeros((edges, 3, width))
        node_jacobian = np.zeros((nodes, 3, width))
        frame_jacobian = np.zeros((edges, 2, 3, width))
        self._mechanics.jacobian(chain.parent, chain.start, chain.end, chain.length, basis.theta,
                         chain.tree_edges, basis.tree_modes, pose.frame, pose.joint, axis,
                         omega, node_jacobian, frame_jacobian)
        mass = np.zeros((chain.tree_count, width, width))
        self._mechanics.mass_matrix(chain.start, chain.end, chain.edge_mass, chain.section_inertia,
                            chain.tree_edges, basis.tree_modes, node_jacobian, frame_jacobian,
                            mass)
        return mass

    def _apply_mass(self, node_value, frame_value) -> tuple[np.ndarray, np.ndarray]:
        chain = self.chain
        node_out, frame_out = np.empty_like(node_value), np.empty_like(frame_value)
        self._mechanics.consistent_mass(chain.start, chain.end, chain.edge_mass,
                                chain.section_inertia, np.ascontiguousarray(node_value),
                                np.ascontiguousarray(frame_value), node_out, frame_out)
        return node_out, frame_out

    def _per_tree(self, blocks: np.ndarray, vector: np.ndarray) -> np.ndarray:
        """Solve each tree's block of ``blocks`` (T, m, m) against ``vector`` (M,)."""
        out = np.empty_like(vector)
        starts = self.basis.tree_modes
        for tree in range(self.chain.tree_count):
            part = slice(starts[tree], starts[tree + 1])
            size = part.stop - part.start
            out[part] = np.linalg.solve(blocks[tree, :size, :size], vector[part])
        return out

    # -- set-up ---------------------------------------------------------------------------------
    def initial_state(self, velocity: np.ndarray) -> State:
        """State at t = 0 at the rest shape: DOF velocities (N, 6) (m/s, rad/s) projected
        on the reduced coordinates (least squares in the kinetic energy's norm; a link's
        axes turn with the mean angular velocity of its nodes), and the acceleration the
        equations of motion give."""
        chain, basis = self.chain, self.basis
        q = np.zeros(basis.mode_count)
        rate = np.zeros(basis.mode_count)
        pose = self.pose(q)
        mass = self._mass_matrix(pose)
        if np.any(velocity[~chain.clamped]):
            spin = 0.5 * (velocity[chain.start, 3:] + velocity[chain.end, 3:])
            frame_target = np.cross(spin[:, None, :], np.swapaxes(pose.frame[:, :, 1:], 1, 2))
            node_target = np.array(velocity[:, :3], dtype=np.float64)
            node_target[chain.clamped] = 0.0
            node_m, frame_m = self._apply_mass(node_target, frame_target)
            projected = self._generalized(pose, node_m, frame_m, np.zeros_like(node_m))
            rate = self._per_tree(mass, projected)
        moving = self.pose(q, rate)
        nodes, edges = chain.node_count, chain.edge_count
        node_acc, frame_acc = np.empty((nodes, 3)), np.empty((edges, 2, 3))
        self._kinematics.motion(chain.parent, chain.start, chain.end, chain.length, basis.theta,
                       chain.tree_edges, basis.tree_modes, moving.frame, moving.base,
                       moving.joint, moving.rotation, moving.coefficient, rate,
                       self.damping.mass * rate, np.empty((nodes, 3)), np.empty((edges, 2, 3)),
                       node_acc, frame_acc)
        node_m, frame_m = self._apply_mass(node_acc, frame_acc)
        force, moment = self._world_loads(pose.frame, 0.0)
        residual = self._generalized(pose, node_m - force, frame_m, -moment)
        residual += basis.eigenvalue * (q + self.damping.stiffness * rate)
        return State(time=0.0, q=q, q_dot=rate, q_ddot=-self._per_tree(mass, residual))

    # -- stepping -------------------------------------------------------------------------------
    def plan_steps(self, count: int) -> None:
        """``simulate`` says that ``count`` steps follow (each from the state the one before
        returned): no block computed ahead runs past them. Without a plan the blocks grow
        1, 2, 4, ... ``BLOCK_STEPS`` along a run."""
        self._planned = max(int(count), 1)

    def plan_output(self, *, every: int, rotations: bool, energy: bool) -> None:
        """``simulate`` says what it stores: every ``every``-th step, with rotations and/or
        energies. Stored every step, they are computed inside the steps' compiled call."""
        self._with_outputs = every == 1 and (rotations or energy)

    def step(self, state: State) -> State:
        """The state one step later. A step whose Newton iterations do not converge is
        done again as two half steps, and so on down to dt / 2^MAX_SPLIT. The Newton
        matrix (inverted) travels in ``State.solver_matrix``: the step is a function of the
        state alone, so a resumed run repeats it bit for bit.

        Under loads constant in time the steps are computed ``block_steps`` at a time in
        one compiled call (``newton.chain_steps``, the same arithmetic) and handed
        out while each state passed in is the one handed out before (or the block's
        start); any other state starts a new block from itself."""
        planned = self._planned
        self._planned = max(planned - 1, 0)
        block = self._block
        if block is not None:
            index = self._block_index
            if index < len(block) and state is block[index][0]:
                self._block_index = index + 1
                return self._serve(block[index])
            for index, entry in enumerate(block):
                if state is entry[0]:
                    self._block_index = index + 1
                    return self._serve(entry)
            if state is not self._block_last:
                self._block_size = 1  # not a continuation: start small again
        self._block = None
        if self._steady_loads and self.block_steps > 1:
            return self._start_block(state, planned)
        return self._single_step(state)

    def _single_step(self, state: State) -> State:
        position0 = self._cache_value if state.q is self._cache_key else None
        q1, v1, a1, position, work, converged, inverse = self._advance(
            state.q, state.q_dot, state.q_ddot, state.solver_matrix, position0, state.time,
            self.dt, 0, state.previous_q_ddot)
        self.unconverged_steps += not converged
        self._cache_key, self._cache_value = q1, position
        return State(time=state.time + self.dt, q=q1, q_dot=v1, q_ddot=a1,
                     work=state.work + work, solver_matrix=inverse,
                     previous_q_ddot=state.q_ddot)

    def _serve(self, entry) -> State:
        """Hand out a step of the block: its statistics count now, as one step's would."""
        _, after, position, used, renewed, outputs = entry
        self.iteration_count += used
        self.matrix_count += renewed
        self._cache_key, self._cache_value = after.q, position
        if outputs is not None:
            self._outputs_key, self._outputs_value = after.q, outputs
        return after

    def _output_arrays(self, size: int):
        """(with_outputs, rotations (size, N, 3), kinetic (size,)) for ``chain_steps``."""
        if not self._with_outputs:
            return False, self._no_rotations, self._no_kinetic
        return True, np.empty((size, self.chain.node_count, 3)), np.empty(size)

    def _start_block(self, state: State, planned: int) -> State:
        """Compute the steps from ``state`` ahead, up to the first that does not converge
        (dropped: asked for, it starts a block of its own, whose first step that is), and
        hand out the first. A first step that does not converge is redone as two half
        steps, as ``_advance`` does."""
        modes, width = self.basis.mode_count, self._no_matrix.shape[1]
        trees, nodes = self.chain.tree_count, self.chain.node_count
        most = max(1, min(self.block_steps, BLOCK_BYTES // (
            8 * (3 * modes + trees * width * width + 3 * nodes + 4))))
        size = min(planned, most) if planned > 0 else min(self._block_size, most)
        self._block_size = min(2 * self._block_size, most)
        force, moment, follower = self.loads(state.time + (1.0 - self.alpha_f) * self.dt)
        states = np.empty((size, 3, modes))
        inverses = np.empty((size, trees, width, width))
        positions = np.empty((size, nodes, 3))
        works = np.empty(size)
        used = np.empty(size, dtype=np.int64)
        renewed = np.empty(size, dtype=np.int64)
        converged = np.empty(size, dtype=np.bool_)
        held = np.empty(size, dtype=np.bool_)
        with_outputs, rotations, kinetic = self._output_arrays(size)
        inverse = state.solver_matrix
        position0 = self._cache_value if state.q is self._cache_key else None
        count = self._newton.chain_steps(
            self._structure, state.q, state.q_dot, state.q_ddot, self.dt, self.settings,
            self.solver.iterations, force, moment, follower, self._has_follower,
            self._turning_loads, state.time == 0.0,
            self._no_matrix if inverse is None else inverse, inverse is not None,
            self._no_position if position0 is None else position0, position0 is not None,
            self._work, size, states, inverses, positions, works, used, renewed, converged,
            held, self._no_acceleration if state.previous_q_ddot is None
            else state.previous_q_ddot, state.previous_q_ddot is not None, self._nodes,
            with_outputs, rotations, kinetic)
        if not converged[0]:
            self.iteration_count += int(used[0])
            self.matrix_count += int(renewed[0])
            q1, v1, a1, position, work, ok = self._split(
                state.q, state.q_dot, state.q_ddot, state.time, self.dt, 0)
            self.unconverged_steps += not ok
            self._cache_key, self._cache_value = q1, position
            return State(time=state.time + self.dt, q=q1, q_dot=v1, q_ddot=a1,
                         work=state.work + work, solver_matrix=None,
                         previous_q_ddot=state.q_ddot)
        count -= not converged[count - 1]
        entries = []
        current = state
        # Python scalars and row views at once (the same values and memory; indexing
        # numpy arrays one step at a time costs more than the step's Python).
        works, used, renewed, held = (works.tolist(), used.tolist(), renewed.tolist(),
                                      held.tolist())
        qs, vs, accelerations = list(states[:, 0]), list(states[:, 1]), list(states[:, 2])
        inverses, positions = list(inverses), list(positions)
        outputs = (list(zip(list(rotations), kinetic.tolist(), strict=False)) if with_outputs
                   else [None] * count)
        for i in range(count):
            after = State(time=current.time + self.dt, q=qs[i], q_dot=vs[i],
                          q_ddot=accelerations[i], work=current.work + works[i],
                          solver_matrix=inverses[i] if held[i] else None,
                          previous_q_ddot=current.q_ddot)
            entries.append((current, after, positions[i], used[i], renewed[i], outputs[i]))
            current = after
        self._block, self._block_index, self._block_last = entries, 1, current
        return self._serve(entries[0])

    def _advance(self, q, v, a, inverse, position0, time: float, dt: float, depth: int,
                 a_before: np.ndarray | None = None):
        """(q1, v1, a1, positions (N, 3), work J, converged, inverse Newton matrices) after
        ``dt`` from ``time``; ``inverse`` from the step before or None, ``position0`` the
        positions at q or None, ``a_before`` the acceleration a step before or None."""
        t_alpha = time + (1.0 - self.alpha_f) * dt
        force, moment, follower = self.loads(t_alpha)
        jump = time == 0.0 or depth > 0
        if not jump and not self._steady_loads:
            before = self.forcing.coefficients(t_alpha - dt)
            now = self.forcing.coefficients(t_alpha)
            jump = not (np.array_equal(before[0], now[0]) and np.array_equal(before[1], now[1]))
        modes, nodes = self.basis.mode_count, self.chain.node_count
        states, positions = np.empty((1, 3, modes)), np.empty((1, nodes, 3))
        inverses = np.empty((1, *self._no_matrix.shape))
        works = np.empty(1)
        counts = np.empty((2, 1), dtype=np.int64)
        flags = np.empty((2, 1), dtype=np.bool_)
        self._newton.chain_steps(
            self._structure, q, v, a, dt, self.settings, self.solver.iterations, force,
            moment, follower, self._has_follower, self._turning_loads, jump,
            self._no_matrix if inverse is None else inverse, inverse is not None,
            self._no_position if position0 is None else position0, position0 is not None,
            self._work, 1, states, inverses, positions, works, counts[0], counts[1],
            flags[0], flags[1], self._no_acceleration if a_before is None else a_before,
            a_before is not None, self._nodes, False, self._no_rotations, self._no_kinetic)
        out, inverse_out, position = states[0], inverses[0], positions[0]
        used, renewed = int(counts[0, 0]), int(counts[1, 0])
        converged, work = bool(flags[0, 0]), float(works[0])
        self.iteration_count += used
        self.matrix_count += renewed
        if not renewed and inverse is None:
            inverse_out = None
        q1, v1, a1 = out
        if converged or depth >= MAX_SPLIT:
            return q1, v1, a1, position, float(work), bool(converged), inverse_out
        return (*self._split(q, v, a, time, dt, depth), None)

    def _split(self, q, v, a, time: float, dt: float, depth: int):
        """(q1, v1, a1, positions, work, converged) of the step done as two half steps;
        they renew their matrices (jump), and so does the next step."""
        half = 0.5 * dt
        q1, v1, a1, _, first, ok, _ = self._advance(q, v, a, None, None, time, half, depth + 1)
        q1, v1, a1, position, second, ok2, _ = self._advance(q1, v1, a1, None, None,
                                                             time + half, half, depth + 1)
        return q1, v1, a1, position, first + second, ok and ok2

    # -- what a state looks like ----------------------------------------------------------------
    def positions(self, state: State) -> np.ndarray:
        """(N, 3) node positions, m."""
        if state.q is self._cache_key:
            return self._cache_value
        for _, after, position, *_ in self._block or ():
            if state.q is after.q:
                return position
        return self.pose(state.q).position

    def rotations(self, state: State) -> np.ndarray:
        """(N, 3) rotation vectors of the node frames, rad (``kinematics.node_rotations``)."""
        return self._frame_outputs(state, with_rotation=True)[0]

    def _frame_outputs(self, state: State, *, with_rotation: bool):
        """(node rotations (N, 3) or None, kinetic energy J) at ``state``: those its step
        computed, or one compiled call."""
        if state.q is self._outputs_key:
            return self._outputs_value
        rotation = np.empty((self.chain.node_count, 3)) if with_rotation else None
        kinetic = self._newton.frame_outputs(
            self._structure, self._nodes, np.ascontiguousarray(state.q, dtype=np.float64),
            np.ascontiguousarray(state.q_dot, dtype=np.float64), self._work,
            self._no_rotations[0] if rotation is None else rotation, with_rotation)
        if with_rotation:
            self._outputs_key, self._outputs_value = state.q, (rotation, kinetic)
        return rotation, kinetic

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) node velocities, m/s."""
        return self.pose(state.q, state.q_dot).node_velocity

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        if not with_velocity:
            return self.positions(state), None
        pose = self.pose(state.q, state.q_dot)
        return pose.position, pose.node_velocity

    def kinetic_energy(self, state: State) -> float:
        """1/2 q'^T M(q) q' (J): the links' motion and their sections' rotation."""
        return float(self._frame_outputs(state, with_rotation=False)[1])

    def strain_energy(self, state: State) -> float:
        """1/2 q^T Lambda q (J), the joints' elastic energy."""
        return 0.5 * float(self.basis.eigenvalue @ (state.q * state.q))

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        """The divergence check's energy scale: that of the model's modal basis."""
        from rodsim.methods.base import modal_energy_scale, modal_slices

        basis = self.model.basis
        return modal_energy_scale(modal_slices(basis)[0], self.model.forcing, basis.eigenvalue,
                             duration)
