"""Time stepping on a per-component basis (``rodsim.modal.components.ComponentModalBasis``).

The methods of ``rodsim.methods.warping.stepper`` and ``rodsim.methods.linear_modal``
(``modal_warping``, ``modal_warping_explicit``, ``linear_modal``) for a structure whose
components (hair strands) each have their own m modes: mode c m + k belongs to component c,
and node i only has shapes in its component's modes, so no dense (K, N, 6) array of all K =
m x components modes is ever made. With numba a step is one compiled call over node blocks
that hold one component each (``rodsim.methods.warping.blocks``), Newton's m x m systems
solved component by component; without numba a vectorized numpy version of the same step
runs. A block iterates as long as its slowest strand, so the stepper regroups the strands by
how many force evaluations they took lately (``ComponentStepper._review_layout``); each
strand's iterations being its own, that changes the time, and the result only at rounding
level.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from rodsim.errors import InputError
from rodsim.methods.base import Model, State
from rodsim.methods.compiled import HAVE_NUMBA
from rodsim.methods.integrators import modal_propagator
from rodsim.methods.warping.blocks import blocked_pass
from rodsim.methods.warping.layout import LANES, block_component_modes, block_loads, has_torque
from rodsim.methods.warping.stepper import compiled_warping_step, force_guess
from rodsim.modal.components import ComponentModalBasis
from rodsim.rotations import apply_left_jacobian, rotate, rotation_coefficients

METHODS = ("modal_warping", "modal_warping_explicit", "linear_modal")
BLOCK_NODES = 32  # nodes per lane: one TressFX strand; longer components span more lanes
# Mode data in float32 (arithmetic stays float64): hair's blocks (27 MB in float64 for the
# mohawk) then fit the cache. Measured on the mohawk, 100 steps of gravity: positions move
# by at most 3.6e-6 m (median 1e-10 m) of 0.36 m of motion, 7x what the Newton tolerance
# 1e-8 itself leaves (0.5e-6 m against 1e-10); the step is ~20% faster.
MODE_DTYPE = np.float32
REVIEW_STEPS = 64  # steps between reviews of the block layout, at most (_review_layout)


def _project(basis: ComponentModalBasis, nodes: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(P, K) modal loads Phi^T V_p of nodal load patterns ``values`` (P, n, 6) on ``nodes``."""
    modal = np.zeros((values.shape[0], basis.mode_count))
    where = basis.node_mode[nodes]  # (n, m)
    for pattern, value in enumerate(values):
        np.add.at(modal[pattern], where, np.einsum("njm,nj->nm", basis.node_shape[nodes], value))
    return modal


