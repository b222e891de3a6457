"""``nonlinear_full``: the geometrically exact full-order model in time.

Time integration: generalized-alpha (Chung and Hulbert 1993) in the form of Arnold and
Brüls for Lie groups (Brüls, Cardona and Arnold 2012, Mech. Mach. Theory 48), with
spatial increments. Per node, velocities v = (xdot, omega) (omega spatial), the true
accelerations vdot and the algorithmic acceleration a; over a step of length h the
unknown is the increment Delta = (Delta x, Delta theta), with

    x_n+1 = x_n + Delta x,   R_n+1 = exp([Delta theta]) R_n,
    Delta = h v_n + h^2 (1/2 - beta) a_n + h^2 beta a_n+1,
    v_n+1 = v_n + h (1 - gamma) a_n + h gamma a_n+1,
    (1 - alpha_m) a_n+1 + alpha_m a_n = (1 - alpha_f) vdot_n+1 + alpha_f vdot_n,

and the equations of motion held exactly at t_n+1: M(d) vdot + h(v) + f_int + f_damp =
f_ext. alpha_m = (2 rho - 1) / (rho + 1), alpha_f = rho / (rho + 1), gamma = 1/2 +
alpha_f - alpha_m, beta = (gamma + 1/2)^2 / 4 from the spectral radius rho =
``solver.spectral_radius`` (1: the energy-conserving average-acceleration rule). The
spatial increment is consistent to second order: R(t + h) R(t)^T = exp(h omega + h^2 / 2
omegadot + O(h^3)); the tests measure the order (errors / 4 per halving of dt).

Newton on Delta over the free DOFs: the matrix is the exact derivative of the residual,
(dr/dq) J_l(Delta theta) + gamma / (beta h) dr/dv + (1 - alpha_m) / ((1 - alpha_f) beta
h^2) M, with the elastic, geometric, load, inertial and damping terms (see ``model``);
it is not symmetric (the gyroscopic terms, J_l), so it is solved by GMRES preconditioned
with CHOLMOD on its symmetric part (``system.SparseSolver``). Newton starts from the
prediction vdot_n+1 = vdot_n and converges when the weighted residual is below
``solver.tolerance`` times the forces' size or the next correction below it times the
step's increment (``system.newton``; a trial is shortened only when it is not finite or
turns an element past its limit). Within a step the matrix is kept while its updates
shrink the residual 100-fold, or while the last update's contraction predicts the
tolerance within ``STALE_UPDATES`` more residuals (on the lattice a matrix costs 10.4 ms
CPU, 4.7 of them the inertial tangent, a residual 2.2 ms). No matrix is kept across
steps: a step depends on its start state alone, so that a resumed run repeats the
uninterrupted one bit for bit. A step that does not converge in
``solver.iterations`` updates is redone as two half steps, down to dt / 2^``integrators.MAX_SPLIT``,
and past that refused with a ``SimulationError`` naming the step, its time and what
failed. Measured on the paper lattice (170 nodes, 336 rods, dt = 1/30 s, 10 s, on the
shared 2-core machine): at rubber density 3.16 updates and 1.80 matrices a step (3.0 and
2.03 with the matrix kept only on 100-fold shrinks), 3 of 300 steps split: 18.9 s wall
against 20.5 s before, runs interleaved at load 2 (12.5 s before at load 1.1); the first
60 steps, swinging down, take 3-5 matrices each, the settled ones 1; at 10 times that
density 20.8 s (19.0 s CPU, before these changes); at the scene's 100 times it collapses
(40% axial strain at 0.27 s) and step 9 is refused when a ring rod's end turns pi/2.
The defaults (8, 1e-8) suffice. Stiff, soft loaded structures need more updates a step:
the first corrections of a predictor that is off by ~h^2 times the change of the
accelerations stretch the stiff rods (E A / l against bending E I / l^3), which the next
corrections undo.

Prescribed DOFs (constraints, moving supports) take the support's positions,
rotations, velocities and accelerations at t_n+1; their inertial coupling to the free
DOFs is exact, in the world frame.

State (``rodsim.methods.base.State``), node-major (N, 6) arrays flattened: ``q`` the
displacements x - x0 and rotation vectors log(R) of the nodes (the state is exactly
what is stored: every step starts from exp(q), so a resumed run repeats the
uninterrupted one bit for bit), ``q_dot`` (v, omega), ``q_ddot`` the algorithmic
acceleration a, ``force`` the true acceleration vdot (the Arnold-Brüls form carries it),
``work`` the work of the loads: gravity's exactly (minus its potential's change), the
others by the trapezoidal rule over the free DOFs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from rodsim.config.scenario import DampingConfig, SolverConfig
from rodsim.geometry.graph import RodGraph
from rodsim.methods.base import State
from rodsim.methods.integrators import advance_in_halves
from rodsim.methods.nonlinear_full.model import NonlinearModel, Supports
from rodsim.methods.nonlinear_full.system import Linearization, SparseSolver, newton
from rodsim.rotations import exp_map, left_jacobian, log_map
from rodsim.scene.loads import LoadSet, Profile

# Newton keeps a step's matrix while the updates it gives are predicted to reach the
# tolerance in at most this many more residuals: a matrix costs about 6 residuals on the
# lattice (13 against 2.3 ms), and at most 3 stale updates keep the step within
# ``solver.iterations`` (no more split steps: measured 3 of 300 with 2, 3 or 4).
STALE_UPDATES = 3


@dataclass(frozen=True)
class GeneralizedAlpha:
    """The scheme's coefficients for spectral radius ``rho`` in [0, 1]."""

    alpha_m: float
    alpha_f: float
    gamma: float
    beta: float

    @classmethod
    def from_spectral_radius(cls, rho: float) -> GeneralizedAlpha:
        alpha_m = (2.0 * rho - 1.0) / (rho + 1.0)
        alpha_f = rho / (rho + 1.0)
        gamma = 0.5 - alpha_m + alpha_f
        return cls(alpha_m=alpha_m, alpha_f=alpha_f, gamma=gamma,
                   beta=0.25 * (gamma + 0.5) ** 2)


