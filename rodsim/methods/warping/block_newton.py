"""A whole compiled modal warping step over blocked modes (numba only; see ``layout``).

``STEPS[size]`` is an implicit or explicit modal warping step (the method of
``rodsim.methods.warping.stepper.WarpingStepper``) with the positions at the converged
amplitudes computed inside the last force evaluation, so that a step with every node
reconstructed costs two passes over the modes (``block_pass``). For a per-component
basis Newton converges component by component, each component's modes a slice of q;
where every block holds whole components (``BlockedModes.local``: hair) it iterates block
by block, the block's mode data in the cache, instead of pass by pass over all the blocks.
"""

from __future__ import annotations

import math

import numpy as np

from rodsim.methods.compiled import numba
from rodsim.methods.warping.block_pass import INLINE, JIT, pass_blocks, pass_scratch, whole_pass
from rodsim.methods.warping.layout import LANES


# Small dense systems, one per component (hair: 2,228 of 8 x 8), indexed, not sliced:
# numpy's LAPACK calls cost ~1 us of overhead each, and so did copies and views.
@numba.njit(**INLINE)
def _factor_small(matrix, component, pivot):
    """LU factors of matrix[component] (n, n) in place, with partial pivoting: row
    pivot[component, col] swapped with row col at step col."""
    n = matrix.shape[1]
    for col in range(n):
        best = col
        for row in range(col + 1, n):
            if abs(matrix[component, row, col]) > abs(matrix[component, best, col]):
                best = row
        pivot[component, col] = best
        if best != col:
            for k in range(n):
                matrix[component, col, k], matrix[component, best, k] = (
                    matrix[component, best, k], matrix[component, col, k])
        inverse = 1.0 / matrix[component, col, col]
        for row in range(col + 1, n):
            factor = matrix[component, row, col] * inverse
            matrix[component, row, col] = factor
            if factor != 0.0:
                for k in range(col + 1, n):
                    matrix[component, row, k] -= factor * matrix[component, col, k]

@numba.njit(**INLINE)
def _solve_factored(matrix, component, pivot, values, base):
    """values[base:base + n] <- matrix^-1 values for the factors of ``_factor_small``."""
    n = matrix.shape[1]
    for col in range(n):
        swap = pivot[component, col]
        if swap != col:
            values[base + col], values[base + swap] = values[base + swap], values[base + col]
    for row in range(1, n):
        total = values[base + row]
        for k in range(row):
            total -= matrix[component, row, k] * values[base + k]
        values[base + row] = total
    for row in range(n - 1, -1, -1):
        total = values[base + row]
        for k in range(row + 1, n):
            total -= matrix[component, row, k] * values[base + k]
        values[base + row] = total / matrix[component, row, row]

# A moving support's coupled load maps, kept out of line: written inside ``_newton`` they
# slowed the fixed-support step 1.4-1.7x on blub_fish in paired runs (against 1.0-1.1x
# out of line, within the machine's noise), though they never run there: most likely the
# inlined pass beside them was optimized differently.
@numba.njit(**JIT)
def _coupled_trial(q_hat, load_matrices, force, trial, base, m):
    """trial = q^ + B0 f on the component's slice base .. base + m."""
    for k in range(base, base + m):
        total = q_hat[k]
        for l in range(base, base + m):
            total += load_matrices[0, k, l] * force[l]
        trial[k] = total

@numba.njit(**JIT)
def _coupled_matrix(jacobian, load_matrices, factors, component, base, m):
    """factors[component] = I - J B0, the Newton matrix of the component's block."""
    for k in range(m):
        for l in range(m):
            total = 0.0
            for p in range(m):
                total += jacobian[component, k, p] * load_matrices[0, base + p, base + l]
            factors[component, k, l] = -total
        factors[component, k, k] += 1.0

