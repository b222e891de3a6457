"""``modal_warping`` and its variants: modal amplitudes driven by the loads turned into the
node frames, positions by the closed-form warp (SPEC §2).

- ``modal_warping``: the modes of ``linear_modal`` driven by the loads rotated into the
  node frames, Phi^T R(q)^T F, with R the *end-of-step* frames: the modal force f of the
  step solves f = F(q_n+1(f)), q_n+1 = q^ + b f, by Newton iterations on the m x m system
  (Jacobian taken once per step), started from the previous step's force extrapolated
  from the last two; about 2 force evaluations per step. Positions x = x0 + R~(w) U q
  (the closed-form warp). With numba the step is one compiled call over node blocks
  (``rodsim.methods.warping.blocks``) whose last force evaluation also reconstructs the
  positions when the world loads act on every node (gravity); ``.kernels`` holds the
  numpy fallback.
- ``modal_warping_edges``: ``modal_warping`` with positions stitched edge by edge from
  rotated chords (``.reconstruct.EdgeStitcher``), which keeps rod lengths.
- ``modal_warping_explicit``: the straightforward method, forces rotated by the frames of
  the step's start. At dt = 1/30 and heavy loads its lag turns into a limit cycle.

Kernels. Graphs of fewer than ``vectorized.SMALL_NODES`` nodes (the paper's rods) and
machines without numba step in vectorized numpy (``.vectorized``): no compile, no numba
import, and for small graphs about as fast. The others use the compiled kernels, with a
moving support too (its coupled free motion and load maps, m x m, made in numpy and
handed to the compiled Newton). The choice depends on the inputs only (never on what
numba's cache holds), so a scene gives the same result on its first run and its second,
and ``kernels`` ("numpy" or "numba") is recorded in the trajectory.

Moving support (issue 19). The inertial loads on the rest shape are turned into the node
frames as every world load; the first-order rest of the loads on the deformed state is
taken into the coupled propagator of ``linear_modal`` (exact over a step): their change
with the displacement (centrifugal softening) and the geometric stiffness of the axial
forces they cause (``rodsim.scene.spin_stiffness``), less the first-order part the
turning already gives (``_turned_rest_stiffness``). The turned loads alone hold only part
of the geometric stiffness (the T' w' of a blade's -(T w')', not T w''): before,
+2.97 / +13.07% flapwise and +14.6 / +110.9% lagwise at 0.5 / 2 omega_1 on the Southwell
scene; now -0.00 / -0.03% and -0.01 / +0.00% (``pipelines/southwell.py``). Left
approximate: the loads' change with the displacement beyond first order (their turning,
their second-order terms), the Coriolis force, which stays in modal space at the rest
frames (its turning into the node frames, R_i^T omega against omega, is second order:
rotation times velocity; nil at first order on the Southwell scene, not measured on
fig. 3 / fig. 6), and what ``rodsim.scene.spin_stiffness`` leaves out (the prestress's
moments and shear, the uniform loads' prestress).

The compiled kernels read every load pattern at every node of every force evaluation, so
they get the inertial patterns' span (``Forcing.world_span``: 2 of 15 for the fish's base
rocking about one axis without gravity, 5 for the helix's sphere under gravity), and the
coupled free motion and load maps of the step (``blocks.blocked_step``'s ``coupled``).

Every step is exact for the load it holds, so the modal energy balance holds to rounding
as for ``linear_modal``. A per-component basis (hair) steps in ``.components``.
"""

from __future__ import annotations

import numpy as np

from rodsim.methods import compiled
from rodsim.methods.base import Model, State
from rodsim.methods.linear_modal import LinearModalStepper
from rodsim.methods.warping import vectorized
from rodsim.scene.supports import INERTIAL_PATTERN_COUNT


def force_guess(state: State) -> np.ndarray | None:
    """The force of the step extrapolated from the last two (from the last one first)."""
    if state.force is None or state.previous_force is None:
        return state.force
    return 2.0 * state.force - state.previous_force


