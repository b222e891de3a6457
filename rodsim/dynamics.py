"""Time stepping: a ``State``, one stepper per method bound to one model, and the run loop.

Methods (``METHODS``):

- ``linear_modal``: q'' + C_q q' + Lambda q = Phi^T F(t), each mode stepped by the exact
  propagator (``rodsim.integrators``) with the load held at its mid-step value;
  positions x = x0 + U q, rotations w = Psi q.
- ``modal_warping``: the same modes driven by the loads rotated into the node frames,
  Phi^T R(q)^T F (SPEC §2), with R the *end-of-step* frames: the modal force f of the step
  solves f = F(q_n+1(f)), q_n+1 = q^ + b f, by Newton iterations on the m x m system
  (Jacobian taken once per step), started from the previous step's force extrapolated
  from the last two; about 2 force evaluations per step. Positions x = x0 + R~(w) U q
  (the closed-form warp). With numba the step is one compiled call over node blocks
  (``rodsim.warp_blocks``) whose last force evaluation also reconstructs the positions
  when the world loads act on every node (gravity); ``rodsim.warp_kernels`` holds the
  numpy fallback.
- ``modal_warping_edges``: ``modal_warping`` with positions stitched edge by edge from
  rotated chords (``rodsim.reconstruct.EdgeStitcher``), which keeps rod lengths.
- ``modal_warping_explicit``: the straightforward method, forces rotated by the frames of
  the step's start. At dt = 1/30 and heavy loads its lag turns into a limit cycle.
- ``linear_full``: every free DOF, generalized-alpha (``solver.spectral_radius``).

Every modal step is exact for the load it holds, so the modal energy balance
kinetic + strain - work = start energy - dissipated holds to rounding for all of them
(``work`` sums f . (q_n+1 - q_n)); for linear_full ``work`` is the trapezoidal sum,
exact for Newmark (spectral radius 1) and approximate otherwise.

A moving support runs everything in the support body's frame; ``simulate`` turns what it
stores into world positions, rotations and velocities.
"""

from __future__ import annotations

import math
import time as clock
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rodsim.config.scenario import METHODS, DampingConfig, SolverConfig
from rodsim.errors import SimulationError
from rodsim.integrators import NewmarkIntegrator, coupled_propagator, modal_propagator
from rodsim.loads import DOF_PER_NODE, Forcing
from rodsim.modes import ModalBasis
from rodsim.reconstruct import EdgeStitcher, linear_positions, warped_positions
from rodsim.warp_blocks import block_loads, block_modes, blocked_pass, blocked_step, has_torque
from rodsim.warp_kernels import HAVE_NUMBA, rotated_force

__all__ = ["METHODS", "Checkpoint", "Model", "State", "make_stepper", "simulate"]


@dataclass(frozen=True)
class State:
    """The state of a run at ``time`` (s).

    ``q``, ``q_dot``: (mode_count,) modal amplitudes (sqrt(kg) m) and rates, or for
    ``linear_full`` (free_dof_count,) displacements (m, rad) and velocities. ``work`` (J):
    work of the loads since t = 0. ``force``: the generalized force of the last step (a
    warm start for the next) and ``previous_force`` the one before; ``q_ddot``: the
    generalized-alpha acceleration (``linear_full`` and ``modal_chain``) and
    ``previous_q_ddot`` the one a step before (``modal_chain``'s predictor);
    ``solver_matrix``: an iteration matrix carried to the next step (``modal_chain``: each
    tree's inverse Newton matrix, (T, m, m)), so that a resumed run repeats the
    uninterrupted one.
    """

    time: float
    q: np.ndarray
    q_dot: np.ndarray
    work: float = 0.0
    force: np.ndarray | None = None
    q_ddot: np.ndarray | None = None
    previous_force: np.ndarray | None = None
    solver_matrix: np.ndarray | None = None
    previous_q_ddot: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Model:
    """What a stepper is bound to: the structure, its modes, its loads, damping and dt.

    ``rest_position`` (N, 3) m; ``mass``, ``stiffness`` (6N, 6N) sparse, node-major;
    ``edge_nodes`` (E, 2), needed by ``modal_warping_edges`` only; ``graph`` (the
    ``RodGraph``), needed by ``modal_chain`` only.
    """

    rest_position: np.ndarray
    mass: object
    stiffness: object
    basis: ModalBasis
    forcing: Forcing
    damping: DampingConfig
    dt: float
    solver: SolverConfig = SolverConfig()
    edge_nodes: np.ndarray | None = None
    graph: object = None