@numba.njit(**INLINE)
def _newton(size, arguments, work, first_block, last_block, first_component,
            last_component):
    """Newton iterations of ``_blocked_step`` for components first_component ..
    last_component - 1, whose nodes are in blocks first_block .. last_block - 1.
    Returns (force evaluations, Jacobians taken, converged).

    Each component's Newton matrix A0 = dr/df = I - J b0 is factored where the
    Jacobian J is taken; Broyden's (good) updates after it are kept in product form:
    with full steps s_j (the change of f), A_k^-1 = prod_j (I + s_j+1 s_j^T / |s_j|^2)
    A0^-1 and the next step is -A_k^-1 r scaled by |s_k|^2 / (s_k . z + |s_k|^2), z the
    product applied to r (Kelley, Iterative Methods for Linear and Nonlinear
    Equations, SIAM 1995, 7.3). The iterates are those of updating A and solving anew,
    for one LU solve and k dot products an iteration instead of a factorization."""
    (q, v, transition, load, data, node_index, lane_mode, lane_component, loads, torque,
     coefficients, fixed, guess, use_guess, implicit, tolerance, iterations, rest,
     positions, fuse, rotations, fuse_rotations, out) = arguments
    (q_hat, b0, value, jacobian, force, trial, residual, active, placed, empty, scratch,
     factors, pivot, history, history_norm, history_count, renewing, stalled, distance,
     component_evaluations, coupled, load_matrices) = work
    m = data.shape[2]
    evaluations = 0
    jacobians = 0
    remaining = last_component - first_component
    for component in range(first_component, last_component):
        renewing[component] = True
        distance[component] = np.inf
    for iteration in range(iterations):
        with_jacobian = False
        for component in range(first_component, last_component):
            if active[component]:
                with_jacobian = with_jacobian or renewing[component]
                if coupled:
                    _coupled_trial(q_hat, load_matrices, force, trial, component * m, m)
                else:
                    for k in range(component * m, component * m + m):
                        trial[k] = q_hat[k] + b0[k] * force[k]
        with_positions = fuse and iteration > 0
        with_rotations = fuse_rotations and iteration > 0
        pass_blocks(size, (data, node_index, lane_mode, lane_component, loads, torque,
                            coefficients, trial, rest, value, jacobian, True,
                            with_jacobian, positions, with_positions, q, empty, False,
                            rotations, with_rotations, active), first_block, last_block,
                    scratch)
        evaluations += 1
        if with_jacobian:
            jacobians += 1
        for component in range(first_component, last_component):
            if not active[component]:
                continue
            size2 = 0.0
            scale = 0.0
            for k in range(component * m, component * m + m):
                value[k] += fixed[k]
                r = force[k] - value[k]
                residual[k] = r
                size2 += r * r
                scale += value[k] * value[k]
            component_evaluations[component] = iteration + 1
            if math.sqrt(size2) <= tolerance * (math.sqrt(scale) + 1e-300):
                active[component] = False
                placed[component] = with_positions
                remaining -= 1
            else:
                # Renew this component's matrix at the next evaluation where its
                # residual stalls (shrinks by less than 10x): each component on its
                # own, so that which components share a block changes the time, not
                # the iterates.
                stalled[component] = size2 > 0.01 * distance[component]
                distance[component] = size2
        if remaining == 0:
            break
        for component in range(first_component, last_component):
            if not active[component]:
                continue
            base = component * m
            if renewing[component]:  # the pass took the Jacobian (asked for)
                if coupled:
                    _coupled_matrix(jacobian, load_matrices, factors, component, base, m)
                else:
                    for k in range(m):
                        for l in range(m):
                            factors[component, k, l] = -jacobian[component, k, l] * b0[base + l]
                        factors[component, k, k] += 1.0
                _factor_small(factors, component, pivot)
                history_count[component] = 0
            _solve_factored(factors, component, pivot, residual, base)  # z = A0^-1 r
            count = history_count[component]
            for j in range(count - 1):
                along = 0.0
                for k in range(m):
                    along += history[component, j, k] * residual[base + k]
                along /= history_norm[component, j]
                for k in range(m):
                    residual[base + k] += along * history[component, j + 1, k]
            scale = 1.0
            if count > 0:
                along = 0.0
                for k in range(m):
                    along += history[component, count - 1, k] * residual[base + k]
                denominator = along + history_norm[component, count - 1]
                if abs(denominator) > 1e-12 * history_norm[component, count - 1]:
                    scale = history_norm[component, count - 1] / denominator
                else:  # a singular update: step with the matrix as it is, renew next
                    stalled[component] = True
            norm = 0.0
            for k in range(m):
                change = -scale * residual[base + k]
                history[component, count, k] = change
                norm += change * change
                force[base + k] += change
            history_norm[component, count] = norm
            history_count[component] = count + 1
            if not norm > 0.0:  # no step: a later product would divide by zero
                stalled[component] = True
            renewing[component] = stalled[component]
    return evaluations, jacobians, remaining == 0

