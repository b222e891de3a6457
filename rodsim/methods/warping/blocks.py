"""Modal warping over blocked modes (``layout``): one compiled pass, or one whole step.

``blocked_pass`` evaluates at amplitudes q what is asked for (modal force and Jacobian,
positions, velocities, rotations) in one pass over the blocks (``block_pass``);
``blocked_step`` is a whole modal warping step (``block_newton``). Both need numba.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodsim.methods.compiled import HAVE_NUMBA
from rodsim.methods.warping.layout import BlockedModes, has_torque

if HAVE_NUMBA:
    from rodsim.methods.warping.block_newton import STEPS
    from rodsim.methods.warping.block_pass import PASSES

_NO_ROWS = np.empty((1, 3))
_NO_FREE, _NO_MAPS = np.empty((2, 1)), np.empty((2, 1, 1))


def _no_loads(modes: BlockedModes) -> np.ndarray:
    return np.zeros((modes.block_count, 0, 6, modes.data.shape[3]))


def blocked_pass(modes: BlockedModes, q: np.ndarray, *, loads: np.ndarray | None = None,
                 coefficients: np.ndarray | None = None, with_jacobian: bool = False,
                 positions: bool = False, velocity_q: np.ndarray | None = None,
                 rotations: bool = False) -> dict:
    """Evaluate at amplitudes ``q`` (K,) what is asked for, in one pass over ``modes``.

    ``loads`` (block_count, P, 6, size) from ``block_loads`` with ``coefficients`` (P,)
    ask for the modal force (K,) ("force") and, ``with_jacobian``, its Jacobian
    (component_count, m, m) (one block per component; (m, m) for a global basis);
    ``positions`` for the warped positions (n, 3) m, ``velocity_q`` (K,) for the
    velocities R(w) U q' (n, 3) m/s, ``rotations`` for w (n, 3) rad. Returns a dict of
    the arrays asked for. Needs numba.
    """
    m, n = modes.mode_count, modes.node_count
    count = q.shape[0]
    do_force = loads is not None
    force = np.empty(count)
    jacobian = np.empty((modes.component_count, m, m)) if with_jacobian else np.empty((1, 1, 1))
    x = np.empty((n, 3)) if positions else _NO_ROWS
    vel = np.empty((n, 3)) if velocity_q is not None else _NO_ROWS
    rot = np.empty((n, 3)) if rotations else _NO_ROWS
    if not do_force:
        loads, coefficients = _no_loads(modes), np.zeros(0)
    q = np.asarray(q, dtype=np.float64)
    PASSES[modes.data.shape[3]]((
                modes.data, modes.node_index, modes.lane_mode, modes.lane_component, loads,
                has_torque(loads), np.asarray(coefficients, dtype=np.float64), q, modes.rest,
                force, jacobian, do_force, do_force and with_jacobian, x, positions,
                q if velocity_q is None else np.asarray(velocity_q, dtype=np.float64), vel,
                velocity_q is not None, rot, rotations,
                np.ones(modes.component_count, dtype=np.bool_)))
    out = {}
    if do_force:
        out["force"] = force
        if with_jacobian:
            out["jacobian"] = jacobian[0] if modes.component_count == 1 else jacobian
    if positions:
        out["positions"] = x
    if velocity_q is not None:
        out["velocities"] = vel
    if rotations:
        out["rotations"] = rot
    return out


@dataclass(frozen=True)
class StepResult:
    """What ``blocked_step`` did: q1, v1, force (K,), force evaluations and Jacobians
    taken, whether Newton converged and whether ``positions`` hold the positions at q1."""

    q: np.ndarray
    v: np.ndarray
    force: np.ndarray
    evaluations: int
    jacobians: int
    converged: bool
    positions_written: bool


def blocked_step(propagator, q, v, *, modes: BlockedModes, loads: np.ndarray,
                 coefficients: np.ndarray, fixed: np.ndarray, guess: np.ndarray | None,
                 implicit: bool, tolerance: float, iterations: int,
                 positions: np.ndarray | None, torque: bool | None = None,
                 component_evaluations: np.ndarray | None = None,
                 rotations: np.ndarray | None = None,
                 coupled: tuple | None = None) -> StepResult:
    """One compiled modal warping step over blocked modes (numba only).

    ``positions`` (n, 3): when given (the force nodes are all the nodes), it receives the
    positions at the step's end from the last force evaluation, and ``rotations`` (n, 3),
    given with them, the nodes' rotation vectors there. The Jacobian is taken
    at every step (carrying the Newton matrices across steps was measured to cost more
    evaluations than it saves: ``rodsim.methods.warping.stepper.WarpingStepper.step``). ``torque``:
    ``has_torque(loads)`` when known (found from ``loads`` otherwise).
    ``component_evaluations`` (component_count,) int64: receives the force evaluations
    each component took. ``coupled`` (q^, v^ (K,), B0, B1 (K, K)): the free motion and
    load maps of a step whose modes a moving support couples (``linear_modal``'s
    ``_maps``), used instead of ``propagator``'s diagonal ones.
    """
    count = q.shape[0]
    out = np.empty((3, count))
    if component_evaluations is None:
        component_evaluations = np.empty(modes.component_count, dtype=np.int64)
    use_guess = guess is not None
    fuse = positions is not None
    if coupled is None:
        free, load_matrices = _NO_FREE, _NO_MAPS
    else:
        q_hat, v_hat, b0, b1 = coupled
        free, load_matrices = np.stack([q_hat, v_hat]), np.stack([b0, b1])
    evaluations, converged, written, jacobians = STEPS[modes.data.shape[3]]((
        q, v, propagator.transition, propagator.load, modes.data,
        modes.node_index, modes.lane_mode, modes.lane_component, loads,
        has_torque(loads) if torque is None else torque, coefficients, fixed,
        guess if use_guess else q, use_guess, implicit, tolerance, iterations, modes.rest,
        positions if fuse else _NO_ROWS, fuse,
        rotations if fuse and rotations is not None else _NO_ROWS,
        fuse and rotations is not None, modes.component_count, out, modes.local,
        component_evaluations, coupled is not None, free, load_matrices))
    return StepResult(out[0], out[1], out[2], evaluations, jacobians, converged, written)
