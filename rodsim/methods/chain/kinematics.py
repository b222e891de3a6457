"""The configuration and motion of the modal chain (``rodsim.methods.chain``): forward
kinematics along the trees.

The chain is a forest of rigid links (the graph's edges) hinged at the nodes. Edge e has
a parent edge p (or the clamp) and a joint rotation vector theta_e = Theta_e q_t, with
q_t the reduced coordinates of its tree t; its world frame (columns: local x, y, z) is

    Q_e = B_e exp([theta_e]),   B_e = Q_p C_e   (C_e: the rest frame of e in p's frame),

and its end node sits at x_end = x_start + l_e Q_e e_x. The kinematic state of the chain
is described by "points": the node positions (N, 3) and the edges' local y and z axes
(E, 2, 3), whose rates carry the rotary inertia of the cross-sections. Joint e turns its
subtree about x_start with the world angular velocity A_e theta_e' (A_e = B_e
J_l(theta_e), J_l the SO(3) left Jacobian).

Each function is a plain loop over edges in tree order (parents first). Mode arrays are
(..., m_max) with the tree's m_t <= m_max leading columns used.
"""

from __future__ import annotations

import math

import numpy as np

from rodsim.methods.chain.series import (
    SERIES_A,
    SERIES_B,
    SERIES_T2,
    copy2,
    cross3,
    djl,
    horner,
    joint_vector,
    kernel,
    load9,
    log_vector,
    product9,
    quadratic9,
    rotation_terms,
    store9,
)


# -- the configuration ------------------------------------------------------------------------
@kernel
def pose(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q,
         rest_position, position, frame, joint_base, joint_map, rotation, coefficient):
    """The chain at reduced coordinates ``q`` (M,).

    Writes position (N, 3) (clamped nodes keep their rest position), frame (E, 3, 3) Q_e,
    joint_base (E, 3, 3) B_e, joint_map (E, 3, 3) A_e = B_e J_l(theta_e), rotation (E, 3)
    theta_e and coefficient (E, 5) the (a, b, c, beta, gamma) of theta_e.
    """
    copy2(position, rest_position)
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            tx, ty, tz = joint_vector(theta_modes, e, k0, m, q)
            rotation[e, 0], rotation[e, 1], rotation[e, 2] = tx, ty, tz
            co = rotation_terms(tx * tx + ty * ty + tz * tz)
            for i in range(5):
                coefficient[e, i] = co[i]
            p = parent[e]
            base = load9(relative, e)
            if p >= 0:
                base = product9(load9(frame, p), base)
            store9(joint_base, e, base)
            turn = product9(base, quadratic9(tx, ty, tz, co[0], co[1]))
            store9(frame, e, turn)
            store9(joint_map, e, product9(base, quadratic9(tx, ty, tz, co[1], co[2])))
            s, t = start[e], end[e]
            position[t, 0] = position[s, 0] + length[e] * turn[0]
            position[t, 1] = position[s, 1] + length[e] * turn[3]
            position[t, 2] = position[s, 2] + length[e] * turn[6]


@kernel
def _link_motion(joint_map, joint_base, hx, hy, hz, rx, ry, rz, ax, ay, az, p, e, omega, alpha):
    """The world angular velocity and acceleration of link e (ox, oy, oz, lx, ly, lz), also
    written to omega[e], alpha[e] (E, 3): its joint's rates r and accelerations a through
    the joint map and base (9-tuples; h the rate-squared term ``djl``), plus its parent
    p's (p >= 0, already written: parents come first)."""
    a_, b_ = joint_map, joint_base
    wx = a_[0] * rx + a_[1] * ry + a_[2] * rz  # the joint's world angular velocity
    wy = a_[3] * rx + a_[4] * ry + a_[5] * rz
    wz = a_[6] * rx + a_[7] * ry + a_[8] * rz
    bx = b_[0] * hx + b_[1] * hy + b_[2] * hz + a_[0] * ax + a_[1] * ay + a_[2] * az
    by = b_[3] * hx + b_[4] * hy + b_[5] * hz + a_[3] * ax + a_[4] * ay + a_[5] * az
    bz = b_[6] * hx + b_[7] * hy + b_[8] * hz + a_[6] * ax + a_[7] * ay + a_[8] * az
    if p >= 0:
        cx, cy, cz = cross3(omega[p, 0], omega[p, 1], omega[p, 2], wx, wy, wz)
        ox, oy, oz = omega[p, 0] + wx, omega[p, 1] + wy, omega[p, 2] + wz
        lx, ly, lz = alpha[p, 0] + cx + bx, alpha[p, 1] + cy + by, alpha[p, 2] + cz + bz
    else:
        ox, oy, oz, lx, ly, lz = wx, wy, wz, bx, by, bz
    omega[e, 0], omega[e, 1], omega[e, 2] = ox, oy, oz
    alpha[e, 0], alpha[e, 1], alpha[e, 2] = lx, ly, lz
    return ox, oy, oz, lx, ly, lz