@dataclass(frozen=True, eq=False)
class WorldForcing:
    """What ``rodsim.simulate.simulate`` reads of a stepper's ``forcing``: the run is in
    the world frame (``motion`` None: nothing to transform), gravity (3,) m/s^2 with its
    profile and its rest-state consistent load (N, 6) (see ``gravity_energy`` for the
    exact potential)."""

    motion: None
    gravity: np.ndarray
    gravity_profile: Profile
    gravity_load: np.ndarray


class _StepLinearization(Linearization):
    """The residual of one time step at the increment z (free DOFs) and its matrix."""

    def __init__(self, stepper: NonlinearFullStepper, evaluation, increment: np.ndarray,
                 coefficients: tuple[float, float]) -> None:
        self.evaluation = evaluation
        self.residual = evaluation.free_residual()
        self.scale = evaluation.scale
        self.symmetric = False
        self._stepper, self._increment, self._coefficients = (stepper, increment,
                                                              coefficients)

    def matrix(self) -> sp.csr_matrix:
        model = self._stepper.model
        blocks = self.evaluation.blocks
        c_v, c_a = self._coefficients
        # R = exp(Delta theta) R_n: d(Delta theta) turns R by J_l(Delta theta) d(Delta theta).
        jacobian = left_jacobian(self._increment[:, 3:])
        nodes = model.props.edge_nodes
        config = blocks["config"].copy()
        config[:, :, 3:6] = config[:, :, 3:6] @ jacobian[nodes[:, 0]]
        config[:, :, 9:12] = config[:, :, 9:12] @ jacobian[nodes[:, 1]]
        element = config  # a copy: summed in place
        element += c_v * blocks["velocity"]
        element += c_a * blocks["mass"]
        node = None
        if blocks["follower"] is not None:
            node = np.zeros((model.node_count, 6, 6))
            where = model.loads.follower_nodes
            node[where] = blocks["follower"]
            node[where, :, 3:] = node[where, :, 3:] @ jacobian[where]
        return model.scatter.matrix(element, node)


