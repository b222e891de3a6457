"""``linear_full``: every free DOF of the linear finite element model, the unreduced baseline.

M u'' + C u' + K u = F(t) on the free DOFs, stepped by generalized-alpha
(``solver.spectral_radius``; Newmark's average acceleration at 1). Follower loads act in
the rest orientation of the nodes (small deformation). With a moving support the run is
in the body's frame with its inertial loads, the Coriolis force -2 M (omega x v) at
the velocity of the step's start and the first-order stiffness of its Euler and
centrifugal loads, -sum_k c_k (K_G,k - S_k) u (``rodsim.scene.spin_stiffness``), at the
displacement extrapolated to the step's end (u + dt v + dt^2 a / 2: O(dt^3), explicit, so
the Newmark matrix is factorized once): on the Southwell scene within 0.1% of
Rayleigh-Ritz at 0.5 and 2 omega_1, flapwise and lagwise (-58% flapwise at 2 omega_1
without it). ``work`` is the trapezoidal sum of the loads' work,
exact for Newmark (spectral radius 1) and approximate otherwise.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rodsim.methods.base import Model, State, modal_energy_scale, modal_slices
from rodsim.methods.integrators import NewmarkIntegrator
from rodsim.scene.loads import DOF_PER_NODE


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
        self._phi = modal_slices(model.basis)[0]
        self.spin_stiffness = None  # the support's first-order stiffness: see ``_force``
        if forcing.motion is not None and model.graph is not None:
            from rodsim.scene.spin_stiffness import full_spin_stiffness
            from rodsim.scene.supports import INERTIAL_PATTERN_COUNT

            full = full_spin_stiffness(model.graph, model.mass,
                                       forcing.world_values[-INERTIAL_PATTERN_COUNT:],
                                       model.basis.fixed_dof)
            if full is not None:  # stacked (12 n_free, n_free): one product a step
                import scipy.sparse as sp

                self.spin_stiffness = sp.vstack([matrix[free][:, free] for matrix in full],
                                                format="csr")

    def _force(self, t: float, v: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """The load at t; with a moving support its Coriolis force at velocity v and its
        first-order stiffness's force -sum_k c_k (K_G,k - S_k) u at displacement u."""
        world_c, node_c = self.forcing.coefficients(t)
        force = world_c @ self.world_dense + node_c @ self.node_dense
        if self.spin_stiffness is not None and u is not None:
            from rodsim.scene.spin_stiffness import COUNT, FIRST
            from rodsim.scene.supports import INERTIAL_PATTERN_COUNT

            inertial = world_c[world_c.size - INERTIAL_PATTERN_COUNT + FIRST:][:COUNT]
            force = force - inertial @ (self.spin_stiffness @ u).reshape(COUNT, -1)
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
        """At rest shape with world DOF velocities (N, 6) (with a moving support: relative
        to its frame once turned, ``supports.support_frame_velocity``)."""
        from rodsim.scene.supports import support_frame_velocity

        velocity = support_frame_velocity(self.forcing, self.rest, velocity)
        v = velocity.ravel()[self.free].copy()
        u = np.zeros_like(v)
        force = self._force(0.0, v, u)
        return State(time=0.0, q=u, q_dot=v, force=force,
                     q_ddot=self.integrator.acceleration(u, v, force))

    def step(self, state: State) -> State:
        t1, dt = state.time + self.dt, self.dt
        # The support's stiffness at the displacement extrapolated to t1 (O(dt^3))
        predicted = state.q + dt * state.q_dot + 0.5 * dt * dt * state.q_ddot
        force = self._force(t1, state.q_dot, predicted)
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
        return modal_energy_scale(self._phi, self.forcing, self.model.basis.eigenvalue, duration)