def _block_cost(difficulty: np.ndarray, order: np.ndarray) -> float:
    """Sum over blocks of ``LANES`` consecutive components of ``order`` of their most
    difficult one (the force evaluations a layout would take, roughly: a component of
    more than one lane's nodes counts as one)."""
    ranked = difficulty[order]
    padded = np.zeros(-(-ranked.size // LANES) * LANES)
    padded[:ranked.size] = ranked
    return float(padded.reshape(-1, LANES).max(axis=1).sum())


class ComponentStepper:
    """``method`` (one of ``METHODS``) on a per-component basis; the interface of
    ``rodsim.methods.linear_modal.LinearModalStepper`` (step, positions, energies)."""

    def __init__(self, model: Model, *, method: str) -> None:
        if method not in METHODS:
            raise InputError(f"method {method}: per-component modes (modes.per_component) run "
                             f"with {', '.join(METHODS)}; use one of them, or compute the "
                             "modes without per_component")
        if model.forcing.motion is not None:
            raise InputError("support: a moving support needs a global modal basis; compute "
                             "the modes without modes.per_component")
        if model.initial_pose is not None:
            raise InputError(f"{model.initial_pose.where}: a per-component basis starts from "
                             "the rest shape; compute the modes without modes.per_component")
        basis: ComponentModalBasis = model.basis
        self.model, self.method, self.basis = model, method, basis
        self.implicit = method == "modal_warping"
        self.warping = method != "linear_modal"
        self.kernels = "numba" if HAVE_NUMBA and self.warping else "numpy"
        self.dt = model.dt
        self.forcing = forcing = model.forcing
        self.eigenvalue = basis.eigenvalue
        damping = model.damping.mass + model.damping.stiffness * basis.eigenvalue
        self.propagator = modal_propagator(basis.eigenvalue, damping, model.dt)
        self.rest = np.ascontiguousarray(model.rest_position, dtype=np.float64)
        self.node_mode = basis.node_mode
        self.translation = np.ascontiguousarray(basis.node_shape[:, :3])  # (N, 3, m)
        self.rotation = np.ascontiguousarray(basis.node_shape[:, 3:])
        self.world_modal = _project(basis, forcing.world_nodes, forcing.world_values)
        self.node_modal = _project(basis, forcing.node_nodes, forcing.node_values)
        node_count = self.rest.shape[0]
        # World loads on every node (point loads included): one layout for force and warp.
        self.world_values = np.zeros((forcing.world_values.shape[0], node_count, 6))
        self.world_values[:, forcing.world_nodes] = forcing.world_values
        self._blocks = self._loads = self._order = self._mode_order = None
        self._propagator = self.propagator
        if HAVE_NUMBA and self.warping:
            self._lay_out(np.arange(basis.component_count))
            self._torque = has_torque(self._loads)
            count = basis.component_count
            self._component_evaluations = np.zeros(count, dtype=np.int64)
            self._difficulty = np.zeros(count)  # recent force evaluations, basis order
            self._steps_taken, self._next_review, self._review_interval = 0, 2, 2
        self._cached = (None, None)
        self.iteration_count = self.unconverged_steps = self.jacobian_count = 0

    # -- block layout ---------------------------------------------------------------------
    def _lay_out(self, order: np.ndarray) -> None:
        """Blocks of the components in ``order`` (C,) (basis component indices, the first
        eight to the first block and so on), and the modes and propagator in that order."""
        basis = self.basis
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        self._blocks = block_component_modes(basis.node_shape, self.rest,
                                             rank[basis.node_component], length=BLOCK_NODES,
                                             dtype=MODE_DTYPE)
        self._loads = block_loads(self._blocks, self.world_values)
        self._order = order
        if np.array_equal(order, np.arange(order.size)):
            self._mode_order, self._propagator = None, self.propagator
            return
        m = basis.modes_per_component
        self._mode_order = (order[:, None] * m + np.arange(m)).ravel()
        p = self.propagator
        self._propagator = dataclasses.replace(
            p, eigenvalue=p.eigenvalue[self._mode_order], damping=p.damping[self._mode_order],
            transition=p.transition[self._mode_order], load=p.load[self._mode_order],
            load_slope=p.load_slope[self._mode_order])

    def _review_layout(self) -> None:
        """Regroup the components by how many force evaluations they took lately, when
        that would cut the evaluations of the blocks (each iterates as long as its slowest
        component) by a tenth: the hair strands that swing hardest then share blocks
        (mohawk: blocks took 3.45 evaluations a step on average for 2.34 a strand). Each
        strand iterates on its own (``block_newton._newton``), so the grouping changes the
        time; the result only at rounding level (tests/test_per_component.py).
        Reviewed after 2, 4, 8, ... steps, then every 64."""
        evaluations = np.empty(self._component_evaluations.size)
        evaluations[self._order] = self._component_evaluations
        self._difficulty = 0.5 * self._difficulty + 0.5 * evaluations
        self._steps_taken += 1
        if self._steps_taken < self._next_review or not self._blocks.local:
            return
        self._review_interval = min(2 * self._review_interval, REVIEW_STEPS)
        self._next_review = self._steps_taken + self._review_interval
        current = _block_cost(self._difficulty, self._order)
        order = np.argsort(-self._difficulty, kind="stable")
        if _block_cost(self._difficulty, order) < 0.9 * current:
            self._lay_out(order)

    # -- set-up ---------------------------------------------------------------------------
    def initial_state(self, velocity: np.ndarray) -> State:
        """State at t = 0, at rest shape, with DOF velocities (N, 6) projected on the modes."""
        q_dot = self.basis.matrix.T @ (self.model.mass @ velocity.ravel())
        return State(time=0.0, q=np.zeros(self.basis.mode_count), q_dot=q_dot)

    # -- stepping -------------------------------------------------------------------------
    def step(self, state: State) -> State:
        t_mid = state.time + 0.5 * self.dt
        world_c, node_c = self.forcing.coefficients(t_mid)
        fixed = node_c @ self.node_modal
        a = self.propagator.transition
        b0, b1 = self.propagator.load[:, 0], self.propagator.load[:, 1]
        if not self.warping:
            force = world_c @ self.world_modal + fixed
            q1 = a[:, 0, 0] * state.q + a[:, 0, 1] * state.q_dot + b0 * force
            v1 = a[:, 1, 0] * state.q + a[:, 1, 1] * state.q_dot + b1 * force
        elif self._blocks is not None:
            positions = np.empty_like(self.rest) if self.implicit else None
            q1, v1, force = compiled_warping_step(
                self, state, modes=self._blocks, loads=self._loads, torque=self._torque,
                coefficients=world_c, fixed=fixed, positions=positions,
                order=self._mode_order, propagator=self._propagator,
                component_evaluations=self._component_evaluations)
            if self.implicit:
                self._review_layout()
        else:
            q1, v1, force = self._step_numpy(state, world_c, fixed)
        work = state.work + float(force @ (q1 - state.q))
        return State(time=state.time + self.dt, q=q1, q_dot=v1, work=work, force=force,
                     previous_force=state.force)

    def _local(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(w, u) (N, 3): node rotation vectors and local displacements at amplitudes q."""
        local = q[self.node_mode]  # (N, m)
        return (np.einsum("njm,nm->nj", self.rotation, local),
                np.einsum("njm,nm->nj", self.translation, local))

    def _force_numpy(self, q, world_c, fixed, *, with_jacobian: bool):
        """(K,) modal force of the world loads rotated into the node frames, and the
        (C, m, m) per-component Jacobian (or None); see ``rodsim.methods.warping.kernels``."""
        loads = np.tensordot(world_c, self.world_values, axes=1)  # (N, 6)
        w, _ = self._local(q)
        minus = -w
        rotated = np.concatenate([rotate(minus, loads[:, :3]), rotate(minus, loads[:, 3:])], 1)
        force = np.zeros(self.basis.mode_count)
        np.add.at(force, self.node_mode,
                  np.einsum("njm,nj->nm", self.basis.node_shape, rotated))
        force += fixed
        if not with_jacobian:
            return force, None
        _, b, c = rotation_coefficients(w)
        columns = np.moveaxis(self.rotation, -1, 1)  # (N, m, 3)
        wc = np.cross(w[:, None, :], columns)
        right = columns - b[:, None, None] * wc + c[:, None, None] * np.cross(w[:, None, :], wc)
        shape = np.moveaxis(self.basis.node_shape, -1, 1)  # (N, m, 6)
        left = (np.cross(shape[:, :, :3], rotated[:, None, :3])
                + np.cross(shape[:, :, 3:], rotated[:, None, 3:]))
        m = self.basis.modes_per_component
        jacobian = np.zeros((self.basis.component_count, m, m))
        np.add.at(jacobian, self.basis.node_component, np.einsum("nkj,nlj->nkl", left, right))
        return force, jacobian

    def _step_numpy(self, state: State, world_c, fixed):
        """The compiled step of ``blocks.blocked_step`` in numpy: Newton with the
        per-component Jacobians taken once per step, from the extrapolated force."""
        a = self.propagator.transition
        b0, b1 = self.propagator.load[:, 0], self.propagator.load[:, 1]
        q_hat = a[:, 0, 0] * state.q + a[:, 0, 1] * state.q_dot
        v_hat = a[:, 1, 0] * state.q + a[:, 1, 1] * state.q_dot
        if not self.implicit:
            force = self._force_numpy(state.q, world_c, fixed, with_jacobian=False)[0]
        else:
            solver = self.model.solver
            force = force_guess(state)
            if force is None:
                force = self._force_numpy(state.q, world_c, fixed, with_jacobian=False)[0]
            system = None
            m = self.basis.modes_per_component
            for _ in range(solver.iterations):
                value, jacobian = self._force_numpy(q_hat + b0 * force, world_c, fixed,
                                                    with_jacobian=system is None)
                residual = force - value
                self.iteration_count += 1
                if (np.sqrt(residual @ residual)
                        <= solver.tolerance * (float(np.sqrt(value @ value)) + 1e-300)):
                    break
                if system is None:
                    system = np.eye(m) - jacobian * b0.reshape(-1, 1, m)
                    self.jacobian_count += 1
                step = np.linalg.solve(system, residual.reshape(-1, m, 1))
                force = force - step.reshape(-1)
            else:
                self.unconverged_steps += 1
        return q_hat + b0 * force, v_hat + b1 * force, force

    # -- what a state looks like ----------------------------------------------------------
    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        cached_q, cached = self._cached
        if cached_q is state.q and not with_velocity:
            return cached, None
        if self._blocks is not None:
            order = self._mode_order
            q = state.q if order is None else state.q[order]
            q_dot = state.q_dot if order is None else state.q_dot[order]
            parts = blocked_pass(self._blocks, q, positions=True,
                                 velocity_q=q_dot if with_velocity else None)
            return parts["positions"], parts.get("velocities")
        w, u = self._local(state.q)
        if not self.warping:
            positions = self.rest + u
        else:
            positions = self.rest + apply_left_jacobian(w, u)
        velocities = None
        if with_velocity:
            local = state.q_dot[self.node_mode]
            velocities = np.einsum("njm,nm->nj", self.translation, local)
            if self.warping:
                velocities = rotate(w, velocities)
        return positions, velocities

    def positions(self, state: State) -> np.ndarray:
        return self.positions_and_velocities(state, with_velocity=False)[0]

    def velocities(self, state: State) -> np.ndarray:
        return self.positions_and_velocities(state, with_velocity=True)[1]

    def rotations(self, state: State) -> np.ndarray:
        return self._local(state.q)[0]

    def kinetic_energy(self, state: State) -> float:
        return 0.5 * float(state.q_dot @ state.q_dot)

    def strain_energy(self, state: State) -> float:
        return 0.5 * float(self.eigenvalue @ (state.q * state.q))

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        """As ``methods.base.modal_energy_scale``: twice the static energy of the largest loads on
        the elastic modes plus what they can give rigid modes by time t."""
        bound = np.zeros(self.basis.mode_count)
        translation = np.linalg.norm(self.translation, axis=1)  # (N, m)
        rotation = np.linalg.norm(self.rotation, axis=1)
        forcing = self.forcing
        for values, nodes in ((forcing.world_values, forcing.world_nodes),
                              (forcing.node_values, forcing.node_nodes)):
            for pattern in values:
                size_t = np.linalg.norm(pattern[:, :3], axis=1)[:, None]
                size_r = np.linalg.norm(pattern[:, 3:], axis=1)[:, None]
                np.add.at(bound, self.node_mode[nodes],
                          size_t * translation[nodes] + size_r * rotation[nodes])
        eigenvalue = self.eigenvalue
        rigid = eigenvalue <= 1e-6 * max(float(eigenvalue.max(initial=0.0)), 1.0)
        static = 2.0 * float(np.sum(bound[~rigid] ** 2 / eigenvalue[~rigid]))
        rigid_bound = bound[rigid]
        return lambda t: static + 0.5 * float(np.sum((rigid_bound * t) ** 2))