@kernel
def _point_motion(ox, oy, oz, lx, ly, lz, dx, dy, dz):
    """Velocity and the two acceleration terms of the offset d (world) on a link turning at
    omega o with angular acceleration l, relative to the link's start: o x d, l x d and
    o x (o x d) (kept apart: the callers add them in their own order)."""
    ux, uy, uz = cross3(ox, oy, oz, dx, dy, dz)
    uux, uuy, uuz = cross3(ox, oy, oz, ux, uy, uz)
    gx, gy, gz = cross3(lx, ly, lz, dx, dy, dz)
    return ux, uy, uz, gx, gy, gz, uux, uuy, uuz


@kernel
def motion(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame, joint_base,
           joint_map, rotation, coefficient, rate, direction, node_velocity, frame_velocity,
           node_acceleration, frame_acceleration):
    """Velocities and accelerations of the points for coordinate rates ``rate`` (M,) and
    coordinate accelerations ``direction`` (M,): velocity J rate, acceleration
    J direction + (dJ/dt) rate. Writes node_velocity (N, 3), frame_velocity (E, 2, 3),
    node_acceleration (N, 3), frame_acceleration (E, 2, 3); clamped nodes get zeros.
    """
    node_velocity[:] = 0.0
    node_acceleration[:] = 0.0
    edge_count = parent.size
    omega = np.empty((edge_count, 3))  # written before read: parents come first
    alpha = np.empty((edge_count, 3))
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            rx, ry, rz = joint_vector(theta_modes, e, k0, m, rate)
            ax, ay, az = joint_vector(theta_modes, e, k0, m, direction)
            tx, ty, tz = djl(rotation[e, 0], rotation[e, 1], rotation[e, 2], coefficient[e, 1],
                              coefficient[e, 2], coefficient[e, 3], coefficient[e, 4], rx, ry,
                              rz, rx, ry, rz)
            ox, oy, oz, lx, ly, lz = _link_motion(
                load9(joint_map, e), load9(joint_base, e), tx, ty, tz, rx, ry, rz, ax, ay, az,
                parent[e], e, omega, alpha)
            s, t = start[e], end[e]
            for point in range(3):  # the link's end (its arm), then its y and z axes
                scale = length[e] if point == 0 else 1.0
                ux, uy, uz, gx, gy, gz, uux, uuy, uuz = _point_motion(
                    ox, oy, oz, lx, ly, lz, scale * frame[e, 0, point],
                    scale * frame[e, 1, point], scale * frame[e, 2, point])
                if point == 0:
                    node_velocity[t, 0] = node_velocity[s, 0] + ux
                    node_velocity[t, 1] = node_velocity[s, 1] + uy
                    node_velocity[t, 2] = node_velocity[s, 2] + uz
                    node_acceleration[t, 0] = node_acceleration[s, 0] + gx + uux
                    node_acceleration[t, 1] = node_acceleration[s, 1] + gy + uuy
                    node_acceleration[t, 2] = node_acceleration[s, 2] + gz + uuz
                else:
                    frame_velocity[e, point - 1, 0] = ux
                    frame_velocity[e, point - 1, 1] = uy
                    frame_velocity[e, point - 1, 2] = uz
                    frame_acceleration[e, point - 1, 0] = gx + uux
                    frame_acceleration[e, point - 1, 1] = gy + uuy
                    frame_acceleration[e, point - 1, 2] = gz + uuz


@kernel
def positions(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q,
              rest_position, position, frame):
    """``pose``'s position (N, 3) and frame (E, 3, 3) alone (the same arithmetic)."""
    copy2(position, rest_position)
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            tx, ty, tz = joint_vector(theta_modes, e, k0, m, q)
            t2 = tx * tx + ty * ty + tz * tz
            if t2 < SERIES_T2:
                first, second = horner(SERIES_A, t2), horner(SERIES_B, t2)
            else:
                t = math.sqrt(t2)
                first, second = math.sin(t) / t, (1.0 - math.cos(t)) / t2
            p = parent[e]
            base = load9(relative, e)
            if p >= 0:
                base = product9(load9(frame, p), base)
            turn = product9(base, quadratic9(tx, ty, tz, first, second))
            store9(frame, e, turn)
            s, t = start[e], end[e]
            position[t, 0] = position[s, 0] + length[e] * turn[0]
            position[t, 1] = position[s, 1] + length[e] * turn[3]
            position[t, 2] = position[s, 2] + length[e] * turn[6]


