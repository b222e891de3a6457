"""Steps of the modal chain: generalized-alpha with Newton iterations on the exact
residual (``_step``), one or many under constant loads in one compiled call
(``chain_steps``). See ``rodsim.methods.chain.stepper`` for the method and its settings.
"""

from __future__ import annotations

import math

import numpy as np

from rodsim.methods.chain.kinematics import (
    motion,
    node_rotations,
    pose,
    pose_motion,
    positions,
)
from rodsim.methods.chain.mechanics import (
    bias_derivative,
    consistent_mass,
    generalized,
    geometric_stiffness,
    jacobian,
    mass_rows,
    rate_derivative,
    tree_products,
    world_loads,
)
from rodsim.methods.chain.series import (
    copy1,
    copy2,
    copy3,
    joint_vector,
    kernel,
)


@kernel
def newton_matrix(parent, start, end, load_end, length, theta_modes, tree_edges, tree_modes,
                   eigenvalue, edge_mass, section_inertia, frame, base, joint, rotation,
                   coefficient, rate, direction, node_load, frame_load, subtree_force,
                   subtree_moment, c_mass, c_rate, c_stiff, mass_damping, stiffness_damping,
                   out):
    """out (T, m, m): d(residual)/d(a1) of ``_step``'s residual

        R = J^T (M (J u + H[v, v]) - F) + Lambda (q + stiffness_damping v),
        u = acceleration + mass_damping v,

    with H the second derivative of the point positions (so H[v, v] = (dJ/dt) v is the
    bias of ``motion`` and d/dv_k of it is 2 H[v, e_k], the gyroscopic term) and
    dq / da1 = c_stiff, dv / da1 = c_rate, du / da1 = c_mass + c_rate mass_damping:

        c_mass M + c_rate (mass_damping M + stiffness_damping Lambda + 2 J^T M H[v, .])
        + c_stiff (Lambda + G + J^T M (H[u, .] + d H[v, v] / dq)),

    G the geometric stiffness of the point loads ``node_load``, ``frame_load`` (inertial
    ones included; subtree sums from ``generalized``), and the configuration derivative
    of H[v, v] from ``bias_derivative`` (approximate in the second derivative of J_l)."""
    node_count = node_load.shape[0]
    edge_count = parent.size
    tree_count = tree_edges.size - 1
    m_max = theta_modes.shape[2]
    axis = np.zeros((edge_count, 3, m_max))
    omega = np.zeros((edge_count, 3, m_max))
    node_jacobian = np.zeros((node_count, 3, m_max))
    frame_jacobian = np.zeros((edge_count, 2, 3, m_max))
    jacobian(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame, joint,
             axis, omega, node_jacobian, frame_jacobian)
    # rate_derivative(w) = 2 H[w, .] is linear in w: one call for both H terms.
    node_rate = np.zeros((node_count, 3, m_max))
    frame_rate = np.zeros((edge_count, 2, 3, m_max))
    mixed = c_rate * rate + 0.5 * c_stiff * direction
    rate_derivative(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame,
                    base, joint, rotation, coefficient, axis, omega, mixed, node_rate,
                    frame_rate)
    node_bias = np.zeros((node_count, 3, m_max))
    frame_bias = np.zeros((edge_count, 2, 3, m_max))
    bias_derivative(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame,
                    base, joint, rotation, coefficient, omega, rate, node_bias, frame_bias)
    for n in range(node_count):
        for i in range(3):
            for k in range(m_max):
                node_rate[n, i, k] += c_stiff * node_bias[n, i, k]
    for e in range(edge_count):
        for j in range(2):
            for i in range(3):
                for k in range(m_max):
                    frame_rate[e, j, i, k] += c_stiff * frame_bias[e, j, i, k]
    rows = mass_rows(start, end, edge_mass, section_inertia, node_jacobian, frame_jacobian)
    right = mass_rows(start, end, edge_mass, section_inertia, node_rate, frame_rate)
    right += (c_mass + c_rate * mass_damping) * rows
    out[:] = 0.0
    geometric_stiffness(parent, start, load_end, theta_modes, tree_edges, tree_modes, frame,
                        base, rotation, coefficient, axis, omega, node_jacobian,
                        frame_jacobian, node_load, frame_load, subtree_force, subtree_moment,
                        out)
    for tree in range(tree_count):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for k in range(m):
            for l2 in range(m):
                out[tree, k, l2] *= c_stiff
            out[tree, k, k] += (c_stiff + c_rate * stiffness_damping) * eigenvalue[k0 + k]
    tree_products(rows, right, tree_edges, tree_modes, out)