def _modal_slices(basis: ModalBasis):
    """Per-node views of the modes, mode index last: Phi (N, 6, m), U and Psi (N, 3, m)."""
    phi = np.ascontiguousarray(np.moveaxis(basis.shape, 0, -1))
    return phi, np.ascontiguousarray(phi[:, :3]), np.ascontiguousarray(phi[:, 3:])


def _load_bound(phi: np.ndarray, forcing: Forcing, duration: float) -> np.ndarray:
    """(m,) an upper bound of |f_k| over the run, whatever the node rotations."""
    bound = np.zeros(phi.shape[-1])
    translation = np.linalg.norm(phi[:, :3], axis=1)  # (N, m)
    rotation = np.linalg.norm(phi[:, 3:], axis=1)
    scale = np.ones(len(forcing.world_profiles))
    if forcing.motion is not None:
        samples = np.array([forcing.coefficients(t)[0]
                            for t in np.linspace(0.0, duration, 65)])
        scale = np.max(np.abs(samples), axis=0)
        scale[:len(forcing.world_profiles)] = np.where(
            [p is None for p in forcing.world_profiles], scale, 1.0)
    for values, nodes, scales in ((forcing.world_values, forcing.world_nodes, scale),
                                  (forcing.node_values, forcing.node_nodes,
                                   np.ones(len(forcing.node_profiles)))):
        for pattern, factor in zip(values, scales, strict=True):
            size_t = np.linalg.norm(pattern[:, :3], axis=1)
            size_r = np.linalg.norm(pattern[:, 3:], axis=1)
            bound += factor * (size_t @ translation[nodes] + size_r @ rotation[nodes])
    return bound


def _energy_scale(phi, forcing: Forcing, eigenvalue: np.ndarray, duration: float):
    """E(t) (J) that no bounded-load run exceeds by orders of magnitude: twice the static
    energy of the largest loads on the elastic modes (a suddenly applied load swings to
    twice its static deflection) plus what they can give the rigid modes by time t."""
    bound = _load_bound(phi, forcing, duration)
    rigid = eigenvalue <= 1e-6 * max(float(eigenvalue.max(initial=0.0)), 1.0)
    static = 2.0 * float(np.sum(bound[~rigid] ** 2 / eigenvalue[~rigid]))
    rigid_bound = bound[rigid]
    return lambda t: static + 0.5 * float(np.sum((rigid_bound * t) ** 2))


def force_guess(state: State) -> np.ndarray | None:
    """The force of the step extrapolated from the last two (from the last one first)."""
    if state.force is None or state.previous_force is None:
        return state.force
    return 2.0 * state.force - state.previous_force


def compiled_warping_step(stepper, state: State, *, modes, loads, torque: bool,
                          coefficients: np.ndarray, fixed: np.ndarray,
                          positions: np.ndarray | None, order: np.ndarray | None = None,
                          propagator=None, component_evaluations: np.ndarray | None = None):
    """One compiled modal-warping step (``warp_blocks.blocked_step``) of ``stepper``, with its
    bookkeeping: caches the positions the step wrote and counts force evaluations, Jacobians
    and unconverged steps. ``torque``: ``warp_blocks.has_torque(loads)``, found once by the
    stepper. ``order`` (K,): where ``modes`` hold the modes in another order, the mode of
    the basis at each of their places, and ``propagator`` the stepper's in that order
    (``component_evaluations`` is then in that order too). Returns (q, q_dot, force) at
    the step's end, in the basis's order."""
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
        component_evaluations=component_evaluations)
    q1, v1, force = result.q, result.v, result.force
    if order is not None:
        q1, v1, force = (_unpermuted(values, order) for values in (q1, v1, force))
    stepper._cached = (q1, positions) if result.positions_written else (None, None)
    stepper.iteration_count += result.evaluations if stepper.implicit else 0
    stepper.jacobian_count += result.jacobians
    stepper.unconverged_steps += not result.converged
    return q1, v1, force


