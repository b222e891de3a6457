"""``modal_exact``: reduced dynamics on the rotation-strain map with the full model's forces.

Coordinates q (k,) (sqrt(kg) m: the Ritz modes of ``basis``, M_r = I at rest) give node
positions and rotations through ``stitch.StitchMap``, X(q). The equations of motion are
Kane's (d'Alembert's projected on the map), exact for a holonomic map:

    J(q)^T r(X(q), J q', J q'' + J' q') = 0,        J = dX/dq (N, 6, k),

r (N, 6) the residual of ``nonlinear_full``'s model: its exact corotational elastic
forces, gravity on the deformed elements, nodal and follower loads, the exact inertial
forces of the elements (mass, rotary inertia, gyroscopic terms) and its frame-indifferent
Rayleigh damping. So the reduced system is the full one restricted to the map: energy
consistent (no energy enters that the full model's forces would not give), with a rigid
motion of a free part exact (a uniform rotation field, ``stitch``; below a whole turn,
see below).

Time: generalized-alpha (Chung and Hulbert 1993) in q, the scenario's
``solver.spectral_radius`` rho, the equations held at t_n+1 with the true accelerations
(the form ``nonlinear_full`` uses):

    q_n+1 = q_n + h q'_n + h^2 (1/2 - beta) a_n + h^2 beta a_n+1,
    q'_n+1 = q'_n + h (1 - gamma) a_n + h gamma a_n+1,
    (1 - alpha_m) a_n+1 + alpha_m a_n = (1 - alpha_f) q''_n+1 + alpha_f q''_n.

Newton on q_n+1 (k unknowns, a dense k x k solve). The matrix is J^T (K_t + c_v C +
c_a M) J from the full model's element blocks, and where that is not enough it also holds
the map's change, by one-sided differences along the k coordinates: of J^T at fixed
forces (the reduction's reactions, large under large loads) and of the node velocities J
q' and accelerations J q'' + J' q' at fixed q', q'' (a stiff coordinate turns nodes
fast), and the quadratic J' q' along q' (central differences, exact): the residual's
exact derivative (measured on the square frame: spectral radius of I - A^-1 dR/dq 1.8e-8
with it, 0.05 without). It costs about 5 k map evaluations, so it is built only when a
new matrix without it shrank the residual by less than ``REFRESH`` (``map_change``:
always); the paper rod under a sudden tip load P L^2 / EI = 10 converged by factors of
0.2 to 0.4 an update without it and split 254 of 300 steps, none with it. A matrix is
built where there is none (the start, a split step) and again when an update shrinks the
residual by less than ``REFRESH``; in between it takes Broyden's rank-one corrections,
and the next step starts from it (``State.solver_matrix``, so that a resumed run repeats
the uninterrupted one). The predictor is q''_n+1 = q''_n, held back by 1 / (1 + beta h^2
lambda_j) on each Ritz coordinate j: a stiff coordinate (omega h >> 1) would otherwise
overshoot its static response by h^2 beta omega^2 (the rod clamped at both ends under a
sudden 98 m/s^2: residual 5.7e3 instead of 2.0e2 at the start, and the first step split).
A trial that turns an element past the full model's rotation limit or is not finite is
halved (at most ``LINE_SEARCH`` times). A step that does not converge in
``NEWTON_FACTOR`` times ``solver.iterations`` updates is split in halves down to dt /
2^``integrators.MAX_SPLIT``, then refused with a ``SimulationError`` naming the step.

Node rotations are the rotation vectors w = W q: exact at any angle below a whole turn,
but J_l(w) is singular at |w| = 2 pi, so a run whose node turns past ``TURN_LIMIT``
(a free part's whole turn, a twist of one turn) stops with a ``SimulationError`` saying
so (a body frame per part would lift this; not done yet).

Refused before the start (``InputError``, naming the key): moving supports (``support``:
the inertial terms of a moving frame are not in yet), a per-component modes file
(``modes``), graphs with more than ``MAX_CORRECTORS`` / 3 independent loops
(``geometry``: the correctors would outnumber the modes by far; cgal_dino has 7,807),
partial position fixes (``constraints``: a node with one or two position
DOFs fixed: the stitch holds a node's position whole or not at all).

Measured (``pipelines/exact_loops.py`` on the report's loop scenes: dt = 1/30 s, mass
damping 2/s, 10 s, against the report's ``nonlinear_full`` runs; settled largest node
error over U, the reference's largest displacement / RMS over time of each frame's
largest error over U; modal_warping's from the report's own comparison; shared 2-core
machine):

    scene                          modal_exact       k    ms/step   modal_warping
    square frame, 2.45 m/s^2       0.31% / 0.31%     14   20        8.8% / 9.0%
    square frame, 9.8              0.77% / 1.2%      14   110       40% / 41%
    clamped at both ends, 9.8      0.01% / 2.5%      13   23        32% / 35%
    clamped at both ends, 98       0.27% / 2.0%      13   30        287% / 288%
    lattice (165 loops)            refused: k would be 506 (495 correctors); 45 steps
                                   did not end in 7 minutes (> 9 s a step), the 300
                                   steps not in 26 CPU minutes                0.58% / 9.6%
    cgal_dino 0.098, 0.98          refused (7,807 loops)          6.4% / 3.3%, 45% / 20%
    helix on the swinging sphere   refused (moving support)       1.5% / 9.0%

(k counts columns before the Ritz step: modes + static shapes + correctors; the frame at
9.8, folded from its corner, splits 14 of its 300 steps, the others none.) The paper
rod (32 nodes, k = 9) at the report's seven loads, settled tip against the elastica:
4.4e-5, 9.6e-5, 1.7e-4 L at 4.9, 9.8, 19.6 m/s^2, 1.4e-5, 4.8e-5, 8.5e-5, 1.3e-4 L at
sudden tip loads P L^2 / EI = 1, 2, 5, 10; 15 to 31 ms a step, 3.6 to 4.6 updates, no
split. The RMS of
the clamped rod is its sudden load's first swings (14% at 0.13 s, below 2% from 0.6 s
on): its first mode (8.9 Hz) is far under-resolved at dt = 1/30 (omega h = 1.9), where
the two models' numerical damping differs.

State (``rodsim.methods.base.State``): ``q``, ``q_dot`` the reduced coordinates and rates,
``q_ddot`` the algorithmic acceleration a, ``force`` the true acceleration q''; ``work``:
gravity's exactly, the other loads by the trapezoidal rule.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rodsim.errors import InputError, SimulationError
from rodsim.methods.base import Model, State
from rodsim.methods.exact.basis import build_basis, closing_edges
from rodsim.methods.exact.stitch import LocalPose
from rodsim.methods.integrators import advance_in_halves
from rodsim.methods.nonlinear_full.element import RotationLimitError
from rodsim.methods.nonlinear_full.model import NonlinearModel
from rodsim.methods.nonlinear_full.stepper import GeneralizedAlpha, WorldForcing
from rodsim.rotations import log_map

METHOD = "modal_exact"
REFRESH = 0.1  # a new Newton matrix when an update shrinks the residual less than this
# Loop coordinates a graph may have: the lattice's 165 loops (495) cost > 9 s a step.
MAX_CORRECTORS = 300
TURN_LIMIT = 1.9 * np.pi  # rad: J_l(w) is singular at |w| = 2 pi (module docstring)
LINE_SEARCH = 6  # halvings of a Newton update that fails to evaluate
DIFFERENCE = 1e-6  # the transpose's differences, in units of the structure's size
NEWTON_FACTOR = 2  # updates a step: this times solver.iterations


def refuse(model: Model) -> None:
    """Raise ``InputError`` (naming the key) for what ``modal_exact`` cannot take yet."""
    if model.graph is None or model.loads is None:
        raise ValueError(f"{METHOD} needs the model's graph and loads")
    if model.basis is None:
        raise InputError(f"method {METHOD} needs the graph's modes: give --modes MODES.h5")
    if getattr(model.basis, "node_component", None) is not None:
        raise InputError(f"modes: method {METHOD} needs one modes file for the whole graph, "
                         "not per-component modes; recompute them without components")
    if model.forcing.motion is not None:
        raise InputError(f"support: method {METHOD} does not take moving supports yet; "
                         "use nonlinear_full or modal_warping")
    fixed = np.asarray(model.basis.fixed_dof, dtype=bool)
    loops = closing_edges(model.graph, fixed[:, :3].all(axis=1)).size
    if 3 * loops > MAX_CORRECTORS:
        raise InputError(f"geometry: method {METHOD} adds 3 coordinates per independent loop "
                         f"and this graph has {loops} ({3 * loops} > {MAX_CORRECTORS}): not "
                         "at modal cost yet; use modal_warping or nonlinear_full")
    position_fixed = fixed[:, :3].sum(axis=1)
    partial = np.flatnonzero((position_fixed > 0) & (position_fixed < 3))
    if partial.size:
        raise InputError(f"constraints: method {METHOD} holds a node's position whole or "
                         f"not at all; node {int(partial[0])} has {int(position_fixed[partial[0]])}"
                         " of 3 position DOFs fixed (fix all or none, or use nonlinear_full)")


class ExactStepper:
    """The ``modal_exact`` stepper for ``rodsim.simulate.simulate`` (module docstring).

    Attributes beyond the protocol: ``basis`` (``basis.ReducedBasis``), ``map``
    (``stitch.StitchMap``), ``full`` (the ``NonlinearModel`` whose forces it uses),
    ``mode_count`` (k), ``split_steps``."""

    method = METHOD
    kernels = "numpy"
    reuse = True  # a step starts from the last step's Newton matrix
    broyden = True  # rank-one updates of the Newton matrix within a step
    map_change = False  # the map's change in every Newton matrix (module docstring)
    trace: list | None = None  # a list: (t_n, h, |update|, |residual|) of every update

    def __init__(self, model: Model) -> None:
        refuse(model)
        graph = model.graph
        fixed = np.asarray(model.basis.fixed_dof, dtype=bool)
        self.full = NonlinearModel(graph, loads=model.loads, fixed_dof=fixed,
                                   damping=model.damping)
        modes = np.ascontiguousarray(np.moveaxis(model.basis.shape, 0, -1))
        self.basis, self.map = build_basis(graph, modes, model.basis.eigenvalue,
                                           model.loads, fixed)
        self.mode_count = self.basis.fields.count
        self.dt = float(model.dt)
        self.solver = model.solver
        self.scheme = GeneralizedAlpha.from_spectral_radius(self.solver.spectral_radius)
        self.rest = self.full.rest
        self.mass = model.mass
        loads = model.loads
        self.forcing = WorldForcing(motion=None, gravity=loads.gravity,
                                    gravity_profile=loads.gravity_profile,
                                    gravity_load=loads.gravity_load)
        self.total_mass = float(np.sum(self.full.props.line_density
                                       * self.full.props.rest_length))
        size = float(np.linalg.norm(np.ptp(self.rest, axis=0)))
        self.size = size
        self.q_scale = size * np.sqrt(self.total_mass)  # q of a displacement of ~ size
        self.iteration_count = 0
        self.unconverged_steps = 0  # always 0: an unconverged step is refused
        self.split_steps = 0
        self.matrix_count = 0  # Newton matrices built
        self._poses: dict[bytes, LocalPose] = {}

    # -- the map and the reduced residual ---------------------------------------------------
    def pose(self, q: np.ndarray) -> LocalPose:
        key = q.tobytes()
        pose = self._poses.get(key)
        if pose is None:
            if len(self._poses) > 8:
                self._poses.clear()
            pose = self._poses[key] = self.map.pose(np.array(q, dtype=np.float64))
        return pose

    def _evaluate(self, factors, q, v, vdot):
        """(pose, the full model's evaluation, J^T r (k,)) at coordinates, rates and
        accelerations (k,)."""
        pose = self.pose(q)
        velocity = self.map.apply(pose, v)
        acceleration = self.map.apply(pose, vdot) + self.map.curvature(pose, v)
        evaluation = self.full.evaluate(pose.position, pose.rotation, factors,
                                        velocity=velocity, acceleration=acceleration)
        return pose, evaluation, self.map.transpose(pose, evaluation.residual)

    def _matrix(self, pose: LocalPose, evaluation, c_v: float | None, c_a: float, *,
                rates: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """(k, k) the Newton matrix of the module docstring at the rates ``rates`` (q',
        q'') (k,); None: without the map's change (the slope c_a J^T M J alone when
        c_v is None too)."""
        jac = self.map.jacobian(pose)
        edges = self.full.props.edge_nodes
        je = np.concatenate([jac[edges[:, 0]], jac[edges[:, 1]]], axis=1)  # (E, 12, k)
        blocks = evaluation.blocks
        if c_v is None:
            element = c_a * blocks["mass"]
        else:
            element = blocks["config"] + c_v * blocks["velocity"] + c_a * blocks["mass"]
        matrix = np.einsum("eak,eal->kl", je, element @ je)
        if c_v is not None and blocks["follower"] is not None:
            jn = jac[self.full.loads.follower_nodes]
            matrix += np.einsum("nak,nal->kl", jn, blocks["follower"] @ jn)
        if rates is None:
            return matrix
        # The map's change along each coordinate, by one-sided differences: J^T at fixed
        # forces (the reduction's reactions) and the node velocities J q' and
        # accelerations J q'' + J' q' at fixed q', q'' (large: a stiff coordinate turns
        # the nodes fast, so J changes fast along it).
        v, vdot = rates
        residual = evaluation.residual
        base = self.map.transpose(pose, residual)
        velocity = self.map.apply(pose, v)
        acceleration = self.map.apply(pose, vdot) + self.map.curvature(pose, v)
        step = DIFFERENCE * self.q_scale
        k = pose.q.size
        d_velocity = np.empty((self.rest.shape[0], 6, k))
        d_acceleration = np.empty_like(d_velocity)
        d_rate = np.empty_like(d_velocity)  # of J' q' along q' (c_v times): 2 B(q', e)
        size = float(np.linalg.norm(v)) + 1e-3 * self.q_scale  # exact: J' q' is quadratic
        for column in range(k):
            push = np.zeros(k)
            push[column] = size
            d_rate[:, :, column] = (self.map.curvature(pose, v + push)
                                    - self.map.curvature(pose, v - push)) / (2.0 * size)
            moved = pose.q.copy()
            moved[column] += step
            other = self.map.pose(moved)
            matrix[:, column] += (self.map.transpose(other, residual) - base) / step
            d_velocity[:, :, column] = (self.map.apply(other, v) - velocity) / step
            d_acceleration[:, :, column] = (self.map.apply(other, vdot)
                                            + self.map.curvature(other, v)
                                            - acceleration) / step
        d_ve = np.concatenate([d_velocity[edges[:, 0]], d_velocity[edges[:, 1]]], axis=1)
        d_acceleration += c_v * d_rate
        d_ae = np.concatenate([d_acceleration[edges[:, 0]], d_acceleration[edges[:, 1]]],
                              axis=1)
        return matrix + np.einsum("eak,eal->kl", je, blocks["velocity"] @ d_ve
                                  + blocks["mass"] @ d_ae)

    # -- state --------------------------------------------------------------------------------
    def initial_state(self, velocity: np.ndarray) -> State:
        """The rest state with the M-weighted fit of node velocities (N, 6) (m/s, rad/s;
        fixed DOFs ignored) and the consistent accelerations (linear in them: the slope is
        J^T M J)."""
        k = self.mode_count
        q = np.zeros(k)
        pose = self.pose(q)
        flat = self.map.jacobian(pose).reshape(-1, k)
        given = np.where(self.full.fixed, 0.0, np.asarray(velocity, dtype=np.float64))
        q_dot = flat.T @ (self.mass @ given.reshape(-1))  # M_r = I at rest
        factors = self.full.loads.factors(0.0)
        _, evaluation, residual = self._evaluate(factors, q, q_dot, np.zeros(k))
        mass = self._matrix(pose, evaluation, None, 1.0)
        acceleration = np.linalg.solve(mass, -residual)
        return State(time=0.0, q=q, q_dot=q_dot, q_ddot=acceleration.copy(),
                     force=acceleration.copy(), work=0.0)

    def step(self, state: State) -> State:
        """The state one step (dt) later; ``SimulationError`` if it cannot be solved."""
        number = int(round(state.time / self.dt)) + 1
        result = self._advance(state, number)
        angle = np.linalg.norm(self.pose(result.q).w, axis=1)
        if angle.max() > TURN_LIMIT:
            node = int(np.argmax(angle))
            raise SimulationError(
                f"{METHOD}: step {number} (t = {result.time:.6g} s): node {node} turned "
                f"{angle[node]:.4g} rad from rest, near the rotation-vector coordinates' "
                "singularity at 2 pi (a part turning a whole turn or more, or a twist of a "
                "turn, is not in this method yet); use nonlinear_full")
        return result

    def _advance(self, state: State, number: int) -> State:
        """Step ``number`` from ``state``, in halves where Newton fails (``integrators``)."""
        return advance_in_halves(
            self._attempt, state, state.time, state.time + self.dt, number=number, dt=self.dt,
            method=METHOD, advice="use nonlinear_full",
            on_split=self._count_split)

    def _count_split(self) -> None:
        self.split_steps += 1

    def _attempt(self, state: State, h: float) -> tuple[State | None, str]:
        s = self.scheme
        am, af, beta, gamma = s.alpha_m, s.alpha_f, s.beta, s.gamma
        q0, v0, a0, vdot0 = state.q, state.q_dot, state.q_ddot, state.force
        t1 = state.time + h
        factors = self.full.loads.factors(t1)
        base = q0 + h * v0 + h * h * (0.5 - beta) * a0
        c_v, c_a = gamma / (beta * h), (1.0 - am) / ((1.0 - af) * beta * h * h)

        def kinematics(q1):
            a1 = (q1 - base) / (beta * h * h)
            v1 = v0 + h * ((1.0 - gamma) * a0 + gamma * a1)
            vdot1 = ((1.0 - am) * a1 + am * a0 - af * vdot0) / (1.0 - af)
            return v1, a1, vdot1

        def evaluate(q1):
            v1, _, vdot1 = kinematics(q1)
            return self._evaluate(factors, q1, v1, vdot1)

        # Predictor: q''_n+1 = q''_n, held back on the stiff coordinates (docstring).
        held = 1.0 / (1.0 + beta * h * h * np.maximum(self.basis.eigenvalue, 0.0))
        q1 = base + h * h * beta * held * (vdot0 - am * a0) / (1.0 - am)
        try:
            current = evaluate(q1)
        except RotationLimitError as error:
            return None, str(error)
        floor = 1e-13 * self.q_scale  # an update this small is rounding
        iterations = NEWTON_FACTOR * self.solver.iterations
        reason = f"no convergence in {iterations} updates"
        # A whole step starts from the last whole step's matrix (carried in the state, so
        # that a resumed run repeats the uninterrupted one); a split step builds its own.
        whole = abs(h - self.dt) <= 1e-9 * self.dt
        matrix = state.solver_matrix if whole and self.reuse else None
        exact, fresh = self.map_change, False
        for _ in range(iterations):
            self.iteration_count += 1
            pose, evaluation, residual = current
            if matrix is None:
                self.matrix_count += 1
                v1, _, vdot1 = kinematics(q1)
                matrix = self._matrix(pose, evaluation, c_v, c_a,
                                      rates=(v1, vdot1) if exact else None)
                fresh = True
            update = -np.linalg.solve(matrix, residual)
            size = float(np.linalg.norm(update))
            if self.trace is not None:
                self.trace.append((state.time, h, size, float(np.linalg.norm(residual))))
            if not np.isfinite(size):
                return None, "the Newton update is not finite"
            if size <= self.solver.tolerance * float(np.linalg.norm(q1 - q0)) + floor:
                q1 = q1 + update
                v1, a1, vdot1 = kinematics(q1)
                work = state.work + self._work(state, q1, factors)
                return State(time=t1, q=q1, q_dot=v1, q_ddot=a1, force=vdot1, work=work,
                             solver_matrix=matrix if whole else None), ""
            fraction, trial = 1.0, None
            for _ in range(LINE_SEARCH + 1):
                try:
                    trial = evaluate(q1 + fraction * update)
                    if np.all(np.isfinite(trial[2])):
                        break
                except RotationLimitError as error:
                    reason = str(error)
                trial, fraction = None, 0.5 * fraction
            if trial is None:
                return None, f"a shortened Newton update still fails ({reason})"
            taken = fraction * update
            q1 = q1 + taken
            slow = (float(np.linalg.norm(trial[2]))
                    > REFRESH * float(np.linalg.norm(residual)))
            if slow:
                # far from the last matrix's point: a new one; the exact one when even
                # a new matrix without the map's change was that slow
                exact, matrix = exact or fresh, None
            elif self.broyden:  # else it learns the change along the update
                change = trial[2] - residual - matrix @ taken
                matrix = matrix + np.outer(change, taken) / float(taken @ taken)
                fresh = False
            current = trial
        return None, reason

    def _work(self, state: State, q1: np.ndarray, factors) -> float:
        """The loads' work over a step: gravity's exactly, the others trapezoidal."""
        full = self.full
        pose0, pose1 = self.pose(state.q), self.pose(q1)
        start = full.loads.factors(state.time)
        work = (full.gravity_energy(pose0.position, pose0.rotation, start)
                - full.gravity_energy(pose1.position, pose1.rotation, factors))
        load0, _ = full.loads.nodal(start, pose0.rotation, tangent=False)
        load1, _ = full.loads.nodal(factors, pose1.rotation, tangent=False)
        increment = np.concatenate([pose1.position - pose0.position,
                                    log_map(pose1.rotation @ np.swapaxes(pose0.rotation,
                                                                         1, 2))], axis=1)
        mean = np.where(full.fixed, 0.0, 0.5 * (load0 + load1))
        return work + float(np.sum(mean * increment))

    # -- what a state looks like --------------------------------------------------------------
    def positions(self, state: State) -> np.ndarray:
        """(N, 3) node positions, m."""
        return self.pose(state.q).position

    def rotations(self, state: State) -> np.ndarray:
        """(N, 3) rotation vectors of the node frames (W q, continuous in time), rad."""
        return self.pose(state.q).w.copy()

    def node_velocities(self, state: State) -> np.ndarray:
        """(N, 6) node velocities and spatial angular velocities (m/s, rad/s)."""
        return self.map.apply(self.pose(state.q), state.q_dot)

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) node velocities, m/s."""
        return self.node_velocities(state)[:, :3]

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        return self.positions(state), (self.velocities(state) if with_velocity else None)

    def kinetic_energy(self, state: State) -> float:
        return self.full.kinetic_energy(self.positions(state), self.node_velocities(state))

    def strain_energy(self, state: State) -> float:
        pose = self.pose(state.q)
        return self.full.strain_energy(pose.position, pose.rotation)

    def gravity_energy(self, state: State) -> float:
        """Gravity's exact potential (J) relative to the rest state, at the state's time."""
        pose = self.pose(state.q)
        return self.full.gravity_energy(pose.position, pose.rotation,
                                        self.full.loads.factors(state.time))

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        """E(t) (J): the largest loads (forces F, moments C, weight m |g|) over twice the
        structure's size plus what they give a free part, (F t)^2 / (2 m), and the
        moments over two turns (``nonlinear_full``'s bound without supports) plus the
        initial kinetic energy's scale, which the loop adds."""
        loads = self.full.loads
        weight = self.total_mass * float(np.linalg.norm(loads.gravity))
        values = np.concatenate([loads.world_values.reshape(-1, 6),
                                 loads.follower_values.reshape(-1, 6)])
        force = weight + float(np.sum(np.linalg.norm(values[:, :3], axis=1)))
        moment = float(np.sum(np.linalg.norm(values[:, 3:], axis=1)))
        size, mass = self.size, self.total_mass
        return lambda t: (force * 2.0 * size + (force * t) ** 2 / (2.0 * mass)
                          + moment * 4.0 * np.pi)

