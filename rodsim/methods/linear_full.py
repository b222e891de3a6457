"""``linear_full``: every free DOF of the linear finite element model, the unreduced baseline.

M u'' + C u' + K u = F(t) on the free DOFs, stepped by generalized-alpha
(``solver.spectral_radius``; Newmark's average acceleration at 1). Follower loads act in
the rest orientation of the nodes (small deformation). With a moving support the run is
in the body's frame with its inertial loads. Its Coriolis force is a gyroscopic damping
matrix sum_j omega_b,j (M T_j + T_j M) (T_j v = e_j x v on the translations: the skew
part of 2 M T(omega_b), so it does no work, as ``supports.coriolis_matrices``) and the
first-order stiffness of its Euler and centrifugal loads, sum_k c_k (K_G,k - S_k)
(``rodsim.scene.spin_stiffness``), is added to K, both implicit at t + dt: solved with
the last factorization of the Newmark matrix by iterative refinement when omega_b or c_k
have changed since (refactorized when that takes over REFACTOR solves). Both were
explicit (the Coriolis force at the step's start velocity, the stiffness at the
extrapolated displacement) up to the rigid-support branch: a slanted paper rod spinning
about its own axis, whose rounding errors should stay rounding errors, was 36 m off its
axis after 1,000 steps of 1/30 s at 0.5 turn/s (the explicit Coriolis force) and 1.5e-7
m at 2 turns/s, above its first critical speed (the explicit centrifugal softening),
against 2e-16 m now (tests/test_support_rigid.py). On the Southwell scene: within 0.1%
of Rayleigh-Ritz at 0.5 and 2 omega_1, flapwise and lagwise (-58% flapwise at 2 omega_1
without the stiffness). ``work`` is the trapezoidal sum of the loads' work, exact for
Newmark (spectral radius 1) and approximate otherwise.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rodsim.methods.base import Model, State, modal_energy_scale, modal_slices
from rodsim.methods.integrators import NewmarkIntegrator
from rodsim.scene.loads import DOF_PER_NODE

REFACTOR = 20  # refinement solves a step may take before the next refactorizes


class FullStepper:
    """``linear_full``: all free DOFs, generalized-alpha (Newmark for spectral radius 1)."""

    method = "linear_full"
    kernels = "numpy"  # scipy.sparse (``methods.registry``)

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
        self.damping = damping
        self.integrator = None  # with a moving support: factorized by ``_factorize``
        if model.forcing.motion is None:
            self.integrator = NewmarkIntegrator(
                mass=mass, damping=damping, stiffness=stiffness, dt=model.dt,
                spectral_radius=model.solver.spectral_radius)
        self._coriolis = None  # (3,) sparse skew matrices, with a moving support
        self._omega_key = self._matrices = None  # the support's (C, K) and their key
        self._factored = None  # the (C, K) the integrator factorized
        self._refinements_ok = True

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
        self._phi = modal_slices(model.basis)[0]
        self.spin_stiffness = None  # (12,) the support's first-order stiffness matrices
        if forcing.motion is not None:
            self._coriolis = _coriolis_matrices(mass, node_count, free)
        if forcing.motion is not None and model.graph is not None:
            from rodsim.scene.spin_stiffness import full_spin_stiffness
            from rodsim.scene.supports import INERTIAL_PATTERN_COUNT

            full = full_spin_stiffness(model.graph, model.mass,
                                       forcing.world_values[-INERTIAL_PATTERN_COUNT:],
                                       model.basis.fixed_dof)
            if full is not None:
                self.spin_stiffness = [matrix.tocsr()[free][:, free] for matrix in full]
        self._spin_now = None  # this step's sum_k c_k (K_G,k - S_k), for ``work``

    def _support_matrices(self, t: float):
        """(C, K) with the support's Coriolis matrix of omega_b(t) and first-order stiffness
        sum_k c_k(t) (K_G,k - S_k) added (rebuilt when they change beyond rounding; a
        steady spin's Q^T omega wobbles in the last bits), and sets ``_spin_now``."""
        from rodsim.scene.spin_stiffness import COUNT, FIRST
        from rodsim.scene.supports import INERTIAL_PATTERN_COUNT

        omega = self.forcing.body_angular_velocity(t)
        world_c = self.forcing.coefficients(t)[0]
        inertial = world_c[world_c.size - INERTIAL_PATTERN_COUNT + FIRST:][:COUNT]
        key = np.concatenate([omega, inertial])
        old = self._omega_key
        if old is None or np.abs(key - old).max() > 1e-13 * max(1.0, np.abs(old).max()):
            damping = self.damping + sum(w * g for w, g in zip(omega, self._coriolis,
                                                                strict=True))
            stiffness, self._spin_now = self.stiffness, None
            if self.spin_stiffness is not None:
                self._spin_now = sum(c * k for c, k in zip(inertial, self.spin_stiffness,
                                                           strict=True))
                stiffness = stiffness + self._spin_now
            self._matrices, self._omega_key = (damping.tocsr(), stiffness.tocsr()), key
        return self._matrices

    def _factorize(self, matrices) -> None:
        damping, stiffness = matrices
        self.integrator = NewmarkIntegrator(
            mass=self.mass, damping=damping, stiffness=stiffness, dt=self.dt,
            spectral_radius=self.model.solver.spectral_radius)
        self._factored = matrices

    def _step(self, state: State, force: np.ndarray, t1: float):
        """Generalized-alpha with the support's matrices at t1, implicit: solved with the
        last factorization by iterative refinement (a few solves: the change of omega_b
        over a few steps is small against the mass term), refactorized when that took
        over REFACTOR solves or failed (at once for the 12-node rod, rarely on a mesh)."""
        args = (state.q, state.q_dot, state.q_ddot, state.force, force)
        if self._coriolis is None:
            return self.integrator.step(*args)
        matrices = self._support_matrices(t1)
        if self._factored is matrices:
            return self.integrator.step(*args)
        if self._factored is not None and self._refinements_ok:
            result = self.integrator.step(*args, damping=matrices[0], stiffness=matrices[1])
            refinements = self.integrator.refinements
            if refinements:
                self._refinements_ok = refinements <= REFACTOR
                return result
        self._factorize(matrices)
        self._refinements_ok = True
        return self.integrator.step(*args)

    def _force(self, t: float) -> np.ndarray:
        """The load at t (a moving support's Coriolis force and first-order stiffness are
        the integrator's: ``_step``)."""
        world_c, node_c = self.forcing.coefficients(t)
        return world_c @ self.world_dense + node_c @ self.node_dense

    def initial_state(self, velocity: np.ndarray) -> State:
        """At rest shape with world DOF velocities (N, 6) (with a moving support: relative
        to its frame once turned, ``supports.support_frame_velocity``)."""
        from rodsim.scene.supports import support_frame_velocity

        velocity = support_frame_velocity(self.forcing, self.rest, velocity)
        v = velocity.ravel()[self.free].copy()
        u = np.zeros_like(v)
        force = self._force(0.0)
        if self._coriolis is not None:
            self._factorize(self._support_matrices(0.0))
        return State(time=0.0, q=u, q_dot=v, force=force,
                     q_ddot=self.integrator.acceleration(u, v, force))

    def step(self, state: State) -> State:
        t1 = state.time + self.dt
        force = self._force(t1)
        u1, v1, a1 = self._step(state, force, t1)
        work = state.work + 0.5 * float((state.force + force) @ (u1 - state.q))
        if self._spin_now is not None:  # the work of the support's stiffness force
            work -= 0.5 * float((self._spin_now @ (state.q + u1)) @ (u1 - state.q))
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
        return modal_energy_scale(self._phi, self.forcing, self.model.basis.eigenvalue, duration)



def _coriolis_matrices(mass, node_count: int, free: np.ndarray) -> list:
    """(3,) sparse (n_free, n_free) M T_j + T_j M: 2 omega_j times them summed is the skew
    part of the Coriolis operator 2 M T(omega) (T_j: v -> e_j x v on each node's
    translations, skew, so (M T_j)^T = -T_j M)."""
    import scipy.sparse as sp

    eye = np.eye(3)
    result = []
    for j in range(3):
        block = np.zeros((DOF_PER_NODE, DOF_PER_NODE))
        block[:3, :3] = np.cross(eye[j], eye).T  # block @ v = e_j x v
        turn = sp.kron(sp.identity(node_count, format="csr"), sp.csr_matrix(block),
                       format="csr")[free][:, free]
        result.append((mass @ turn + turn @ mass).tocsr())
    return result
