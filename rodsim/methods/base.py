"""What every method shares: the ``State`` of a run, the ``Model`` a stepper is bound to,
the ``Stepper`` protocol the run loop (``rodsim.simulate``) talks to, and the modal load
bound that sizes the divergence check.

A method is a class that takes a ``Model`` and offers the ``Stepper`` methods; it is
registered by name in ``rodsim.methods.registry``. Nothing here imports a method or the
run loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rodsim.config.scenario import DampingConfig, SolverConfig
from rodsim.modal.basis import ModalBasis
from rodsim.scene.loads import Forcing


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

    ``rest_position`` (N, 3) m; ``mass`` (6N, 6N), node-major: an operator (``M @ x``;
    ``mass.tocsr()`` the sparse matrix, ``fem.assembly.ElementMass``) or a sparse matrix;
    ``stiffness`` (6N, 6N) sparse, or None where the method needs no K (all but
    ``linear_full``); ``basis`` the modes (None for a method that uses none:
    ``nonlinear_full``);
    ``edge_nodes`` (E, 2), needed by ``modal_warping_edges`` only; ``graph`` (the
    ``RodGraph``), needed by ``modal_chain`` and ``nonlinear_full``; ``loads`` the
    scenario's ``LoadSet`` as given (world axes, gravity itself rather than a moving
    support's inertial patterns), needed by ``nonlinear_full``; ``initial_pose`` its
    start away from the rest shape (``initial.rotation`` or ``initial.from``), or None.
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
    loads: object = None
    initial_pose: object = None  # ``scene.initial_pose.InitialPose`` or None
    handles: tuple = ()  # ``scene.handles.Handle`` each (nonlinear_full)



class Stepper(Protocol):
    """What the run loop needs of a method bound to one ``Model``.

    Attributes: ``method`` (its name), ``dt`` (s), ``rest`` (N, 3) rest positions (m),
    ``forcing`` (the run's ``Forcing``: its gravity and support motion), and the solver
    statistics ``iteration_count`` and ``unconverged_steps``, which the loop resets and
    reads. A stepper may also offer ``plan_steps(count)``: the number of steps left, so
    that it computes none ahead past the end, and ``gravity_energy(state)``: gravity's
    exact potential (J), where the loop's default (the work of the rest state's
    consistent load) is not the method's. Positions, rotations and velocities are in
    the frame the method computes in: the support body's when ``forcing.motion`` is set
    (the loop turns them into world axes), else the world's.
    """

    method: str
    dt: float
    rest: np.ndarray
    forcing: Forcing
    iteration_count: int
    unconverged_steps: int

    def initial_state(self, velocity: np.ndarray) -> State:
        """The state at t = 0, at rest shape, with DOF velocities (N, 6) m/s, rad/s."""

    def step(self, state: State) -> State:
        """The state one step later."""

    def positions(self, state: State) -> np.ndarray:
        """(N, 3) node positions, m."""

    def rotations(self, state: State) -> np.ndarray:
        """(N, 3) rotation vectors of the node frames, rad."""

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) node velocities, m/s."""

    def positions_and_velocities(self, state: State, *, with_velocity: bool
                                 ) -> tuple[np.ndarray, np.ndarray | None]:
        """Positions and, ``with_velocity``, velocities, sharing their work."""

    def kinetic_energy(self, state: State) -> float:
        """J."""

    def strain_energy(self, state: State) -> float:
        """J."""

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        """E(t) (J) that no bounded-load run exceeds by orders of magnitude."""


def modal_slices(basis: ModalBasis):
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


def modal_energy_scale(phi, forcing: Forcing, eigenvalue: np.ndarray, duration: float):
    """E(t) (J) that no bounded-load run exceeds by orders of magnitude: twice the static
    energy of the largest loads on the elastic modes (a suddenly applied load swings to
    twice its static deflection) plus what they can give the rigid modes by time t."""
    bound = _load_bound(phi, forcing, duration)
    rigid = eigenvalue <= 1e-6 * max(float(eigenvalue.max(initial=0.0)), 1.0)
    static = 2.0 * float(np.sum(bound[~rigid] ** 2 / eigenvalue[~rigid]))
    rigid_bound = bound[rigid]
    return lambda t: static + 0.5 * float(np.sum((rigid_bound * t) ** 2))