# -- the step ---------------------------------------------------------------------------------
# settings (float64): dt-independent constants of the step, in this order.
@kernel
def _views(work):
    """The work arrays of a step, rows of ``layout.workspace``'s arrays (views, no reshape: its
    error path alone took seconds to compile): (the tuple ``_residual`` fills, update
    (M,), accepted (M,), frame1 (E, 3, 3), the (M,) scratch of the Broyden updates: last
    residual, change of a1, change of the residual, two products)."""
    vectors, nodes, frames, edges, coefficient, axes = work
    arrays = (vectors[0], vectors[1], vectors[2], nodes[0], frames[0], frames[1], frames[2],
              edges[0], coefficient, nodes[1], axes[0], nodes[2], axes[1], nodes[3], axes[2],
              nodes[4], nodes[5], nodes[6], edges[1], edges[2], vectors[3], vectors[4],
              edges[3], edges[4])
    return (arrays, vectors[5], vectors[6], frames[3],
            (vectors[7], vectors[8], vectors[9], vectors[10], vectors[11]))


@kernel
def _invert(matrix, size, out):
    """out[:size, :size] = matrix[:size, :size]^-1 by Gauss-Jordan elimination with
    partial pivoting (not LAPACK: the same arithmetic compiled or interpreted); ``matrix``
    is overwritten."""
    for i in range(size):
        for j in range(size):
            out[i, j] = 1.0 if i == j else 0.0
    for col in range(size):
        best = col
        for row in range(col + 1, size):
            if abs(matrix[row, col]) > abs(matrix[best, col]):
                best = row
        if best != col:
            for j in range(size):
                matrix[col, j], matrix[best, j] = matrix[best, j], matrix[col, j]
                out[col, j], out[best, j] = out[best, j], out[col, j]
        pivot = matrix[col, col]
        for j in range(size):
            matrix[col, j] /= pivot
            out[col, j] /= pivot
        for row in range(size):
            factor = matrix[row, col]
            if row != col and factor != 0.0:
                for j in range(size):
                    matrix[row, j] -= factor * matrix[col, j]
                    out[row, j] -= factor * out[col, j]


