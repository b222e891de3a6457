"""``linear_modal``: the modes with no warping (small-deformation modal analysis).

q'' + C_q q' + Lambda q = Phi^T F(t), each mode stepped by the exact propagator of its
damped oscillator (``rodsim.methods.integrators``) with the load held at its mid-step
value; positions x = x0 + U q, rotations w = Psi q. Follower loads act in the rest
orientation of the nodes. With a moving support the modes are coupled by its Coriolis
term and by the first-order stiffness of its Euler and centrifugal loads
(``rodsim.scene.spin_stiffness``: the centrifugal softening and the geometric stiffness of
the prestress), stepped exactly by a propagator of the coupled system (cached while the
support's angular velocity and acceleration stay put). Linear in the displacement by
definition, it holds the spinning rod's frequencies to first order: on the Southwell scene
(``pipelines/southwell.py``) within 0.1% of Rayleigh-Ritz at 0.5 and 2 omega_1, flapwise
and lagwise (-12% / -58% flapwise without that stiffness).

The step is exact for the load it holds, so the modal energy balance kinetic + strain -
work = start energy - dissipated holds to rounding (``work`` sums f . (q_n+1 - q_n)).
``rodsim.methods.warping.stepper.WarpingStepper`` builds on this class.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rodsim.methods.base import Model, State, modal_energy_scale, modal_slices
from rodsim.methods.integrators import CoupledPropagator, modal_propagator
from rodsim.scene.supports import INERTIAL_PATTERN_COUNT


class LinearModalStepper:
    """``linear_modal``: the modes with no warping. See the module docstring."""

    method = "linear_modal"
    kernels = "numpy"  # the code it steps with (``methods.registry``)

    def __init__(self, model: Model) -> None:
        basis = model.basis
        self.model = model
        self.dt = model.dt
        self.eigenvalue = basis.eigenvalue
        damping = model.damping.mass + model.damping.stiffness * basis.eigenvalue
        self.propagator = modal_propagator(basis.eigenvalue, damping, model.dt)
        phi, self.translation, self.rotation = modal_slices(basis)
        self.phi = phi
        m = basis.eigenvalue.size
        # (3 N, m) views: one matrix-vector product for all nodes (a stacked (N, 3, m) @ q
        # costs ~20x more on blub_fish)
        self._translation_rows = self.translation.reshape(-1, m)
        self._rotation_rows = self.rotation.reshape(-1, m)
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
        self.spin_stiffness = None  # (12, m, m): see ``_maps``
        self._maps_key = self._maps_value = self._spin_now = None
        if forcing.motion is not None:
            from rodsim.scene.spin_stiffness import spin_stiffness
            from rodsim.scene.supports import coriolis_matrices

            mass_modes = np.asarray(model.mass @ basis.matrix)  # M Phi, shared
            self.coriolis = coriolis_matrices(mass_modes, basis.matrix)
            if model.graph is not None:
                patterns = forcing.world_values[-INERTIAL_PATTERN_COUNT:]
                self.spin_stiffness = spin_stiffness(model.graph, mass_modes, patterns,
                                                     basis.matrix, basis.fixed_dof)
        if forcing.motion is not None:
            self._coupled = CoupledPropagator(self.eigenvalue, self.propagator.damping, self.dt)
            self._coriolis_rows = self.coriolis.reshape(3, -1)  # one product a step
        a = self.propagator.transition
        self._a = (a[:, 0, 0].copy(), a[:, 0, 1].copy(), a[:, 1, 0].copy(), a[:, 1, 1].copy())
        self._b0 = self.propagator.load[:, 0].copy()
        self._b1 = self.propagator.load[:, 1].copy()
        self.unconverged_steps = 0
        self.iteration_count = 0

    # -- set-up -------------------------------------------------------------------------------
    def initial_state(self, velocity: np.ndarray) -> State:
        """State at t = 0, at rest shape, with world DOF velocities (N, 6) (relative to a
        moving support's frame once turned, ``supports.support_frame_velocity``)
        projected on the modes."""
        from rodsim.scene.supports import support_frame_velocity

        velocity = support_frame_velocity(self.forcing, self.rest, velocity)
        m = self.eigenvalue.size
        q_dot = self.model.basis.matrix.T @ (self.model.mass @ velocity.ravel())
        pose = self.model.initial_pose
        q = np.zeros(m) if pose is None else self._posed_amplitudes(pose)
        return State(time=0.0, q=q, q_dot=q_dot)

    def _posed_amplitudes(self, pose) -> np.ndarray:
        """(m,) amplitudes of a stored frame (``scene.initial_pose.InitialPose``): least
        squares on its rotations w = Psi q (the same in every modal method), refused
        (``InputError``) where the shape they give is more than 1e-6 of the structure's
        size from the frame: a frame of another basis or method."""
        from rodsim.errors import InputError
        from rodsim.rotations import log_map

        q = np.linalg.lstsq(self._rotation_rows, log_map(pose.rotation).ravel(),
                            rcond=None)[0]
        state = State(time=0.0, q=q, q_dot=np.zeros_like(q))
        size = float(np.linalg.norm(np.ptp(self.rest, axis=0))) or 1.0
        off = float(np.abs(self.positions(state) - pose.position).max())
        if not off <= 1e-6 * size:
            raise InputError(f"{pose.where}: the stored shape is {off:.3g} m from every shape "
                             f"of these {q.size} modes ({self.method}); start it with the modes "
                             "and method that made it, or with nonlinear_full")
        return q

    # -- stepping -----------------------------------------------------------------------------
    def _maps(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """With a moving support: the exact (transition (2m, 2m), load (2m, m)) of the modes
        coupled by its Coriolis term 2 sum_j omega_j G_j q' and its first-order stiffness
        ``spin_stiffness`` (the Euler and centrifugal loads' change with the displacement
        and the geometric stiffness of their prestress, ``rodsim.scene.spin_stiffness``)
        at time t, cached while the support's omega and alpha stay put; None without a
        support. Holding the Coriolis force over a step instead was measured to pump energy
        into the paper helix."""
        if self.coriolis is None:
            return None
        key, omega, stiffness = self._spin(t)
        self._spin_now = stiffness  # for ``spin_work`` of this step
        if self._maps_key != key:
            gyroscopic = 2.0 * (omega @ self._coriolis_rows).reshape(self.coriolis.shape[1:])
            self._maps_value = self._coupled.maps(gyroscopic, stiffness)
            self._maps_key = key
        return self._maps_value

    def _spin(self, t: float):
        """(cache key, body omega (3,), added modal stiffness (m, m) or None) at time t."""
        pose = self.forcing.motion.state(t)
        coefficients = pose.body_coefficients(np.zeros(3))
        omega = pose.body_angular_velocity()
        key = (*omega.tolist(), *coefficients[3:].tolist())
        stiffness = None
        if self.spin_stiffness is not None:
            count, m, _ = self.spin_stiffness.shape
            stiffness = (coefficients[3:] @ self.spin_stiffness.reshape(count, -1)).reshape(m, m)
        return key, omega, stiffness

    def spin_work(self, state: State, q1: np.ndarray) -> float:
        """The work of the added stiffness's force -S q over the step from ``state`` to
        q1 (trapezoidal), so that ``work`` stays the work of every load on the modes."""
        if self.spin_stiffness is None:
            return 0.0
        stiffness = self._spin_now  # ``_maps`` of this step's t_mid
        return -0.5 * float((stiffness @ (state.q + q1)) @ (q1 - state.q))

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
        if maps is not None:
            work += self.spin_work(state, q1)
        return State(time=state.time + self.dt, q=q1, q_dot=v1, work=work, force=force)

    # -- what a state looks like --------------------------------------------------------------
    def positions(self, state: State) -> np.ndarray:
        """(N, 3) node positions, m (in the support's frame when it moves)."""
        return self.rest + (self._translation_rows @ state.q).reshape(-1, 3)

    def rotations(self, state: State) -> np.ndarray:
        """(N, 3) rotation vectors of the node frames, rad."""
        return (self._rotation_rows @ state.q).reshape(-1, 3)

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) node velocities, m/s."""
        return (self._translation_rows @ state.q_dot).reshape(-1, 3)

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        return self.positions(state), (self.velocities(state) if with_velocity else None)

    def kinetic_energy(self, state: State) -> float:
        return 0.5 * float(state.q_dot @ state.q_dot)

    def strain_energy(self, state: State) -> float:
        return 0.5 * float(self.eigenvalue @ (state.q * state.q))

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        return modal_energy_scale(self.phi, self.forcing, self.eigenvalue, duration)