def _unpermuted(values: np.ndarray, order: np.ndarray) -> np.ndarray:
    """values[i] belongs at order[i]: the array in the basis's order."""
    out = np.empty_like(values)
    out[order] = values
    return out


class LinearModalStepper:
    """``linear_modal``: the modes with no warping. See the module docstring."""

    method = "linear_modal"

    def __init__(self, model: Model) -> None:
        basis = model.basis
        self.model = model
        self.dt = model.dt
        self.eigenvalue = basis.eigenvalue
        damping = model.damping.mass + model.damping.stiffness * basis.eigenvalue
        self.propagator = modal_propagator(basis.eigenvalue, damping, model.dt)
        phi, self.translation, self.rotation = _modal_slices(basis)
        self.phi = phi
        self.rest = np.ascontiguousarray(model.rest_position, dtype=np.float64)
        forcing = model.forcing
        self.forcing = forcing
        nodes = forcing.world_nodes
        self.world_phi = np.ascontiguousarray(phi[nodes])
        self.world_psi = np.ascontiguousarray(phi[nodes, 3:])
        # Phi^T of each pattern: (P, m).
        self.world_modal = np.einsum("njm,pnj->pm", self.world_phi, forcing.world_values)
        self.node_modal = np.einsum("njm,pnj->pm", phi[forcing.node_nodes], forcing.node_values)
        self.coriolis = None
        self._maps_key = self._maps_value = None
        if forcing.motion is not None:
            from rodsim.supports import coriolis_matrices

            self.coriolis = coriolis_matrices(model.mass, basis.matrix)
        a = self.propagator.transition
        self._a = (a[:, 0, 0].copy(), a[:, 0, 1].copy(), a[:, 1, 0].copy(), a[:, 1, 1].copy())
        self._b0 = self.propagator.load[:, 0].copy()
        self._b1 = self.propagator.load[:, 1].copy()
        self.unconverged_steps = 0
        self.iteration_count = 0

    # -- set-up -------------------------------------------------------------------------------
    def initial_state(self, velocity: np.ndarray) -> State:
        """State at t = 0, at rest shape, with DOF velocities (N, 6) projected on the modes."""
        m = self.eigenvalue.size
        q_dot = self.model.basis.matrix.T @ (self.model.mass @ velocity.ravel())
        return State(time=0.0, q=np.zeros(m), q_dot=q_dot)

    # -- stepping -----------------------------------------------------------------------------
    def _maps(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """With a moving support: the exact (transition (2m, 2m), load (2m, m)) of the modes
        coupled by its Coriolis term 2 sum_j omega_j G_j q' at time t (cached while omega
        stays put); None without one. Holding the Coriolis force over a step instead was
        measured to pump energy into the paper helix."""
        if self.coriolis is None:
            return None
        omega = self.forcing.body_angular_velocity(t)
        key = tuple(np.round(omega, 15))
        if self._maps_key != key:
            gyroscopic = 2.0 * np.tensordot(omega, self.coriolis, axes=1)
            self._maps_value = coupled_propagator(self.eigenvalue, self.propagator.damping,
                                                  gyroscopic, self.dt)
            self._maps_key = key
        return self._maps_value

    def _free_motion(self, state: State, maps) -> tuple[np.ndarray, np.ndarray]:
        """(q^, v^): where the unloaded modes go in one step."""
        if maps is None:
            a00, a01, a10, a11 = self._a
            q, v = state.q, state.q_dot
            return a00 * q + a01 * v, a10 * q + a11 * v
        m = state.q.size
        moved = maps[0] @ np.concatenate([state.q, state.q_dot])
        return moved[:m], moved[m:]

    def _load_maps(self, maps) -> tuple[np.ndarray, np.ndarray]:
        """(B0, B1) (m, m): the response of (q, v) to a force held over the step."""
        if maps is None:
            return np.diag(self._b0), np.diag(self._b1)
        m = self.eigenvalue.size
        return maps[1][:m], maps[1][m:]

    def step(self, state: State) -> State:
        """The state one step later."""
        t_mid = state.time + 0.5 * self.dt
        world_c, node_c = self.forcing.coefficients(t_mid)
        force = world_c @ self.world_modal + node_c @ self.node_modal
        maps = self._maps(t_mid)
        q_hat, v_hat = self._free_motion(state, maps)
        if maps is None:
            q1, v1 = q_hat + self._b0 * force, v_hat + self._b1 * force
        else:
            q1, v1 = q_hat + maps[1][:force.size] @ force, v_hat + maps[1][force.size:] @ force
        work = state.work + float(force @ (q1 - state.q))
        return State(time=state.time + self.dt, q=q1, q_dot=v1, work=work, force=force)

    # -- what a state looks like --------------------------------------------------------------
    def positions(self, state: State) -> np.ndarray:
        """(N, 3) node positions, m (in the support's frame when it moves)."""
        return linear_positions(self.rest, self.translation, state.q)

    def rotations(self, state: State) -> np.ndarray:
        """(N, 3) rotation vectors of the node frames, rad."""
        return self.rotation @ state.q

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) node velocities, m/s."""
        return self.translation @ state.q_dot

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        return self.positions(state), (self.velocities(state) if with_velocity else None)

    def kinetic_energy(self, state: State) -> float:
        return 0.5 * float(state.q_dot @ state.q_dot)

    def strain_energy(self, state: State) -> float:
        return 0.5 * float(self.eigenvalue @ (state.q * state.q))

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        return _energy_scale(self.phi, self.forcing, self.eigenvalue, duration)


class WarpingStepper(LinearModalStepper):
    """``modal_warping`` (``implicit=True``) and ``modal_warping_explicit``."""

    def __init__(self, model: Model, *, implicit: bool, stitched: bool = False) -> None:
        super().__init__(model)
        self.implicit = implicit
        self.method = ("modal_warping" if implicit else "modal_warping_explicit") + (
            "_edges" if stitched else "")
        self.stitcher = None
        if stitched:
            if model.edge_nodes is None:
                raise ValueError("modal_warping_edges needs the model's edge_nodes")
            self.stitcher = EdgeStitcher(self.rest, model.edge_nodes,
                                         model.basis.fixed_dof[:, :3].all(axis=1))
        self.world_values = np.ascontiguousarray(self.forcing.world_values)
        self._identity = np.eye(self.eigenvalue.size)
        self._system = np.empty((self.eigenvalue.size, self.eigenvalue.size))
        self._blocks = self._force_blocks = self._block_loads = None
        self._cached = (None, None)  # (q, positions) of the last fused step
        self.jacobian_count = 0
        if HAVE_NUMBA:
            # Blocked modes for the compiled kernels (rodsim.warp_blocks); when the world
            # loads act on every node (gravity) one pass gives the force and the positions.
            node_count = self.rest.shape[0]
            # Mode data stay float64: float32 was measured ~8% faster on blub_fish (the
            # settled positions moved by 9e-8 m of 1.66 m), but a rigid motion would then
            # keep edge lengths to 1e-7 only, not to rounding (tests/test_dynamics.py).
            self._blocks = block_modes(self.phi, self.rest, np.arange(node_count))
            nodes = self.forcing.world_nodes
            self._fused = nodes.size == node_count and bool(
                np.array_equal(nodes, np.arange(node_count)))
            self._force_blocks = self._blocks if self._fused else block_modes(
                self.phi[nodes], self.rest[nodes], nodes)
            self._block_loads = block_loads(self._force_blocks, self.world_values)
            self._torque = has_torque(self._block_loads)

    def step(self, state: State) -> State:
        t_mid = state.time + 0.5 * self.dt
        world_c, node_c = self.forcing.coefficients(t_mid)
        fixed = node_c @ self.node_modal  # follower loads: constant in the node frames
        maps = self._maps(t_mid)
        if HAVE_NUMBA and maps is None:
            # The Newton matrix is renewed every step: carrying it across steps was measured
            # to cost more force evaluations than the Jacobian saves (fish, 8 modes, tolerance
            # 1e-8: with Broyden updates 3.0 evaluations per step against 2.02 and one
            # Jacobian, no faster; as a plain chord 6.1 against 2.9 at 1e-10).
            fused = self._fused and self.implicit
            positions = np.empty_like(self.rest) if fused else None
            q1, v1, force = compiled_warping_step(
                self, state, modes=self._force_blocks, loads=self._block_loads,
                torque=self._torque, coefficients=world_c, fixed=fixed, positions=positions)
        else:
            q1, v1, force = self._step_numpy(state, world_c, fixed, maps)
        work = state.work + float(force @ (q1 - state.q))
        return State(time=state.time + self.dt, q=q1, q_dot=v1, work=work, force=force,
                     previous_force=state.force)

    def _force(self, q, world_c, fixed, *, with_jacobian: bool):
        value, jacobian = rotated_force(self.world_phi, self.world_psi, self.world_values,
                                        world_c, q, with_jacobian=with_jacobian)
        return value + fixed, jacobian

    def _step_numpy(self, state: State, world_c, fixed, maps):
        """The step of ``warp_kernels.warping_step`` in numpy, for any load maps (also the
        coupled ones of a moving support)."""
        q_hat, v_hat = self._free_motion(state, maps)
        b0, b1 = self._load_maps(maps)
        if not self.implicit:
            force = self._force(state.q, world_c, fixed, with_jacobian=False)[0]
        else:
            force = self._solve_force(q_hat, b0, world_c, fixed, state)
        return q_hat + b0 @ force, v_hat + b1 @ force, force

    def _solve_force(self, q_hat, b0, world_c, fixed, state) -> np.ndarray:
        """Newton on r(f) = f - F(q^ + B0 f), the Jacobian taken once per step, started from
        the extrapolated force of the last steps."""
        solver = self.model.solver
        force = force_guess(state)
        if force is None:
            force = self._force(state.q, world_c, fixed, with_jacobian=False)[0]
        system = None
        for _ in range(solver.iterations):
            value, jacobian = self._force(q_hat + b0 @ force, world_c, fixed,
                                          with_jacobian=system is None)
            residual = force - value
            self.iteration_count += 1
            if (np.sqrt(residual @ residual)
                    <= solver.tolerance * (float(np.sqrt(value @ value)) + 1e-300)):
                return force
            if system is None:
                system = self._identity - jacobian @ b0
            force = force - np.linalg.solve(system, residual)
        self.unconverged_steps += 1
        return force

    def positions(self, state: State) -> np.ndarray:
        return self.positions_and_velocities(state, with_velocity=False)[0]

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) R(w) U q': the local velocities turned into the world (paper eq. 10)."""
        return self.positions_and_velocities(state, with_velocity=True)[1]

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        cached_q, cached = self._cached
        if cached_q is state.q and not with_velocity:
            positions, velocities = cached, None  # made by the step's last evaluation
        elif self._blocks is not None:
            parts = blocked_pass(self._blocks, state.q, positions=True,
                                 velocity_q=state.q_dot if with_velocity else None)
            positions, velocities = parts["positions"], parts.get("velocities")
        else:
            positions, velocities = warped_positions(
                self.rest, self.translation, self.rotation, state.q,
                state.q_dot if with_velocity else None)
        if self.stitcher is not None:
            positions = self.stitcher.positions(self.translation, self.rotation, state.q,
                                                positions)
        return positions, velocities