@kernel
def _residual(structure, q, v, a, a1, dt, settings, node_force, node_torque, follower,
              has_follower, with_scale, arrays):
    """The step's residual at the iterate a1 (into ``arrays``' residual); returns (its
    largest entry, the largest of its inertial, load and elastic parts when ``with_scale``,
    else 0). Leaves the alpha point's pose, loads and subtree sums in ``arrays``. Without
    follower loads the moments do not turn: ``arrays``' moment must hold -node_torque."""
    (parent, start, end, load_end, length, relative, rest_frame, theta_modes, tree_edges,
     tree_modes, eigenvalue, edge_mass, section_inertia, rest_position) = structure
    (qb, vb, direction, position, frame, base, joint, rotation, coefficient, node_velocity,
     frame_velocity, node_acc, frame_acc, node_load, frame_load, force, torque, moment,
     subtree_force, subtree_moment, residual, part, omega, alpha) = arrays
    alpha_m, alpha_f, beta, gamma = settings[0], settings[1], settings[2], settings[3]
    mass_damping, stiffness_damping = settings[4], settings[5]
    mode_count = q.size
    node_count = rest_position.shape[0]
    for k in range(mode_count):
        q1k = q[k] + dt * v[k] + dt * dt * ((0.5 - beta) * a[k] + beta * a1[k])
        v1k = v[k] + dt * ((1.0 - gamma) * a[k] + gamma * a1[k])
        qb[k] = (1.0 - alpha_f) * q1k + alpha_f * q[k]
        vb[k] = (1.0 - alpha_f) * v1k + alpha_f * v[k]
        direction[k] = (1.0 - alpha_m) * a1[k] + alpha_m * a[k] + mass_damping * vb[k]
    pose_motion(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, qb,
                 vb, direction, rest_position, position, frame, joint, node_velocity,
                 frame_velocity, node_acc, frame_acc, omega, alpha)
    applied = node_force  # and ``moment`` holds -node_torque (``_step``)
    if has_follower:
        world_loads(load_end, rest_frame, frame, node_force, node_torque, follower,
                    has_follower, force, torque)
        applied = force
        for n in range(node_count):
            for i in range(3):
                moment[n, i] = -torque[n, i]
    consistent_mass(start, end, edge_mass, section_inertia, node_acc, frame_acc, node_load,
                    frame_load)
    if with_scale:  # the inertial part; the load part is the rest of the pass below
        generalized(parent, start, end, load_end, theta_modes, tree_edges, tree_modes, position,
                    frame, joint, node_load, frame_load, np.zeros((node_count, 3)), part,
                    subtree_force, subtree_moment)
    for n in range(node_count):
        for i in range(3):
            node_load[n, i] -= applied[n, i]
    generalized(parent, start, end, load_end, theta_modes, tree_edges, tree_modes, position, frame,
                joint, node_load, frame_load, moment, residual, subtree_force, subtree_moment)
    size = scale = 0.0
    for k in range(mode_count):
        elastic = eigenvalue[k] * (qb[k] + stiffness_damping * vb[k])
        if with_scale:
            scale = max(scale, abs(part[k]), abs(residual[k] - part[k]), abs(elastic))
        residual[k] += elastic
        size = max(size, abs(residual[k]))
    return size, scale


@kernel
def _renew(structure, dt, settings, arrays, inverse):
    """inverse (T, m_max, m_max) = each tree's inverse Newton matrix (``newton_matrix``)
    at the alpha point ``_residual`` left in ``arrays`` (posed again here for the joint
    bases, angles and coefficients, which ``_residual`` does not keep); zero outside the
    tree's m_t."""
    tree_edges, tree_modes = structure[8], structure[9]
    pose(*structure[:3], structure[4], structure[5], structure[7], tree_edges, tree_modes,
         arrays[0], structure[13], *arrays[3:9])
    alpha_m, alpha_f, beta, gamma = settings[0], settings[1], settings[2], settings[3]
    matrix = np.zeros(inverse.shape)
    newton_matrix(*structure[:5], structure[7], tree_edges, tree_modes, *structure[10:13],
                   *arrays[4:9], arrays[1], arrays[2], arrays[13], arrays[14], arrays[18],
                   arrays[19], 1.0 - alpha_m, (1.0 - alpha_f) * gamma * dt,
                   (1.0 - alpha_f) * beta * dt * dt, settings[4], settings[5], matrix)
    inverse[:] = 0.0
    for tree in range(tree_edges.size - 1):
        _invert(matrix[tree], tree_modes[tree + 1] - tree_modes[tree], inverse[tree])