def compiled_warping_step(stepper, state: State, *, modes, loads, torque: bool,
                          coefficients: np.ndarray, fixed: np.ndarray,
                          positions: np.ndarray | None, order: np.ndarray | None = None,
                          propagator=None, component_evaluations: np.ndarray | None = None,
                          rotations: np.ndarray | None = None, coupled: tuple | None = None):
    """One compiled modal-warping step (``blocks.blocked_step``) of ``stepper``, with its
    bookkeeping: caches the positions the step wrote and counts force evaluations, Jacobians
    and unconverged steps; ``rotations`` (with ``positions``) receive the nodes' rotation
    vectors from the same evaluation, cached too. ``torque``:
    ``layout.has_torque(loads)``, found once by the stepper. ``order`` (K,): where
    ``modes`` hold the modes in another order, the mode of the basis at each of their
    places, and ``propagator`` the stepper's in that order (``component_evaluations`` is
    then in that order too). ``coupled``: a moving support's free motion and load maps
    (``blocks.blocked_step``; a global basis only). Returns (q, q_dot, force) at the
    step's end, in the basis's order."""
    from rodsim.methods.warping.blocks import blocked_step

    solver = stepper.model.solver
    q, q_dot, guess = state.q, state.q_dot, force_guess(state)
    if order is not None:
        q, q_dot, fixed = q[order], q_dot[order], fixed[order]
        guess = None if guess is None else guess[order]
    result = blocked_step(
        propagator or stepper.propagator, q, q_dot, modes=modes, loads=loads,
        coefficients=coefficients, fixed=fixed, guess=guess,
        implicit=stepper.implicit, tolerance=solver.tolerance,
        iterations=solver.iterations, positions=positions, torque=torque,
        component_evaluations=component_evaluations, rotations=rotations, coupled=coupled)
    q1, v1, force = result.q, result.v, result.force
    if order is not None:
        q1, v1, force = (_unpermuted(values, order) for values in (q1, v1, force))
    stepper._cached = (q1, positions) if result.positions_written else (None, None)
    stepper._cached_rotations = ((q1, rotations) if result.positions_written
                                 and rotations is not None else (None, None))
    stepper.iteration_count += result.evaluations if stepper.implicit else 0
    stepper.jacobian_count += result.jacobians
    stepper.unconverged_steps += not result.converged
    return q1, v1, force


def _unpermuted(values: np.ndarray, order: np.ndarray) -> np.ndarray:
    """values[i] belongs at order[i]: the array in the basis's order."""
    out = np.empty_like(values)
    out[order] = values
    return out



def choose_kernels(node_count: int) -> str:
    """"numba" (the compiled blocked kernels) or "numpy" (``.vectorized``) for a graph of
    ``node_count`` nodes: numpy below ``vectorized.SMALL_NODES`` nodes and without numba
    installed. A moving support's coupled load maps step in either."""
    if node_count < vectorized.SMALL_NODES or not compiled.HAVE_NUMBA:
        return "numpy"
    return "numba"