class FullStepper:
    """``linear_full``: all free DOFs, generalized-alpha (Newmark for spectral radius 1)."""

    method = "linear_full"

    def __init__(self, model: Model) -> None:
        self.model = model
        self.dt = model.dt
        self.forcing = model.forcing
        self.rest = np.asarray(model.rest_position, dtype=np.float64)
        node_count = self.rest.shape[0]
        self.free = ~model.basis.fixed_dof.ravel()
        free = self.free
        mass = model.mass.tocsr()[free][:, free]
        stiffness = model.stiffness.tocsr()[free][:, free]
        damping = model.damping.mass * mass + model.damping.stiffness * stiffness
        self.mass, self.stiffness = mass, stiffness
        self.integrator = NewmarkIntegrator(mass=mass, damping=damping, stiffness=stiffness,
                                            dt=model.dt,
                                            spectral_radius=model.solver.spectral_radius)

        def dense(nodes, values):
            full = np.zeros((values.shape[0], node_count, DOF_PER_NODE))
            full[:, nodes] = values
            return full.reshape(values.shape[0], node_count * DOF_PER_NODE)[:, free]

        forcing = self.forcing
        # Small deformation: follower loads act in the rest orientation of the nodes.
        self.world_dense = dense(forcing.world_nodes, forcing.world_values)
        self.node_dense = dense(forcing.node_nodes, forcing.node_values)
        self.node_count = node_count
        self.unconverged_steps = 0
        self.iteration_count = 0
        self._phi = _modal_slices(model.basis)[0]

    def _force(self, t: float, v: np.ndarray) -> np.ndarray:
        world_c, node_c = self.forcing.coefficients(t)
        force = world_c @ self.world_dense + node_c @ self.node_dense
        omega = self.forcing.body_angular_velocity(t)
        if omega is not None:  # Coriolis -2 M (omega x v), with the velocity at step start
            full = np.zeros(self.node_count * DOF_PER_NODE)
            full[self.free] = v
            velocity = full.reshape(-1, DOF_PER_NODE)
            turned = np.zeros_like(velocity)
            turned[:, :3] = np.cross(omega, velocity[:, :3])
            force = force - 2.0 * (self.mass @ turned.ravel()[self.free])
        return force

    def initial_state(self, velocity: np.ndarray) -> State:
        v = velocity.ravel()[self.free].copy()
        u = np.zeros_like(v)
        force = self._force(0.0, v)
        return State(time=0.0, q=u, q_dot=v, force=force,
                     q_ddot=self.integrator.acceleration(u, v, force))

    def step(self, state: State) -> State:
        t1 = state.time + self.dt
        force = self._force(t1, state.q_dot)
        u1, v1, a1 = self.integrator.step(state.q, state.q_dot, state.q_ddot, state.force,
                                          force)
        work = state.work + 0.5 * float((state.force + force) @ (u1 - state.q))
        return State(time=t1, q=u1, q_dot=v1, work=work, force=force, q_ddot=a1)

    def _nodal(self, vector: np.ndarray) -> np.ndarray:
        full = np.zeros(self.node_count * DOF_PER_NODE)
        full[self.free] = vector
        return full.reshape(-1, DOF_PER_NODE)

    def positions(self, state: State) -> np.ndarray:
        return self.rest + self._nodal(state.q)[:, :3]

    def rotations(self, state: State) -> np.ndarray:
        return self._nodal(state.q)[:, 3:]

    def velocities(self, state: State) -> np.ndarray:
        return self._nodal(state.q_dot)[:, :3]

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        return self.positions(state), (self.velocities(state) if with_velocity else None)

    def kinetic_energy(self, state: State) -> float:
        return 0.5 * float(state.q_dot @ (self.mass @ state.q_dot))

    def strain_energy(self, state: State) -> float:
        return 0.5 * float(state.q @ (self.stiffness @ state.q))

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        # From the modes: truncation makes it a slight underestimate of the full static
        # energy, far inside any sensible safety factor.
        return _energy_scale(self._phi, self.forcing, self.model.basis.eigenvalue, duration)