@kernel
def pose_motion(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes,
                 q, rate, direction, rest_position, position, frame, joint_map,
                 node_velocity, frame_velocity, node_acceleration, frame_acceleration, omega,
                 alpha):
    """``pose`` at q (position, frame, joint_map only: the rest is for the Newton matrix,
    whose rare builds pose again), then ``motion`` at (rate, direction), in one pass down
    the trees (the same arithmetic: the link's frames stay in registers); omega, alpha
    (E, 3): scratch."""
    copy2(position, rest_position)
    node_velocity[:] = 0.0
    node_acceleration[:] = 0.0
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            tx = ty = tz = rx = ry = rz = ax = ay = az = 0.0
            for k in range(m):  # the three sums of ``joint_vector`` in one sweep of Theta_e
                c0, c1, c2 = theta_modes[e, 0, k], theta_modes[e, 1, k], theta_modes[e, 2, k]
                value = q[k0 + k]
                tx += c0 * value
                ty += c1 * value
                tz += c2 * value
                value = rate[k0 + k]
                rx += c0 * value
                ry += c1 * value
                rz += c2 * value
                value = direction[k0 + k]
                ax += c0 * value
                ay += c1 * value
                az += c2 * value
            co = rotation_terms(tx * tx + ty * ty + tz * tz)
            p = parent[e]
            b_ = load9(relative, e)
            if p >= 0:
                b_ = product9(load9(frame, p), b_)
            turn = product9(b_, quadratic9(tx, ty, tz, co[0], co[1]))
            store9(frame, e, turn)
            a_ = product9(b_, quadratic9(tx, ty, tz, co[1], co[2]))
            store9(joint_map, e, a_)
            s, t = start[e], end[e]
            le = length[e]
            position[t, 0] = position[s, 0] + le * turn[0]
            position[t, 1] = position[s, 1] + le * turn[3]
            position[t, 2] = position[s, 2] + le * turn[6]
            # ``motion``
            hx, hy, hz = djl(tx, ty, tz, co[1], co[2], co[3], co[4], rx, ry, rz, rx, ry, rz)
            ox, oy, oz, lx, ly, lz = _link_motion(a_, b_, hx, hy, hz, rx, ry, rz, ax, ay, az,
                                                  p, e, omega, alpha)
            # the link's end (its arm), then its y and z axes
            ux, uy, uz, gx, gy, gz, uux, uuy, uuz = _point_motion(
                ox, oy, oz, lx, ly, lz, le * turn[0], le * turn[3], le * turn[6])
            node_velocity[t, 0] = node_velocity[s, 0] + ux
            node_velocity[t, 1] = node_velocity[s, 1] + uy
            node_velocity[t, 2] = node_velocity[s, 2] + uz
            node_acceleration[t, 0] = node_acceleration[s, 0] + gx + uux
            node_acceleration[t, 1] = node_acceleration[s, 1] + gy + uuy
            node_acceleration[t, 2] = node_acceleration[s, 2] + gz + uuz
            for axis in range(2):
                ux, uy, uz, gx, gy, gz, uux, uuy, uuz = _point_motion(
                    ox, oy, oz, lx, ly, lz, turn[axis + 1], turn[axis + 4], turn[axis + 7])
                frame_velocity[e, axis, 0] = ux
                frame_velocity[e, axis, 1] = uy
                frame_velocity[e, axis, 2] = uz
                frame_acceleration[e, axis, 0] = gx + uux
                frame_acceleration[e, axis, 1] = gy + uuy
                frame_acceleration[e, axis, 2] = gz + uuz


@kernel
def node_rotations(clamped, first_child, incoming, rest_frame, frame, rotation, out):
    """out (N, 3): rotation vectors of the node frames (rad) at a pose (``pose``'s frame
    (E, 3, 3) and joint rotation vectors (E, 3)): zero at clamped nodes, the rotation of
    the incoming link at free ends and branching nodes (their virtual link), elsewhere
    halfway through the joint to the next link: Q_c exp(-theta_c / 2) Q_c0^T."""
    for n in range(clamped.size):
        if clamped[n]:
            out[n, 0] = out[n, 1] = out[n, 2] = 0.0
            continue
        c = first_child[n]
        if c >= 0:
            tx, ty, tz = -0.5 * rotation[c, 0], -0.5 * rotation[c, 1], -0.5 * rotation[c, 2]
            co = rotation_terms(tx * tx + ty * ty + tz * tz)
            turn = product9(load9(frame, c), quadratic9(tx, ty, tz, co[0], co[1]))
        else:
            c = incoming[n]
            turn = load9(frame, c)
        r0 = rest_frame[c]  # turn r0^T, row-major
        x, y, z = log_vector((
            turn[0] * r0[0, 0] + turn[1] * r0[0, 1] + turn[2] * r0[0, 2],
            turn[0] * r0[1, 0] + turn[1] * r0[1, 1] + turn[2] * r0[1, 2],
            turn[0] * r0[2, 0] + turn[1] * r0[2, 1] + turn[2] * r0[2, 2],
            turn[3] * r0[0, 0] + turn[4] * r0[0, 1] + turn[5] * r0[0, 2],
            turn[3] * r0[1, 0] + turn[4] * r0[1, 1] + turn[5] * r0[1, 2],
            turn[3] * r0[2, 0] + turn[4] * r0[2, 1] + turn[5] * r0[2, 2],
            turn[6] * r0[0, 0] + turn[7] * r0[0, 1] + turn[8] * r0[0, 2],
            turn[6] * r0[1, 0] + turn[7] * r0[1, 1] + turn[8] * r0[1, 2],
            turn[6] * r0[2, 0] + turn[7] * r0[2, 1] + turn[8] * r0[2, 2]))
        out[n, 0], out[n, 1], out[n, 2] = x, y, z