class NonlinearFullStepper:
    """The ``nonlinear_full`` stepper for ``rodsim.simulate.simulate``.

    Args:
        graph: the rod graph.
        loads: the scenario's loads (``rodsim.scene.loads.build_loads``).
        fixed_dof: (N, 6) bool fixed DOFs (``rodsim.fem.assembly.fixed_dof_mask``).
        damping: Rayleigh damping (mass 1/s, stiffness s).
        dt: step, s.
        solver: iterations, tolerance, spectral_radius.
        motion: the support's motion (an object with ``state(t)`` such as
            ``rodsim.scene.supports.support_motion``'s, or a callable t -> ``MotionState`` or
            (Q, pivot, offset)); the fixed DOFs follow it. None: they stay at rest.
        initial_pose: where the run starts (``rodsim.scene.initial_pose.InitialPose``),
            None for the rest shape.
        handles: ``rodsim.scene.handles.Handle`` each: their nodes' fixed DOFs follow
            their own motion instead.
    """

    method = "nonlinear_full"

    def __init__(self, graph: RodGraph, *, loads: LoadSet, fixed_dof: np.ndarray,
                 damping: DampingConfig | None = None, dt: float,
                 solver: SolverConfig | None = None, motion=None,
                 initial_pose=None, handles: tuple = ()) -> None:
        self.model = NonlinearModel(graph, loads=loads, fixed_dof=fixed_dof, damping=damping)
        self.initial_pose = initial_pose  # ``scene.initial_pose.InitialPose`` or None
        self.supports = Supports(self.model.rest, self.model.fixed, motion,
                                 tuple((handle.nodes, handle.motion) for handle in handles))
        self.dt = float(dt)
        self.solver = solver or SolverConfig()
        self.scheme = GeneralizedAlpha.from_spectral_radius(self.solver.spectral_radius)
        self.rest = self.model.rest
        self.forcing = WorldForcing(motion=None, gravity=loads.gravity,
                                    gravity_profile=loads.gravity_profile,
                                    gravity_load=loads.gravity_load)
        self._linear = SparseSolver(self.model.scatter)
        self._mass_solver = SparseSolver(self.model.scatter)
        self.iteration_count = 0
        self.unconverged_steps = 0  # always 0: an unconverged step is refused
        self.split_steps = 0

    @property
    def matrix_count(self) -> int:
        """Newton matrices factorized by the steps so far (Newton statistics)."""
        return self._linear.factorizations

    def reset_statistics(self) -> None:
        """Count matrices and split steps from here (``simulate`` after its warm-up)."""
        self._linear.factorizations = 0
        self.split_steps = 0

    # -- state ----------------------------------------------------------------------------
    def _unpack(self, state: State):
        n = self.model.node_count
        q = state.q.reshape(n, 6)
        return (self.rest + q[:, :3], exp_map(q[:, 3:]), state.q_dot.reshape(n, 6),
                state.q_ddot.reshape(n, 6), state.force.reshape(n, 6))

    def _pack(self, time, position, rotation, velocity, a, vdot, work) -> State:
        q = np.concatenate([position - self.rest, log_map(rotation)], axis=1)
        return State(time=time, q=q.ravel(), q_dot=velocity.ravel().copy(),
                     q_ddot=a.ravel().copy(), force=vdot.ravel().copy(), work=work)

    def initial_state(self, velocity: np.ndarray) -> State:
        """The rest state (supports at their t = 0 pose), or ``initial_pose`` (a turned
        rest shape, a stored frame), with node velocities (N, 6) (m/s, rad/s, world; the
        fixed DOFs take the support's) and the consistent accelerations
        M^-1 (f_ext - f_int - h(v) - f_damp) at the free DOFs."""
        model = self.model
        prescribed = self.supports.at(0.0)
        start, frames = self.rest, np.repeat(np.eye(3)[None], model.node_count, axis=0)
        if self.initial_pose is not None:
            start, frames = self.initial_pose.position, self.initial_pose.rotation
        position, rotation = self.supports.impose(prescribed, start, frames)
        fixed = model.fixed
        velocity = np.where(fixed, prescribed.velocity, np.asarray(velocity, dtype=float))
        acceleration = np.where(fixed, prescribed.acceleration, 0.0)
        evaluation = model.evaluate(position, rotation, model.loads.factors(0.0),
                                    velocity=velocity, acceleration=acceleration)
        self._mass_solver.factorize(model.scatter.matrix(evaluation.blocks["mass"]),
                                    symmetric=True)
        acceleration = acceleration.copy()
        acceleration.reshape(-1)[model.free] = self._mass_solver.solve(
            -evaluation.free_residual())
        return self._pack(0.0, position, rotation, velocity, acceleration, acceleration, 0.0)

    # -- stepping -------------------------------------------------------------------------
    def step(self, state: State) -> State:
        """The state one step (dt) later; ``SimulationError`` if it cannot be solved."""
        number = int(round(state.time / self.dt)) + 1
        return self._advance(state, number)

    def _advance(self, state: State, number: int) -> State:
        """Step ``number`` from ``state``, in halves where Newton fails (``integrators``)."""
        return advance_in_halves(
            self._attempt, state, state.time, state.time + self.dt, number=number, dt=self.dt,
            method="nonlinear_full", advice="raise solver.iterations",
            on_split=self._count_split)

    def _count_split(self) -> None:
        self.split_steps += 1

    def _attempt(self, state: State, h: float) -> tuple[State | None, str]:
        model, scheme = self.model, self.scheme
        am, af, beta, gamma = scheme.alpha_m, scheme.alpha_f, scheme.beta, scheme.gamma
        position0, rotation0, v0, a0, vdot0 = self._unpack(state)
        t1 = state.time + h
        prescribed = self.supports.at(t1)
        factors = model.loads.factors(t1)
        fixed, free = model.fixed, model.free
        base = h * v0 + h * h * (0.5 - beta) * a0  # Delta at a_n+1 = 0
        c_v, c_a = gamma / (beta * h), (1.0 - am) / ((1.0 - af) * beta * h * h)

        def kinematics_of(z: np.ndarray):
            increment = np.zeros(6 * model.node_count)
            increment[free] = z
            increment = increment.reshape(-1, 6)
            a1 = (increment - base) / (beta * h * h)
            v1 = v0 + h * ((1.0 - gamma) * a0 + gamma * a1)
            vdot1 = ((1.0 - am) * a1 + am * a0 - af * vdot0) / (1.0 - af)
            position, rotation = self.supports.impose(
                prescribed, position0 + increment[:, :3], exp_map(increment[:, 3:]) @ rotation0)
            v1 = np.where(fixed, prescribed.velocity, v1)
            vdot1 = np.where(fixed, prescribed.acceleration, vdot1)
            a1 = np.where(fixed, prescribed.acceleration, a1)
            return increment, position, rotation, v1, vdot1, a1

        def evaluate(z: np.ndarray) -> _StepLinearization:
            increment, position, rotation, v1, vdot1, _ = kinematics_of(z)
            evaluation = model.evaluate(position, rotation, factors, velocity=v1,
                                        acceleration=vdot1)
            return _StepLinearization(self, evaluation, increment, (c_v, c_a))

        predicted_a = (vdot0 - am * a0) / (1.0 - am)  # vdot_n+1 = vdot_n
        start = (base + h * h * beta * predicted_a).reshape(-1)[free]
        outcome = newton(evaluate, start, move=lambda z, u, s: z + s * u, solver=self._linear,
                         weights=model.weights, update_weights=model.update_weights,
                         increment=lambda z: float(np.linalg.norm(model.update_weights * z)),
                         rounding=model.rounding,
                         tolerance=self.solver.tolerance, iterations=self.solver.iterations,
                         damped=False, stale_updates=STALE_UPDATES)
        self.iteration_count += outcome.iterations
        if not outcome.converged:
            return None, outcome.reason
        increment, position, rotation, v1, vdot1, a1 = kinematics_of(outcome.point)
        work = state.work + self._work(state, factors, position, rotation, increment)
        return self._pack(t1, position, rotation, v1, a1, vdot1, work), ""

    def _work(self, state: State, factors, position, rotation, increment) -> float:
        """The loads' work over a step: gravity's exactly, the others trapezoidal."""
        model = self.model
        position0, rotation0 = self._unpack(state)[:2]
        start_factors = model.loads.factors(state.time)
        work = (model.gravity_energy(position0, rotation0, start_factors)
                - model.gravity_energy(position, rotation, factors))
        load0, _ = model.loads.nodal(start_factors, rotation0, tangent=False)
        load1, _ = model.loads.nodal(factors, rotation, tangent=False)
        mean = 0.5 * (load0 + load1).reshape(-1)[model.free]
        return work + float(mean @ increment.reshape(-1)[model.free])

    # -- what a state looks like ----------------------------------------------------------
    def positions(self, state: State) -> np.ndarray:
        """(N, 3) world node positions, m."""
        return self.rest + state.q.reshape(-1, 6)[:, :3]

    def rotations(self, state: State) -> np.ndarray:
        """(N, 3) rotation vectors of the node frames, rad."""
        return state.q.reshape(-1, 6)[:, 3:].copy()

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) node velocities, m/s."""
        return state.q_dot.reshape(-1, 6)[:, :3].copy()

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        return self.positions(state), (self.velocities(state) if with_velocity else None)

    def kinetic_energy(self, state: State) -> float:
        return self.model.kinetic_energy(self.positions(state), state.q_dot.reshape(-1, 6))

    def strain_energy(self, state: State) -> float:
        return self.model.strain_energy(self.positions(state),
                                        exp_map(state.q.reshape(-1, 6)[:, 3:]))

    def gravity_energy(self, state: State) -> float:
        """Gravity's exact potential (J) relative to the rest state, at the state's time."""
        return self.model.gravity_energy(self.positions(state),
                                         exp_map(state.q.reshape(-1, 6)[:, 3:]),
                                         self.model.loads.factors(state.time))

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        """E(t) (J): a generous bound on the energy the loads and supports can give by
        time t: the largest loads (forces F, moments C, weight m |g|) over twice the
        structure's size plus what they give a free part (F t)^2 / (2 m), the moments
        over two turns and the support's speeds, and the kinetic energy of the support's
        fastest motion."""
        model = self.model
        loads = model.loads
        total_mass = float(np.sum(model.props.line_density * model.props.rest_length))
        weight = total_mass * float(np.linalg.norm(loads.gravity))
        values = np.concatenate([loads.world_values.reshape(-1, 6),
                                 loads.follower_values.reshape(-1, 6)])
        force = weight + float(np.sum(np.linalg.norm(values[:, :3], axis=1)))
        moment = float(np.sum(np.linalg.norm(values[:, 3:], axis=1)))
        size = float(np.linalg.norm(np.ptp(self.rest, axis=0)))
        speed = turn_rate = 0.0
        if self.supports.moving:
            for t in np.linspace(0.0, duration, 65):
                prescribed = self.supports.at(t)
                speed = max(speed, float(np.abs(prescribed.velocity[:, :3]).max()))
                turn_rate = max(turn_rate, float(np.abs(prescribed.velocity[:, 3:]).max()))
        support = total_mass * (speed + turn_rate * size) ** 2

        def scale(t: float) -> float:
            reach = 2.0 * size + (speed + turn_rate * size) * t
            return (force * reach + (force * t) ** 2 / (2.0 * total_mass)
                    + moment * (4.0 * np.pi + turn_rate * t) + support)

        return scale


def stepper_for_model(model) -> NonlinearFullStepper:
    """The stepper of a run's ``rodsim.methods.base.Model``: its graph, its loads as given
    (``Model.loads``), the graph's fixed DOFs, damping, dt, solver settings and the
    support's motion (``Model.forcing.motion``), in the world frame."""
    from rodsim.fem.assembly import fixed_dof_mask

    if model.graph is None or model.loads is None:
        raise ValueError("nonlinear_full needs the model's graph and loads")
    return NonlinearFullStepper(model.graph, loads=model.loads,
                                fixed_dof=fixed_dof_mask(model.graph), damping=model.damping,
                                dt=model.dt, solver=model.solver, motion=model.forcing.motion,
                                initial_pose=model.initial_pose, handles=model.handles)