def make_stepper(method: str, model: Model):
    """The stepper of ``method`` (one of ``METHODS``) bound to ``model``."""
    if getattr(model.basis, "node_component", None) is not None:  # per-component modes
        from rodsim.component_dynamics import ComponentStepper

        return ComponentStepper(model, method=method)
    if method == "linear_modal":
        return LinearModalStepper(model)
    if method == "modal_warping":
        return WarpingStepper(model, implicit=True)
    if method == "modal_warping_explicit":
        return WarpingStepper(model, implicit=False)
    if method == "modal_warping_edges":
        return WarpingStepper(model, implicit=True, stitched=True)
    if method == "linear_full":
        return FullStepper(model)
    if method == "modal_chain":
        from rodsim.chain import ChainStepper

        return ChainStepper(model)
    raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")


# -- the run loop ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Frame:
    """One stored frame: ``time`` s, ``arrays`` field -> (N, 3) in world axes, ``energy``."""

    time: float
    arrays: dict
    energy: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RunResult:
    """What ``simulate`` did: steps taken, frames stored, the loop's wall time and the CPU
    time of its thread (s, less the sink's wall time for both), the final state, and the
    implicit solver's statistics."""

    steps: int
    frame_count: int
    wall_time_s: float
    state: State
    unconverged_steps: int = 0
    iterations_per_step: float = 0.0
    interrupted: bool = False
    cpu_time_s: float = 0.0