class WarpingStepper(LinearModalStepper):
    """``modal_warping`` (``implicit=True``) and ``modal_warping_explicit``; ``kernels``
    "numpy" or "numba" overrides ``choose_kernels`` (a resumed run keeps its own)."""

    def __init__(self, model: Model, *, implicit: bool, stitched: bool = False,
                 kernels: str | None = None) -> None:
        super().__init__(model)
        self.implicit = implicit
        self.method = ("modal_warping" if implicit else "modal_warping_explicit") + (
            "_edges" if stitched else "")
        node_count = self.rest.shape[0]
        self.kernels = kernels or choose_kernels(node_count)
        if self.kernels == "numba" and not compiled.HAVE_NUMBA:
            raise ValueError("the numba kernels need numba (the 'fast' extra)")
        self.stitcher = None
        if stitched:
            from rodsim.methods.warping.reconstruct import EdgeStitcher

            if model.edge_nodes is None:
                raise ValueError("modal_warping_edges needs the model's edge_nodes")
            self.stitcher = EdgeStitcher(self.rest, model.edge_nodes,
                                         model.basis.fixed_dof[:, :3].all(axis=1))
        self.world_values = np.ascontiguousarray(self.forcing.world_values)
        m = self.eigenvalue.size
        self._identity = np.eye(m)
        self._blocks = self._force_blocks = self._block_loads = None
        self._cached = (None, None)  # (q, positions) of the last fused step
        self._cached_rotations = (None, None)  # (q, rotations) of it, when frames store them
        self._fuse_rotations = False  # the step makes the rotations too (``plan_output``)
        self._turns = None  # vectorized.NodeTurns at the last step's end (numpy kernels)
        self.jacobian_count = 0
        # Row views for the vectorized kernels: (3 n, m) and (6 n, m), the world loads'
        # patterns (P, 6 n), and the rows of every node (positions).
        world = self.world_phi.shape[0]
        self._world_rows = self.world_phi.reshape(6 * world, m)
        self._world_psi_rows = self.world_psi.reshape(3 * world, m)
        # The kernels' loads: the patterns' span (``Forcing.world_span``: with a support,
        # the inertial patterns its motion reaches, e.g. 2 of 15 for a rocking base;
        # each pattern is read at every node of every force evaluation).
        self._span = None if self.forcing.motion is None else self.forcing.world_span
        kernel_values = self.world_values if self._span is None else np.ascontiguousarray(
            np.tensordot(self._span, self.world_values, axes=1))
        self._load_rows = kernel_values.reshape(kernel_values.shape[0], 6 * world)
        self._fused = self.forcing.world_nodes.size == node_count and bool(
            np.array_equal(self.forcing.world_nodes, np.arange(node_count)))
        if self.spin_stiffness is not None:
            self.spin_stiffness = self.spin_stiffness + self._turned_rest_stiffness()
        if self.kernels == "numba":
            from rodsim.methods.warping.layout import block_loads, block_modes, has_torque

            # Blocked modes for the compiled kernels (rodsim.methods.warping.blocks); when
            # the world loads act on every node (gravity) one pass gives the force and the
            # positions. Mode data stay float64: float32 was measured ~8% faster on
            # blub_fish (the settled positions moved by 9e-8 m of 1.66 m), but a rigid
            # motion would then keep edge lengths to 1e-7 only, not to rounding
            # (tests/test_dynamics.py).
            self._blocks = block_modes(self.phi, self.rest, np.arange(node_count))
            nodes = self.forcing.world_nodes
            self._force_blocks = self._blocks if self._fused else block_modes(
                self.phi[nodes], self.rest[nodes], nodes)
            self._block_loads = block_loads(self._force_blocks, kernel_values)
            self._torque = has_torque(self._block_loads)

    def step(self, state: State) -> State:
        t_mid = state.time + 0.5 * self.dt
        world_c, node_c = self.forcing.coefficients(t_mid)
        if self._span is not None:
            world_c = self._span @ world_c  # the coefficients of the kernels' patterns
        fixed = node_c @ self.node_modal  # follower loads: constant in the node frames
        maps = self._maps(t_mid)
        if self.kernels == "numba":
            # The Newton matrix is renewed every step: carrying it across steps was measured
            # to cost more force evaluations than the Jacobian saves (fish, 8 modes, tolerance
            # 1e-8: with Broyden updates 3.0 evaluations per step against 2.02 and one
            # Jacobian, no faster; as a plain chord 6.1 against 2.9 at 1e-10).
            fused = self._fused and self.implicit
            positions = np.empty_like(self.rest) if fused else None
            rotations = np.empty_like(self.rest) if fused and self._fuse_rotations else None
            coupled = None if maps is None else (*self._free_motion(state, maps),
                                                 *self._load_maps(maps))
            q1, v1, force = compiled_warping_step(
                self, state, modes=self._force_blocks, loads=self._block_loads,
                torque=self._torque, coefficients=world_c, fixed=fixed, positions=positions,
                rotations=rotations, coupled=coupled)
        else:
            q1, v1, force = self._step_numpy(state, world_c, fixed, maps)
        work = state.work + float(force @ (q1 - state.q))
        if maps is not None:
            work += self.spin_work(state, q1)
        return State(time=state.time + self.dt, q=q1, q_dot=v1, work=work, force=force,
                     previous_force=state.force)

    def _turned_rest_stiffness(self) -> np.ndarray:
        """(12, m, m) J_k = d/dq Phi^T R(q)^T P_k at q = 0 for the support's Euler and
        centrifugal patterns P_k on the rest shape: the stiffness that turning them into
        the node frames already gives (for a blade, the T' w' of -(T w')'). The geometric
        stiffness of ``spin_stiffness`` is the whole -(T w')', so J_k is added back to it
        (the spin stiffness is K_G - S + J, the force -(K_G - S + J) q)."""
        from rodsim.scene.spin_stiffness import COUNT, FIRST

        m = self.eigenvalue.size
        turns = vectorized.NodeTurns(self._world_psi_rows, np.zeros(m))
        start = self.world_values.shape[0] - INERTIAL_PATTERN_COUNT + FIRST
        out = np.empty((COUNT, m, m))
        for k in range(COUNT):
            loads = self.world_values[start + k].reshape(-1, 2, 3)
            out[k] = vectorized.force(turns, self._world_rows, self.world_phi, self.world_psi,
                                      loads, True)[1]
        return out

    def _force(self, q, world_c, fixed, *, with_jacobian: bool):
        """(m,) modal force at amplitudes q and its Jacobian (or None), in numpy."""
        turns = vectorized.NodeTurns(self._world_psi_rows, q)
        loads = (world_c @ self._load_rows).reshape(-1, 2, 3)
        value, jacobian = vectorized.force(turns, self._world_rows, self.world_phi,
                                           self.world_psi, loads, with_jacobian)
        if self._fused:
            self._turns = turns  # the positions at q need them too
        return value + fixed, jacobian

    def _step_numpy(self, state: State, world_c, fixed, maps):
        """The step of ``blocks.blocked_step`` in numpy, for any load maps (also the
        coupled ones of a moving support)."""
        q_hat, v_hat = self._free_motion(state, maps)
        if maps is None:  # diagonal maps: (m,) vectors
            b0, b1 = self._b0, self._b1
        else:
            b0, b1 = self._load_maps(maps)
        at = None  # the amplitudes of the last force evaluation, when they are q1
        if not self.implicit:
            force = self._force(state.q, world_c, fixed, with_jacobian=False)[0]
        else:
            force, at = self._solve_force(q_hat, b0, world_c, fixed, state)
        if b0.ndim == 1:
            # q1 is the converged iterate's own array: its positions reuse that evaluation
            q1 = at if at is not None else q_hat + b0 * force
            return q1, v_hat + b1 * force, force
        return q_hat + b0 @ force, v_hat + b1 @ force, force

    def _solve_force(self, q_hat, b0, world_c, fixed, state):
        """Newton on r(f) = f - F(q^ + B0 f), the Jacobian taken once per step, started from
        the extrapolated force of the last steps. ``b0``: (m,) diagonal or (m, m). Returns
        the force and the amplitudes q^ + B0 f it converged at (None if it did not)."""
        solver = self.model.solver
        force = force_guess(state)
        if force is None:
            force = self._force(state.q, world_c, fixed, with_jacobian=False)[0]
        system = None
        diagonal = b0.ndim == 1
        for _ in range(solver.iterations):
            trial = q_hat + (b0 * force if diagonal else b0 @ force)
            value, jacobian = self._force(trial, world_c, fixed, with_jacobian=system is None)
            residual = force - value
            self.iteration_count += 1
            if (np.sqrt(residual @ residual)
                    <= solver.tolerance * (float(np.sqrt(value @ value)) + 1e-300)):
                return force, trial
            if system is None:
                system = self._identity - (jacobian * b0 if diagonal else jacobian @ b0)
            force = force - np.linalg.solve(system, residual)
        self.unconverged_steps += 1
        return force, None

    def positions(self, state: State) -> np.ndarray:
        return self.positions_and_velocities(state, with_velocity=False)[0]

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) R(w) U q': the local velocities turned into the world (paper eq. 10)."""
        return self.positions_and_velocities(state, with_velocity=True)[1]

    def plan_output(self, *, every: int, rotations: bool, energy: bool) -> None:
        """``simulate`` says what it stores: rotations every step are then made by the
        compiled step's last force evaluation, beside the positions (blub_fish: a frame's
        rotations cost 0.3-1 ms as Psi q, about nothing so)."""
        self._fuse_rotations = every == 1 and rotations

    def rotations(self, state: State) -> np.ndarray:
        """(N, 3) rotation vectors w = Psi q of the node frames, rad."""
        turns = self._turns
        if turns is not None and turns.q is state.q:
            return turns.w
        cached_q, cached = self._cached_rotations
        if cached_q is state.q:
            return cached
        return super().rotations(state)

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        cached_q, cached = self._cached
        velocity_q = state.q_dot if with_velocity else None
        if cached_q is state.q and not with_velocity:
            positions, velocities = cached, None  # made by the step's last evaluation
        elif self._blocks is not None:
            from rodsim.methods.warping.blocks import blocked_pass

            parts = blocked_pass(self._blocks, state.q, positions=True, velocity_q=velocity_q)
            positions, velocities = parts["positions"], parts.get("velocities")
        else:
            turns = self._turns
            if turns is None or turns.q is not state.q:
                turns = vectorized.NodeTurns(self._rotation_rows, state.q)
            positions, velocities = vectorized.positions(turns, self.rest,
                                                         self._translation_rows, velocity_q)
        if self.stitcher is not None:
            positions = self.stitcher.positions(self.translation, self.rotation, state.q,
                                                positions)
        return positions, velocities