@numba.njit(**JIT)
def _blocked_step(size, arguments):
    """One modal warping step. out (3, K) receives q1, v1 and the force. With ``fuse``
    (the force nodes are all the nodes) ``positions`` receive the positions at q1,
    each component's from its last force evaluation where it converged there, and with
    ``fuse_rotations`` too ``rotations`` the nodes' rotation vectors w = Psi q1 from the
    same evaluations (a stored frame's rotations at no extra pass).

    Newton on r(f) = f - F(q^ + b0 f), one m x m block per component, each converged
    on its own (|r_c| <= tolerance |f_c|; later evaluations visit only the blocks of
    components still iterating): the Newton matrices dr/df = I - J b0, taken from
    the Jacobian at the first iteration, improved by a Broyden update after every
    iteration (``_newton``) and renewed from the Jacobian whenever an iteration fails
    to shrink the component's residual tenfold. With ``local`` (each block holds
    whole components) the iterations run block by block, while its mode data are in
    the cache. Returns (force evaluations (the most any block took), converged,
    positions written, Jacobians taken (the most any block took));
    component_evaluations (C,) receives each component's force evaluations.
    ``arguments``: (q, v, transition, load, data, node_index, lane_mode,
    lane_component, loads, torque, coefficients, fixed, guess, use_guess, implicit,
    tolerance, iterations, rest, positions, fuse, rotations, fuse_rotations, components,
    out, local, component_evaluations, coupled, free, load_matrices).

    With ``coupled`` (a moving support's Coriolis and spin stiffness couple the modes)
    the step's free motion (q^, v^) is ``free`` (2, K) and its load maps the full blocks
    ``load_matrices`` (2, K, K) (B0, B1; zero between components) instead of the diagonal
    ``transition`` and ``load``."""
    numba.literally(size)
    (q, v, transition, load, data, node_index, lane_mode, lane_component, loads, torque,
     coefficients, fixed, guess, use_guess, implicit, tolerance, iterations, rest,
     positions, fuse, rotations, fuse_rotations, components, out, local,
     component_evaluations, coupled, free, load_matrices) = arguments
    count = q.shape[0]
    m = data.shape[2]
    # Flags known at run time only: literal True/False would make numba compile
    # ``whole_pass`` once per combination (35 s each, measured), not once.
    yes, no = count >= 0, count < 0
    if coupled:
        q_hat = free[0].copy()
        v_hat = free[1].copy()
    else:
        q_hat = transition[:, 0, 0] * q + transition[:, 0, 1] * v
        v_hat = transition[:, 1, 0] * q + transition[:, 1, 1] * v
    b0 = load[:, 0]
    b1 = load[:, 1]
    value = np.empty(count)
    jacobian = np.empty((components, m, m))
    force = np.empty(count)
    trial = np.empty(count)
    empty = np.empty((1, 3))
    active = np.ones(components, dtype=np.bool_)
    placed = np.zeros(components, dtype=np.bool_)  # positions written at its q1
    scratch = pass_scratch(size, m)
    evaluations = 0
    jacobians = 0
    converged = True
    if not implicit or not use_guess:
        whole_pass(size, (data, node_index, lane_mode, lane_component, loads, torque,
                           coefficients, q, rest, value, jacobian, yes, no, empty,
                           no, q, empty, no, empty, no, active))
        evaluations += 1
        for k in range(count):
            force[k] = value[k] + fixed[k]
    else:
        force[:] = guess
    component_evaluations[:] = evaluations
    if implicit:
        work = (q_hat, b0, value, jacobian, force, trial, np.empty(count), active,
                placed, empty, scratch, np.empty((components, m, m)),
                np.empty((components, m), dtype=np.int64),
                np.empty((components, iterations, m)), np.empty((components, iterations)),
                np.zeros(components, dtype=np.int64), np.empty(components, dtype=np.bool_),
                np.empty(components, dtype=np.bool_), np.empty(components),
                component_evaluations, coupled, load_matrices)
        step_arguments = arguments[:22] + (out,)
        # Block by block (``local``) or all blocks as one group; one call site, so that
        # the inlined pass is compiled once.
        groups = data.shape[0] if local else 1
        most = 0
        for group_index in range(groups):
            first, last = (group_index, group_index + 1) if local else (0, data.shape[0])
            first_component = lane_component[first, 0] if local else 0
            last_component = lane_component[first, LANES - 1] + 1 if local else components
            group = _newton(size, step_arguments, work, first, last, first_component,
                            last_component)
            most = max(most, group[0])
            jacobians = max(jacobians, group[1])
            converged = converged and group[2]
        evaluations += most
    if coupled:
        _coupled_trial(q_hat, load_matrices, force, out[0], 0, count)
        _coupled_trial(v_hat, load_matrices[1:], force, out[1], 0, count)
        out[2] = force
    else:
        for k in range(count):
            out[0, k] = q_hat[k] + b0[k] * force[k]
            out[1, k] = v_hat[k] + b1[k] * force[k]
            out[2, k] = force[k]
    written = False
    if fuse and implicit:
        for component in range(components):  # exactly where its positions were made
            if placed[component]:
                for k in range(component * m, component * m + m):
                    out[0, k] = trial[k]
        missing = np.zeros(components, dtype=np.bool_)
        for component in range(components):
            missing[component] = not placed[component]
        if missing.any():
            whole_pass(size, (data, node_index, lane_mode, lane_component, loads,
                               torque, coefficients, out[0], rest, value, jacobian, no,
                               no, positions, yes, q, empty, no, rotations,
                               fuse_rotations, missing))
        written = True
    return evaluations, converged, written, jacobians


# One entry point per block size, the size a literal there (a literal argument given
# from Python would be dispatched anew at every call: 0.6 s); the arguments travel as
# one tuple.
@numba.njit(**JIT)
def _step_128(arguments):
    return _blocked_step(128, arguments)

@numba.njit(**JIT)
def _step_256(arguments):
    return _blocked_step(256, arguments)


STEPS = {128: _step_128, 256: _step_256}