@dataclass(frozen=True)
class Checkpoint:
    """What continues a run exactly where it stood after ``step`` steps: the stepper's
    ``state`` (q, q_dot, work, the force history of the Newton warm start, q_ddot) and the
    loop's running totals: ``start_energy`` (J) the divergence check compares with, the
    solver statistics and the loop's wall and CPU (thread) time so far (s). Supports and
    load profiles are functions of ``state.time``, so they need nothing more."""

    step: int
    state: State
    start_energy: float
    unconverged_steps: int = 0
    iteration_count: int = 0
    wall_time_s: float = 0.0
    cpu_time_s: float = 0.0


ENERGY_NAMES = ("kinetic", "strain", "gravity", "work")


def _frame(stepper, state: State, fields: tuple[str, ...], with_energy: bool) -> Frame:
    """Reconstruct only what is stored, in world axes."""
    forcing: Forcing = stepper.forcing
    positions, velocities = stepper.positions_and_velocities(
        state, with_velocity="velocity" in fields)
    rotations = stepper.rotations(state) if ("rotation" in fields or with_energy) else None
    if forcing.motion is not None:
        from rodsim.supports import world_rotation_vectors

        motion = forcing.motion.state(state.time)
        if velocities is not None:
            velocities = motion.velocity_to_world(positions, velocities)
        positions = motion.to_world(positions)
        if rotations is not None:
            rotations = world_rotation_vectors(motion, rotations)
    arrays = {"position": positions}
    if "rotation" in fields:
        arrays["rotation"] = rotations
    if "velocity" in fields:
        arrays["velocity"] = velocities
    energy = {}
    if with_energy:
        load = forcing.gravity_profile.value(state.time) * forcing.gravity_load
        gravity = -(np.sum(load[:, :3] * (positions - stepper.rest))
                    + np.sum(load[:, 3:] * rotations))
        energy = {"kinetic": stepper.kinetic_energy(state),
                  "strain": stepper.strain_energy(state),
                  "gravity": float(gravity), "work": state.work}
    return Frame(time=state.time, arrays=arrays, energy=energy)