@kernel
def _broyden(tree_modes, inverse, change, residual_change, hy, sh):
    """Broyden's (good) rank-one update of each tree's inverse matrix for the secant pair
    (change of a1, change of the residual); hy, sh (>= m_max,): scratch."""
    for tree in range(tree_modes.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        h = inverse[tree]
        hy[:m] = 0.0
        sh[:m] = 0.0
        for k in range(m):
            for l2 in range(m):
                hy[k] += h[k, l2] * residual_change[k0 + l2]
                sh[k] += change[k0 + l2] * h[l2, k]
        denominator = 0.0
        for k in range(m):
            denominator += change[k0 + k] * hy[k]
        if not abs(denominator) > 0.0:
            continue
        for k in range(m):
            factor = (change[k0 + k] - hy[k]) / denominator
            for l2 in range(m):
                h[k, l2] += factor * sh[l2]


@kernel
def _cap_predictor(theta_modes, tree_edges, tree_modes, v, a, a1, dt, beta, max_turn,
                   increment):
    """Shorten the predictor a1 (M,) in place so that its step increment q1 - q = dt v +
    dt^2 ((1/2 - beta) a + beta a1) turns no joint by more than ``max_turn`` rad (the
    increment scaled; a1 unchanged when it turns none that far). Returns the factor.

    The extrapolated acceleration, a1 = a or q1 = q + dt v throw the stiff, light
    coordinates (a round rod's torsion: omega dt up to 100 at dt = 1/30) far off after a
    sudden load: measured on the paper rod under a 0.1-turn end torque, 142 rad a joint at
    the second step, which ``_step``'s updates of at most ``max_turn`` cannot undo, and
    whose iterates pass the joint angles 2 pi k where J_l is singular (bending grows there
    from rounding: C6 of the stability sweep). ``increment`` (M,): scratch."""
    turn = 0.0
    for k in range(a1.size):
        increment[k] = dt * v[k] + dt * dt * ((0.5 - beta) * a[k] + beta * a1[k])
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            x, y, z = joint_vector(theta_modes, e, k0, m, increment)
            turn = max(turn, x * x + y * y + z * z)
    turn = math.sqrt(turn)
    if not turn > max_turn:
        return 1.0
    factor = max_turn / turn
    for k in range(a1.size):
        a1[k] = ((factor * increment[k] - dt * v[k]) / (dt * dt) - (0.5 - beta) * a[k]) / beta
    return factor


@kernel
def _step(structure, q, v, a, dt, settings, iterations, node_force, node_torque, follower,
          has_follower, turning_loads, both_predictors, inverse_in, have_inverse,
          position0, have_position0, views, out, inverse, position1, a_before,
          have_before):
    """One generalized-alpha step (see ``rodsim.methods.chain.stepper``) from (q, v, a) (M,) each to
    out (3, M) = (q1, v1, a1), the loads held at the step's alpha_f point: world node forces
    ``node_force`` (N, 3) N, moments ``node_torque`` (N, 3) N m, follower loads
    ``follower`` (N, 6) in the node frames (``turning_loads``: any follower load or
    moment, whose work is taken at the alpha point). ``structure``: the chain and basis
    arrays (``ChainStepper``); ``settings``: the constants named by ``layout.SETTINGS``.

    Newton iterations on a1 from a1 = 2 a - a_before (the acceleration of the step before,
    when ``have_before``: 3.57 -> 3.46 residual evaluations a step on the paper rod) or
    a1 = a or, when ``both_predictors`` (the caller asks for it where the loads jump),
    from the better of a1 = a and q1 = q + dt v: after a sudden load on a stiff, light
    mode, a1 = a throws the first iterate far off. The iterations
    use each tree's inverse Newton matrix ``inverse_in`` (T, m_max, m_max) of the step
    before when ``have_inverse`` and no predictor jump, and renew it (``newton_matrix``)
    at the first update otherwise and whenever an update shrank the residual by less than
    the factor ``refresh``; each accepted update corrects it by Broyden's rank-one secant
    update (measured on the paper rod at dt = 1/30 over the first 10 s: 3.64 residual
    evaluations and 0.057 matrices per step with ``stepper.REFRESH`` and the extrapolated
    predictor, against 3.05 and 1.02 renewing it every step);
    ``inverse`` receives the one last used (the next step's ``inverse_in``). An update
    that would turn a joint by more than ``max_turn`` rad is shortened to that, and one
    that does not lower the residual is halved (up to 4 times; the matrix is renewed
    after). Converged when the largest residual is at most
    ``tolerance`` times the largest of its inertial, load and elastic parts at the first
    iterate; at most ``iterations`` updates.

    ``position0`` (N, 3): the positions at q when ``have_position0`` (else computed);
    writes position1 (N, 3) at q1; ``views``: ``_views`` of the scratch. Returns
    (residual evaluations, converged, work of the loads over the step J, matrices built).
    """
    (parent, start, end, load_end, length, relative, rest_frame, theta_modes, tree_edges,
     tree_modes, eigenvalue, edge_mass, section_inertia, rest_position) = structure
    node_count = rest_position.shape[0]
    edge_count = parent.size
    tree_count = tree_edges.size - 1
    mode_count = q.size
    arrays, update, accepted, frame1, secant = views
    # Flags known at run time only: a literal True or False passed on would make numba
    # compile the callee once per combination (``_residual``: 4 s each, measured).
    yes, no = mode_count >= 0, mode_count < 0
    last, change, residual_change, hy, sh = secant
    qb, position, frame, base, joint = arrays[0], arrays[3], arrays[4], arrays[5], arrays[6]
    rotation, coefficient, force, torque = arrays[7], arrays[8], arrays[15], arrays[16]
    subtree_force, subtree_moment, residual, part = arrays[18], arrays[19], arrays[20], arrays[21]
    beta, refresh, max_turn, tolerance = settings[2], settings[7], settings[8], settings[6]
    q1, v1, a1 = out[0], out[1], out[2]
    if not has_follower:  # the moments do not turn: negated once for every evaluation
        moment = arrays[17]
        for n in range(node_count):
            for i in range(3):
                moment[n, i] = -node_torque[n, i]
    # The predictor q1 = q + dt v (only when asked for), then a1 = a, kept when no worse.
    neutral, scale = np.inf, 0.0
    used = 0
    if both_predictors:
        for k in range(mode_count):
            a1[k] = -(0.5 - beta) / beta * a[k]
        _cap_predictor(theta_modes, tree_edges, tree_modes, v, a, a1, dt, beta, max_turn,
                       update)
        neutral, scale = _residual(structure, q, v, a, a1, dt, settings, node_force,
                                   node_torque, follower, has_follower, yes, arrays)
        copy1(accepted, a1)
        used += 1
    if have_before and not both_predictors:
        for k in range(mode_count):
            a1[k] = 2.0 * a[k] - a_before[k]
    else:
        copy1(a1, a)
    _cap_predictor(theta_modes, tree_edges, tree_modes, v, a, a1, dt, beta, max_turn, update)
    size, scale_a = _residual(structure, q, v, a, a1, dt, settings, node_force, node_torque,
                              follower, has_follower, yes, arrays)
    used += 1
    if not size <= neutral:  # also on NaN
        copy1(a1, accepted)
        size, _ = _residual(structure, q, v, a, a1, dt, settings, node_force, node_torque,
                            follower, has_follower, no, arrays)
        used += 1
    else:
        scale = scale_a
    converged = not size > tolerance * scale
    copy3(inverse, inverse_in)
    fresh = both_predictors or not have_inverse
    renewed = 0
    previous = np.inf
    updates = 0
    while not converged and updates < iterations:
        updates += 1
        if fresh or size > refresh * previous:
            _renew(structure, dt, settings, arrays, inverse)
            renewed += 1
        fresh = False
        previous = size
        for tree in range(tree_count):
            k0 = tree_modes[tree]
            m = tree_modes[tree + 1] - k0
            for k in range(m):
                value = 0.0
                for l2 in range(m):
                    value += inverse[tree, k, l2] * residual[k0 + l2]
                update[k0 + k] = value
        # The largest joint turn of the update (through q1 = ... + beta dt^2 a1).
        turn = 0.0
        for tree in range(tree_count):
            k0 = tree_modes[tree]
            m = tree_modes[tree + 1] - k0
            for e in range(tree_edges[tree], tree_edges[tree + 1]):
                x, y, z = joint_vector(theta_modes, e, k0, m, update)
                turn = max(turn, x * x + y * y + z * z)
        turn = math.sqrt(turn) * beta * dt * dt
        step = max_turn / turn if turn > max_turn else 1.0
        copy1(accepted, a1)
        copy1(last, residual)
        for _halving in range(5):
            for k in range(mode_count):
                a1[k] = accepted[k] - step * update[k]
            size, _ = _residual(structure, q, v, a, a1, dt, settings, node_force, node_torque,
                                follower, has_follower, no, arrays)
            used += 1
            if size < previous:
                break
            step *= 0.5
            fresh = True  # a failed step: the matrix is off, renew it at the next iterate
        if not fresh:  # the secant of the accepted update corrects the matrix
            for k in range(mode_count):
                change[k] = a1[k] - accepted[k]
                residual_change[k] = residual[k] - last[k]
            _broyden(tree_modes, inverse, change, residual_change, hy, sh)
        converged = not size > tolerance * scale
    alpha_f, gamma = settings[1], settings[3]
    for k in range(mode_count):
        q1[k] = q[k] + dt * v[k] + dt * dt * ((0.5 - beta) * a[k] + beta * a1[k])
        v1[k] = v[k] + dt * ((1.0 - gamma) * a[k] + gamma * a1[k])
    # Work of the loads: exact for world node forces (F . dx), the rest at the alpha point.
    work_done = 0.0
    if turning_loads:
        for k in range(mode_count):
            qb[k] = (1.0 - alpha_f) * q1[k] + alpha_f * q[k]
        pose(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, qb,
             rest_position, position, frame, base, joint, rotation, coefficient)
        world_loads(load_end, rest_frame, frame, node_force, node_torque, follower, has_follower,
                    force, torque)
        for n in range(node_count):
            for i in range(3):
                force[n, i] -= node_force[n, i]  # the follower part only
        generalized(parent, start, end, load_end, theta_modes, tree_edges, tree_modes, position,
                    frame, joint, force, np.zeros((edge_count, 2, 3)), torque, part, subtree_force,
                    subtree_moment)
        for k in range(mode_count):
            work_done += part[k] * (q1[k] - q[k])
    if have_position0:
        copy2(position, position0)
    else:
        positions(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q,
                  rest_position, position, frame)
    positions(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q1,
              rest_position, position1, frame1)
    for n in range(node_count):
        for i in range(3):
            work_done += node_force[n, i] * (position1[n, i] - position[n, i])
    return used, converged, work_done, renewed


@kernel
def _outputs(structure, nodes, q, rate, arrays, rotation_out, with_rotation):
    """What a stored frame needs beyond the positions, at (q, rate): the node rotation
    vectors into rotation_out (N, 3) when ``with_rotation``, and the kinetic energy
    1/2 q'^T M(q) q' (J, returned): the points' velocities times their momenta. ``nodes``:
    (clamped, first_child, incoming) of the chain; ``arrays``: ``_views``' scratch."""
    (parent, start, end, load_end, length, relative, rest_frame, theta_modes, tree_edges,
     tree_modes, eigenvalue, edge_mass, section_inertia, rest_position) = structure
    zero, position, frame, base, joint, rotation, coefficient = arrays[2:9]
    node_velocity, frame_velocity, node_acc, frame_acc = arrays[9:13]
    node_momentum, frame_momentum = arrays[13], arrays[14]
    pose(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q,
         rest_position, position, frame, base, joint, rotation, coefficient)
    if with_rotation:
        node_rotations(nodes[0], nodes[1], nodes[2], rest_frame, frame, rotation, rotation_out)
    zero[:] = 0.0
    motion(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame, base, joint,
           rotation, coefficient, rate, zero, node_velocity, frame_velocity, node_acc,
           frame_acc)
    consistent_mass(start, end, edge_mass, section_inertia, node_velocity, frame_velocity,
                    node_momentum, frame_momentum)
    total = 0.0
    for n in range(node_velocity.shape[0]):
        for i in range(3):
            total += node_momentum[n, i] * node_velocity[n, i]
    for e in range(frame_velocity.shape[0]):
        for j in range(2):
            for i in range(3):
                total += frame_momentum[e, j, i] * frame_velocity[e, j, i]
    return 0.5 * total


@kernel
def frame_outputs(structure, nodes, q, rate, work, rotation_out, with_rotation):
    """``_outputs`` at (q, rate) (M,) with ``layout.workspace`` arrays ``work``: the kinetic
    energy (J), and the node rotations (N, 3) into rotation_out when ``with_rotation``."""
    return _outputs(structure, nodes, q, rate, _views(work)[0], rotation_out, with_rotation)


@kernel
def chain_steps(structure, q, v, a, dt, settings, iterations, node_force, node_torque, follower,
                has_follower, turning_loads, jump_first, inverse_in, have_inverse, position0,
                have_position0, work, count, states, inverses, positions, works, used,
                renewed, converged, have_inverses, a_before, have_before, nodes,
                with_outputs, rotations, kinetic):
    """Up to ``count`` consecutive steps (``_step``) under loads held constant, each from
    the one before (the same arithmetic as one call a step: a block costs one dispatch);
    the one compiled entry point of a step (single steps are blocks of one). The first
    step starts from (q, v, a) with ``inverse_in``/``have_inverse`` and
    ``position0``/``have_position0`` and ``a_before``/``have_before`` and uses both
    predictors when ``jump_first``; the later ones carry the inverse matrices (held once
    the first is built), positions and accelerations. ``work``: from ``layout.workspace``.

    Writes, for step i: states[i] (3, M) (q1, v1, a1), inverses[i] (T, m_max, m_max),
    have_inverses[i] (whether a matrix is held after it), positions[i] (N, 3) at q1,
    works[i] J, used[i] residual evaluations, renewed[i] matrices built, converged[i].
    Stops after the first step that does not converge; returns the steps written. With
    ``with_outputs`` also rotations[i] (N, 3) and kinetic[i] (J) at the step's end
    (``_outputs``; ``nodes`` as there), so that storing a frame costs no call.
    """
    views = _views(work)
    yes = count >= 0  # a run-time True (see ``_step``)
    for i in range(count):
        # One call site, so that ``_step`` is compiled once.
        if i == 0:
            q0, v0, a0, before, have_a = q, v, a, a_before, have_before
            inverse0, have_matrix, start, have_start = (inverse_in, have_inverse, position0,
                                                        have_position0)
            jump = jump_first
        else:
            previous = states[i - 1]
            q0, v0, a0 = previous[0], previous[1], previous[2]
            before, have_a = (a if i == 1 else states[i - 2][2]), yes
            inverse0, have_matrix = inverses[i - 1], have_inverses[i - 1]
            start, have_start = positions[i - 1], yes
            jump = not yes
        evaluations, ok, done, built = _step(
            structure, q0, v0, a0, dt, settings, iterations, node_force, node_torque,
            follower, has_follower, turning_loads, jump, inverse0, have_matrix, start,
            have_start, views, states[i], inverses[i], positions[i], before, have_a)
        used[i] = evaluations
        converged[i] = ok
        works[i] = done
        renewed[i] = built
        have_inverses[i] = have_matrix or built > 0
        if with_outputs:
            kinetic[i] = _outputs(structure, nodes, states[i, 0], states[i, 1], views[0],
                                  rotations[i], yes)
        if not ok:
            return i + 1
    return count