def _worst_node(stepper, state: State) -> tuple[int, str]:
    with np.errstate(all="ignore"):
        displacement = np.linalg.norm(stepper.positions(state) - stepper.rest, axis=1)
    bad = ~np.isfinite(displacement)
    if bad.any():
        return int(np.flatnonzero(bad)[0]), "is not finite"
    node = int(np.argmax(displacement))
    return node, f"moved {displacement[node]:.3g} m"


def simulate(stepper, state: State, *, steps: int, every: int = 1,
             fields: tuple[str, ...] = ("position", "rotation"), energy: bool = True,
             sink: Callable[[Frame], None] | None = None, energy_factor: float = 1e6,
             progress_description: str | None = None, resume_from: Checkpoint | None = None,
             on_checkpoint: Callable[[Checkpoint], None] | None = None,
             checkpoint_interval_s: float = 2.0,
             stop_requested: Callable[[], bool] | None = None) -> RunResult:
    """Run ``steps`` steps from ``state``, handing frame 0 and every ``every``-th step to
    ``sink``. Raises ``SimulationError`` (naming the step, time and worst node) when the
    state stops being finite or the energy exceeds ``energy_factor`` times its scale;
    frames handed over before that stay handed over.

    Checkpoints: ``on_checkpoint`` gets a ``Checkpoint`` about every
    ``checkpoint_interval_s`` seconds of wall time, each after the frame of its step was
    handed over. ``stop_requested()`` is asked after every step; when it says True the run
    hands over a last checkpoint and returns with ``interrupted`` set. ``resume_from``
    continues from a checkpoint (its state replaces ``state``; its frames were handed over
    before): the steps, frames and checks that follow are those of the uninterrupted run,
    bit for bit."""
    from rodsim.progress import progress

    sink = sink or (lambda frame: None)
    with np.errstate(over="ignore"):  # absurd loads overflow here; the checks report them
        scale = stepper.energy_scale(steps * stepper.dt)
    if resume_from is not None:
        state, first_step = resume_from.state, resume_from.step + 1
        start_energy, prior_wall = resume_from.start_energy, resume_from.wall_time_s
        prior_cpu = resume_from.cpu_time_s
    else:
        first_step, prior_wall, prior_cpu = 1, 0.0, 0.0
        start_energy = stepper.kinetic_energy(state) + stepper.strain_energy(state)
    sink_time = 0.0  # the sink's (and checkpoints') share of the loop's wall time
    frame_count = 0
    # Load or compile the numba kernels before the clock starts (the first call of each):
    # a step's frame, and the start's, which no step reconstructed (a kernel of its own).
    _frame(stepper, stepper.step(state), fields, energy)
    _frame(stepper, state, fields, energy)
    stepper.iteration_count = resume_from.iteration_count if resume_from else 0
    stepper.unconverged_steps = resume_from.unconverged_steps if resume_from else 0
    if plan := getattr(stepper, "plan_steps", None):  # no steps computed ahead past the end
        plan(steps - first_step + 1)
    bar = progress(steps, progress_description or stepper.method)
    if first_step > 1:
        bar.update(first_step - 1)
    watching = on_checkpoint is not None or stop_requested is not None
    started, started_cpu = clock.perf_counter(), clock.thread_time()
    next_checkpoint = started + checkpoint_interval_s

    def store(current: State) -> None:
        nonlocal sink_time, frame_count
        frame = _frame(stepper, current, fields, energy)
        before = clock.perf_counter()
        sink(frame)
        sink_time += clock.perf_counter() - before
        frame_count += 1

    def checkpoint(current: State, step: int) -> None:
        nonlocal sink_time, next_checkpoint
        before = clock.perf_counter()
        if on_checkpoint is not None:
            on_checkpoint(Checkpoint(
                step=step, state=current, start_energy=start_energy,
                unconverged_steps=stepper.unconverged_steps,
                iteration_count=stepper.iteration_count,
                wall_time_s=prior_wall + before - started - sink_time,
                cpu_time_s=prior_cpu + clock.thread_time() - started_cpu - sink_time))
        after = clock.perf_counter()
        sink_time += after - before
        next_checkpoint = after + checkpoint_interval_s

    def fail(current: State, step: int, reason: str) -> None:
        node, how = _worst_node(stepper, current)
        bar.close()
        raise SimulationError(f"{reason} at step {step} (t = {current.time:.6g} s); worst node "
                              f"{node} {how}. Lower dt, the loads or use method modal_warping")

    if resume_from is None:
        store(state)
    check_every = 16
    interrupted = False
    # Overflow is reported by the checks below, as a SimulationError, not as warnings.
    errstate = np.errstate(over="ignore", invalid="ignore")
    errstate.__enter__()
    try:
        for step in range(first_step, steps + 1):
            state = stepper.step(state)
            # NaN or inf anywhere in q or q' makes the product so (half the cost of two sums)
            if not math.isfinite(float(state.q @ state.q_dot)):
                fail(state, step, "the state became NaN or infinite")
            if step % check_every == 0 or step == steps:
                mechanical = stepper.kinetic_energy(state) + stepper.strain_energy(state)
                limit = energy_factor * (start_energy + scale(state.time) + 1e-300)
                if not math.isfinite(mechanical):
                    fail(state, step, "the energy overflowed")
                if mechanical > limit:
                    fail(state, step, f"the energy ran away ({mechanical:.3g} J, more than "
                                      f"{energy_factor:.3g} times its scale)")
                before = clock.perf_counter()
                bar.update(check_every if step % check_every == 0 else step % check_every)
                sink_time += clock.perf_counter() - before
            if step % every == 0:
                store(state)
            if watching and step < steps:
                if stop_requested is not None and stop_requested():
                    checkpoint(state, step)
                    interrupted = True
                    break
                if on_checkpoint is not None and clock.perf_counter() >= next_checkpoint:
                    checkpoint(state, step)
    finally:
        errstate.__exit__(None, None, None)
        bar.close()
    wall = prior_wall + clock.perf_counter() - started - sink_time
    # The sink's share is taken off the CPU time by its wall time: a thread CPU clock
    # reading costs ~0.7 us here (a system call), two a frame were 4% of the paper rod's
    # step. It reads low only by any time the sink waited for a core.
    cpu = prior_cpu + clock.thread_time() - started_cpu - sink_time
    done = step if interrupted else steps
    iterations = stepper.iteration_count / done if done else 0.0
    return RunResult(steps=done, frame_count=frame_count, wall_time_s=wall, state=state,
                     unconverged_steps=stepper.unconverged_steps,
                     iterations_per_step=iterations, interrupted=interrupted,
                     cpu_time_s=cpu)

