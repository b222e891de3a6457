"""The modal chain's mass, generalized forces and their derivatives (``rodsim.methods.chain``).

Along mode k the points move by Omega_ek x (x - x_start) summed over the joints on their
path, Omega the running sum of a_ek = A_e Theta_ek (``rodsim.methods.chain.kinematics``).
Generalized forces of point loads lambda are sum_e a_e^T tau_e with tau_e the moment of
the loads beyond joint e about its node (backward pass); their derivative at fixed lambda
(the geometric stiffness) needs the derivative of J_l (``series.djl``). The mass is
M(q) = J(q)^T M J(q) of the links' exact rigid-body energy.
"""

from __future__ import annotations

import math

import numpy as np

from rodsim.methods.chain.series import (
    copy2,
    cross3,
    djl_apply,
    djl_form,
    joint_vector,
    kernel,
    load9,
)


@kernel
def generalized(parent, start, end, load_end, theta_modes, tree_edges, tree_modes, position,
                frame, joint_map, node_load, frame_load, node_moment, out, subtree_force,
                subtree_moment):
    """out (M,) = J^T lambda: the generalized force of point loads ``node_load`` (N, 3) on the
    nodes, ``frame_load`` (E, 2, 3) on the links' y and z axes and pure moments
    ``node_moment`` (N, 3) on the nodes, a node's loads carried by the link that
    ``load_end`` names it for (-1: none). Also writes subtree_force (E, 3)
    (the node loads beyond each joint) and subtree_moment (E, 3) (their moment about the
    joint's node, pure moments included)."""
    out[:] = 0.0
    subtree_force[:] = 0.0
    subtree_moment[:] = 0.0
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree + 1] - 1, tree_edges[tree] - 1, -1):
            s, t, owner = start[e], end[e], load_end[e]
            fx, fy, fz = subtree_force[e, 0], subtree_force[e, 1], subtree_force[e, 2]
            mx, my, mz = subtree_moment[e, 0], subtree_moment[e, 1], subtree_moment[e, 2]
            if owner >= 0:
                fx, fy, fz = fx + node_load[owner, 0], fy + node_load[owner, 1], fz + node_load[
                    owner, 2]
                mx, my, mz = (mx + node_moment[owner, 0], my + node_moment[owner, 1],
                              mz + node_moment[owner, 2])
            cx, cy, cz = cross3(position[t, 0] - position[s, 0], position[t, 1] - position[s, 1],
                                 position[t, 2] - position[s, 2], fx, fy, fz)
            mx, my, mz = mx + cx, my + cy, mz + cz
            for axis in range(2):
                cx, cy, cz = cross3(frame[e, 0, axis + 1], frame[e, 1, axis + 1],
                                     frame[e, 2, axis + 1], frame_load[e, axis, 0],
                                     frame_load[e, axis, 1], frame_load[e, axis, 2])
                mx, my, mz = mx + cx, my + cy, mz + cz
            subtree_force[e, 0], subtree_force[e, 1], subtree_force[e, 2] = fx, fy, fz
            subtree_moment[e, 0], subtree_moment[e, 1], subtree_moment[e, 2] = mx, my, mz
            p = parent[e]
            if p >= 0:
                subtree_force[p, 0] += fx
                subtree_force[p, 1] += fy
                subtree_force[p, 2] += fz
                subtree_moment[p, 0] += mx
                subtree_moment[p, 1] += my
                subtree_moment[p, 2] += mz
            a_ = load9(joint_map, e)
            gx = a_[0] * mx + a_[3] * my + a_[6] * mz
            gy = a_[1] * mx + a_[4] * my + a_[7] * mz
            gz = a_[2] * mx + a_[5] * my + a_[8] * mz
            for k in range(m):
                out[k0 + k] += (theta_modes[e, 0, k] * gx + theta_modes[e, 1, k] * gy
                                + theta_modes[e, 2, k] * gz)


@kernel
def jacobian(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame,
             joint_map, joint_axis, joint_omega, node_jacobian, frame_jacobian):
    """Point Jacobians along the tree's modes (local mode index, m_t columns used):
    joint_axis (E, 3, m) a_e = A_e Theta_e, joint_omega (E, 3, m) their running sums,
    node_jacobian (N, 3, m) (zero for clamped nodes), frame_jacobian (E, 2, 3, m)."""
    node_jacobian[:] = 0.0
    arm = np.empty(3)
    for tree in range(tree_edges.size - 1):
        m = tree_modes[tree + 1] - tree_modes[tree]
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            p = parent[e]
            for i in range(3):
                for k in range(m):
                    value = (joint_map[e, i, 0] * theta_modes[e, 0, k]
                             + joint_map[e, i, 1] * theta_modes[e, 1, k]
                             + joint_map[e, i, 2] * theta_modes[e, 2, k])
                    joint_axis[e, i, k] = value
                    joint_omega[e, i, k] = value + (joint_omega[p, i, k] if p >= 0 else 0.0)
            s, t = start[e], end[e]
            for i in range(3):
                arm[i] = length[e] * frame[e, i, 0]
            w = joint_omega[e]
            js, jt = node_jacobian[s], node_jacobian[t]
            for k in range(m):
                jt[0, k] = js[0, k] + w[1, k] * arm[2] - w[2, k] * arm[1]
                jt[1, k] = js[1, k] + w[2, k] * arm[0] - w[0, k] * arm[2]
                jt[2, k] = js[2, k] + w[0, k] * arm[1] - w[1, k] * arm[0]
            for axis in range(2):
                for i in range(3):
                    arm[i] = frame[e, i, axis + 1]
                for k in range(m):
                    frame_jacobian[e, axis, 0, k] = w[1, k] * arm[2] - w[2, k] * arm[1]
                    frame_jacobian[e, axis, 1, k] = w[2, k] * arm[0] - w[0, k] * arm[2]
                    frame_jacobian[e, axis, 2, k] = w[0, k] * arm[1] - w[1, k] * arm[0]


@kernel
def tree_products(left, right, tree_edges, tree_modes, out):
    """out[tree] (T, m, m) += left^T right over each tree's rows, the rows of its edges
    (``left.shape[0] // E`` rows an edge). Plain loops, not BLAS: the same sums in the
    same order compiled or interpreted (``rodsim.methods.compiled.interpreted``), and
    these products are built only when the Newton matrix is renewed."""
    rows_per_edge = left.shape[0] // tree_edges[tree_edges.size - 1]
    for tree in range(tree_edges.size - 1):
        m = tree_modes[tree + 1] - tree_modes[tree]
        r0, r1 = rows_per_edge * tree_edges[tree], rows_per_edge * tree_edges[tree + 1]
        for k in range(m):
            for l2 in range(m):
                total = 0.0
                for r in range(r0, r1):
                    total += left[r, k] * right[r, l2]
                out[tree, k, l2] += total


@kernel
def mass_rows(start, end, edge_mass, section_inertia, node_jacobian, frame_jacobian):
    """(15 E, m) rows L^T J with M = L L^T: the consistent mass of every rigid link
    (m_e / 6 [[2, 1], [1, 2]] on its two nodes: rows sqrt(m_e / 6) times J_s + J_t, J_s
    and J_t) and the section inertia of its two axes."""
    edge_count = start.size
    m_max = node_jacobian.shape[2]
    rows = np.empty((15 * edge_count, m_max))
    for e in range(edge_count):
        js = node_jacobian[start[e]]
        jt = node_jacobian[end[e]]
        w = math.sqrt(edge_mass[e] / 6.0)
        sy, sz = math.sqrt(section_inertia[e, 0]), math.sqrt(section_inertia[e, 1])
        r = 15 * e
        for i in range(3):
            for k in range(m_max):
                rows[r + i, k] = w * (js[i, k] + jt[i, k])
                rows[r + 3 + i, k] = w * js[i, k]
                rows[r + 6 + i, k] = w * jt[i, k]
                rows[r + 9 + i, k] = sy * frame_jacobian[e, 0, i, k]
                rows[r + 12 + i, k] = sz * frame_jacobian[e, 1, i, k]
    return rows


@kernel
def mass_matrix(start, end, edge_mass, section_inertia, tree_edges, tree_modes, node_jacobian,
                frame_jacobian, out):
    """out[tree] (T, m, m) += J^T M J of each tree (``mass_rows``)."""
    rows = mass_rows(start, end, edge_mass, section_inertia, node_jacobian, frame_jacobian)
    tree_products(rows, rows, tree_edges, tree_modes, out)


@kernel
def rate_derivative(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame,
                    joint_base, joint_map, rotation, coefficient, joint_axis, joint_omega,
                    rate, node_out, frame_out):
    """d(bias acceleration)/d(rate_k) of the points: node_out (N, 3, m), frame_out
    (E, 2, 3, m), where the bias is (dJ/dt) rate (``motion`` with no direction); J^T M
    times this is the gyroscopic (Coriolis) matrix."""
    node_out[:] = 0.0
    edge_count = parent.size
    m_max = theta_modes.shape[2]
    omega = np.zeros((edge_count, 3))
    dalpha = np.zeros((edge_count, 3, m_max))
    joint_rate = np.empty(3)
    column = np.empty(3)
    first = np.empty(3)
    second = np.empty(3)
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            joint_rate[0], joint_rate[1], joint_rate[2] = joint_vector(theta_modes, e, k0, m, rate)
            rx = (joint_map[e, 0, 0] * joint_rate[0] + joint_map[e, 0, 1] * joint_rate[1]
                  + joint_map[e, 0, 2] * joint_rate[2])
            ry = (joint_map[e, 1, 0] * joint_rate[0] + joint_map[e, 1, 1] * joint_rate[1]
                  + joint_map[e, 1, 2] * joint_rate[2])
            rz = (joint_map[e, 2, 0] * joint_rate[0] + joint_map[e, 2, 1] * joint_rate[1]
                  + joint_map[e, 2, 2] * joint_rate[2])
            p = parent[e]
            if p >= 0:
                px, py, pz = omega[p, 0], omega[p, 1], omega[p, 2]
            else:
                px, py, pz = 0.0, 0.0, 0.0
            omega[e, 0], omega[e, 1], omega[e, 2] = px + rx, py + ry, pz + rz
            ox, oy, oz = omega[e, 0], omega[e, 1], omega[e, 2]
            ax_, ay_, az_ = length[e] * frame[e, 0, 0], length[e] * frame[e, 1, 0], length[
                e] * frame[e, 2, 0]
            wrx, wry, wrz = cross3(ox, oy, oz, ax_, ay_, az_)
            s, t = start[e], end[e]
            for k in range(m):
                for i in range(3):
                    column[i] = theta_modes[e, i, k]
                djl_apply(rotation[e], coefficient[e], column, joint_rate, first)
                djl_apply(rotation[e], coefficient[e], joint_rate, column, second)
                bx = (joint_base[e, 0, 0] * (first[0] + second[0])
                      + joint_base[e, 0, 1] * (first[1] + second[1])
                      + joint_base[e, 0, 2] * (first[2] + second[2]))
                by = (joint_base[e, 1, 0] * (first[0] + second[0])
                      + joint_base[e, 1, 1] * (first[1] + second[1])
                      + joint_base[e, 1, 2] * (first[2] + second[2]))
                bz = (joint_base[e, 2, 0] * (first[0] + second[0])
                      + joint_base[e, 2, 1] * (first[1] + second[1])
                      + joint_base[e, 2, 2] * (first[2] + second[2]))
                akx, aky, akz = joint_axis[e, 0, k], joint_axis[e, 1, k], joint_axis[e, 2, k]
                c1 = cross3(px, py, pz, akx, aky, akz)
                if p >= 0:
                    c2 = cross3(joint_omega[p, 0, k], joint_omega[p, 1, k],
                                 joint_omega[p, 2, k], rx, ry, rz)
                    dax = dalpha[p, 0, k] + c1[0] + c2[0] + bx
                    day = dalpha[p, 1, k] + c1[1] + c2[1] + by
                    daz = dalpha[p, 2, k] + c1[2] + c2[2] + bz
                else:
                    dax, day, daz = c1[0] + bx, c1[1] + by, c1[2] + bz
                dalpha[e, 0, k], dalpha[e, 1, k], dalpha[e, 2, k] = dax, day, daz
                wx, wy, wz = joint_omega[e, 0, k], joint_omega[e, 1, k], joint_omega[e, 2, k]
                # d/dv_k of alpha x r + omega x (omega x r)
                t1 = cross3(dax, day, daz, ax_, ay_, az_)
                t2 = cross3(wx, wy, wz, wrx, wry, wrz)
                wkr = cross3(wx, wy, wz, ax_, ay_, az_)
                t3 = cross3(ox, oy, oz, wkr[0], wkr[1], wkr[2])
                node_out[t, 0, k] = node_out[s, 0, k] + t1[0] + t2[0] + t3[0]
                node_out[t, 1, k] = node_out[s, 1, k] + t1[1] + t2[1] + t3[1]
                node_out[t, 2, k] = node_out[s, 2, k] + t1[2] + t2[2] + t3[2]
                for axis in range(2):
                    dx, dy, dz = frame[e, 0, axis + 1], frame[e, 1, axis + 1], frame[
                        e, 2, axis + 1]
                    wd = cross3(ox, oy, oz, dx, dy, dz)
                    u1 = cross3(dax, day, daz, dx, dy, dz)
                    u2 = cross3(wx, wy, wz, wd[0], wd[1], wd[2])
                    wkd = cross3(wx, wy, wz, dx, dy, dz)
                    u3 = cross3(ox, oy, oz, wkd[0], wkd[1], wkd[2])
                    frame_out[e, axis, 0, k] = u1[0] + u2[0] + u3[0]
                    frame_out[e, axis, 1, k] = u1[1] + u2[1] + u3[1]
                    frame_out[e, axis, 2, k] = u1[2] + u2[2] + u3[2]


@kernel
def geometric_stiffness(parent, start, load_end, theta_modes, tree_edges, tree_modes, frame,
                        joint_base, rotation, coefficient, joint_axis, joint_omega,
                        node_jacobian, frame_jacobian, node_load, frame_load, subtree_force,
                        subtree_moment, out):
    """out[tree] (T, m, m) += d(J^T lambda)/dq at fixed loads lambda (those passed to
    ``generalized``, whose subtree sums are given): the geometric stiffness,

        sum_e a_e^T U_e - (S_e x a_e)^T J_start + (a_e x tau_e)^T Omega_parent
              + Theta_e^T N_e Theta_e,

    U_e the subtree sum of J_p x lambda_p, S_e and tau_e the subtree force and moment,
    N_e the form of D J_l against B_e^T tau_e; stacked as 12 rows per edge on each side of
    one product. Symmetric for point forces (a Hessian), not for pure moments (dead
    moments are not conservative)."""
    edge_count = parent.size
    m_max = theta_modes.shape[2]
    under = np.zeros((edge_count, 3, m_max))  # sum over the subtree of J_p x lambda_p
    left = np.zeros((12 * edge_count, m_max))
    right = np.zeros((12 * edge_count, m_max))
    form = np.empty((3, 3))
    w = np.empty(3)
    for tree in range(tree_edges.size - 1):
        m = tree_modes[tree + 1] - tree_modes[tree]
        for e in range(tree_edges[tree + 1] - 1, tree_edges[tree] - 1, -1):
            t = load_end[e]
            weight = 1.0 if t >= 0 else 0.0  # a node's loads count on one link only
            lam = node_load[max(t, 0)]
            jt = node_jacobian[max(t, 0)]
            u = under[e]
            fy, fz = frame_jacobian[e, 0], frame_jacobian[e, 1]
            ly, lz = frame_load[e, 0], frame_load[e, 1]
            for k in range(m):
                u[0, k] += (weight * (jt[1, k] * lam[2] - jt[2, k] * lam[1]) + fy[1, k] * ly[2]
                            - fy[2, k] * ly[1] + fz[1, k] * lz[2] - fz[2, k] * lz[1])
                u[1, k] += (weight * (jt[2, k] * lam[0] - jt[0, k] * lam[2]) + fy[2, k] * ly[0]
                            - fy[0, k] * ly[2] + fz[2, k] * lz[0] - fz[0, k] * lz[2])
                u[2, k] += (weight * (jt[0, k] * lam[1] - jt[1, k] * lam[0]) + fy[0, k] * ly[1]
                            - fy[1, k] * ly[0] + fz[0, k] * lz[1] - fz[1, k] * lz[0])
            p = parent[e]
            if p >= 0:
                for i in range(3):
                    for k in range(m):
                        under[p, i, k] += u[i, k]
            a = joint_axis[e]
            tau = subtree_moment[e]
            force = subtree_force[e]
            js = node_jacobian[start[e]]
            for i in range(3):
                w[i] = (joint_base[e, 0, i] * tau[0] + joint_base[e, 1, i] * tau[1]
                        + joint_base[e, 2, i] * tau[2])
            djl_form(rotation[e], coefficient[e], w, form)
            th = theta_modes[e]
            r = 12 * e
            for k in range(m):
                ax, ay, az = a[0, k], a[1, k], a[2, k]
                cax, cay, caz = cross3(ax, ay, az, tau[0], tau[1], tau[2])
                csx, csy, csz = cross3(force[0], force[1], force[2], ax, ay, az)
                left[r, k], left[r + 1, k], left[r + 2, k] = ax, ay, az
                left[r + 3, k], left[r + 4, k], left[r + 5, k] = -csx, -csy, -csz
                left[r + 6, k], left[r + 7, k], left[r + 8, k] = cax, cay, caz
                for i in range(3):
                    left[r + 9 + i, k] = th[i, k]
                    right[r + i, k] = u[i, k]
                    right[r + 3 + i, k] = js[i, k]
                    right[r + 6 + i, k] = joint_omega[p, i, k] if p >= 0 else 0.0
                    right[r + 9 + i, k] = (form[i, 0] * th[0, k] + form[i, 1] * th[1, k]
                                           + form[i, 2] * th[2, k])
    tree_products(left, right, tree_edges, tree_modes, out)


@kernel
def consistent_mass(start, end, edge_mass, section_inertia, node_value, frame_value,
                    node_out, frame_out):
    """node_out (N, 3) = M node_value (the links' consistent mass), frame_out (E, 2, 3) =
    section inertia times frame_value; clamped nodes get their share too (unused)."""
    node_out[:] = 0.0
    for e in range(start.size):
        s, t = start[e], end[e]
        w = edge_mass[e] / 6.0
        for i in range(3):
            node_out[s, i] += w * (2.0 * node_value[s, i] + node_value[t, i])
            node_out[t, i] += w * (node_value[s, i] + 2.0 * node_value[t, i])
            frame_out[e, 0, i] = section_inertia[e, 0] * frame_value[e, 0, i]
            frame_out[e, 1, i] = section_inertia[e, 1] * frame_value[e, 1, i]


@kernel
def world_loads(load_end, rest_frame, frame, node_force, node_torque, follower, has_follower,
                force_out, torque_out):
    """World node forces and moments: the world ones plus the follower ones (``follower``
    (N, 6) in the node frames) turned by the frame of the link that carries each node's
    loads (``load_end``), Q_e Q_e0^T."""
    copy2(force_out, node_force)
    copy2(torque_out, node_torque)
    if not has_follower:
        return
    turn = np.empty((3, 3))
    for e in range(load_end.size):
        t = load_end[e]
        if t < 0:
            continue
        for i in range(3):
            for j in range(3):
                turn[i, j] = (frame[e, i, 0] * rest_frame[e, j, 0]
                              + frame[e, i, 1] * rest_frame[e, j, 1]
                              + frame[e, i, 2] * rest_frame[e, j, 2])
        for i in range(3):
            for j in range(3):
                force_out[t, i] += turn[i, j] * follower[t, j]
                torque_out[t, i] += turn[i, j] * follower[t, 3 + j]


@kernel
def bias_derivative(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame,
                    joint_base, joint_map, rotation, coefficient, joint_omega, rate, node_out,
                    frame_out):
    """d(bias acceleration)/dq_k of the points at fixed coordinate rates ``rate``:
    node_out (N, 3, m), frame_out (E, 2, 3, m), the bias being H[rate, rate] = (dJ/dt)
    rate (``motion`` with no direction). Exact but for the second derivative of J_l,
    taken at theta = 0 (D^2 J_l[w, v] v = v x (w x v) / 6): it only shapes the Newton
    matrix."""
    node_out[:] = 0.0
    edge_count = parent.size
    m_max = theta_modes.shape[2]
    omega = np.zeros((edge_count, 3))
    alpha = np.zeros((edge_count, 3))
    domega = np.zeros((edge_count, 3, m_max))
    dalpha = np.zeros((edge_count, 3, m_max))
    joint_rate = np.empty(3)
    column = np.empty(3)
    twist = np.empty(3)
    quad = np.empty(3)
    rel = np.empty(3)
    d2 = np.empty(3)
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            joint_rate[0], joint_rate[1], joint_rate[2] = joint_vector(theta_modes, e, k0, m, rate)
            djl_apply(rotation[e], coefficient[e], joint_rate, joint_rate, twist)
            for i in range(3):
                rel[i] = (joint_map[e, i, 0] * joint_rate[0] + joint_map[e, i, 1] * joint_rate[1]
                          + joint_map[e, i, 2] * joint_rate[2])
                quad[i] = (joint_base[e, i, 0] * twist[0] + joint_base[e, i, 1] * twist[1]
                           + joint_base[e, i, 2] * twist[2])
            p = parent[e]
            if p >= 0:
                px, py, pz = omega[p, 0], omega[p, 1], omega[p, 2]
                c = cross3(px, py, pz, rel[0], rel[1], rel[2])
                for i in range(3):
                    omega[e, i] = omega[p, i] + rel[i]
                    alpha[e, i] = alpha[p, i] + c[i] + quad[i]
            else:
                px, py, pz = 0.0, 0.0, 0.0
                for i in range(3):
                    omega[e, i] = rel[i]
                    alpha[e, i] = quad[i]
            ox, oy, oz = omega[e, 0], omega[e, 1], omega[e, 2]
            lx, ly_, lz = alpha[e, 0], alpha[e, 1], alpha[e, 2]
            rx, ry, rz = length[e] * frame[e, 0, 0], length[e] * frame[e, 1, 0], length[
                e] * frame[e, 2, 0]
            s, t = start[e], end[e]
            for k in range(m):
                for i in range(3):
                    column[i] = theta_modes[e, i, k]
                djl_apply(rotation[e], coefficient[e], column, joint_rate, twist)
                if p >= 0:
                    wpx, wpy, wpz = joint_omega[p, 0, k], joint_omega[p, 1, k], joint_omega[
                        p, 2, k]
                else:
                    wpx, wpy, wpz = 0.0, 0.0, 0.0
                c1 = cross3(wpx, wpy, wpz, rel[0], rel[1], rel[2])
                dax_ = (c1[0] + joint_base[e, 0, 0] * twist[0] + joint_base[e, 0, 1] * twist[1]
                        + joint_base[e, 0, 2] * twist[2])
                day_ = (c1[1] + joint_base[e, 1, 0] * twist[0] + joint_base[e, 1, 1] * twist[1]
                        + joint_base[e, 1, 2] * twist[2])
                daz_ = (c1[2] + joint_base[e, 2, 0] * twist[0] + joint_base[e, 2, 1] * twist[1]
                        + joint_base[e, 2, 2] * twist[2])  # d(A theta')/dq_k
                # v x (w x v) / 6 in the joint's frame, turned to the world by B.
                wv = cross3(column[0], column[1], column[2], joint_rate[0], joint_rate[1],
                             joint_rate[2])
                vwv = cross3(joint_rate[0], joint_rate[1], joint_rate[2], wv[0], wv[1], wv[2])
                for i in range(3):
                    d2[i] = (joint_base[e, i, 0] * vwv[0] + joint_base[e, i, 1] * vwv[1]
                             + joint_base[e, i, 2] * vwv[2]) / 6.0
                c2 = cross3(px, py, pz, dax_, day_, daz_)
                c3 = cross3(wpx, wpy, wpz, quad[0], quad[1], quad[2])
                if p >= 0:
                    c4 = cross3(domega[p, 0, k], domega[p, 1, k], domega[p, 2, k], rel[0],
                                 rel[1], rel[2])
                    for i in range(3):
                        domega[e, i, k] = domega[p, i, k]
                        dalpha[e, i, k] = dalpha[p, i, k] + c4[i]
                else:
                    for i in range(3):
                        domega[e, i, k] = 0.0
                        dalpha[e, i, k] = 0.0
                domega[e, 0, k] += dax_
                domega[e, 1, k] += day_
                domega[e, 2, k] += daz_
                for i in range(3):
                    dalpha[e, i, k] += c2[i] + c3[i] + d2[i]
                dwx, dwy, dwz = domega[e, 0, k], domega[e, 1, k], domega[e, 2, k]
                dlx, dly, dlz = dalpha[e, 0, k], dalpha[e, 1, k], dalpha[e, 2, k]
                wkx, wky, wkz = joint_omega[e, 0, k], joint_omega[e, 1, k], joint_omega[e, 2, k]
                for point in range(3):
                    if point == 0:
                        vx, vy, vz = rx, ry, rz
                    else:
                        vx, vy, vz = frame[e, 0, point], frame[e, 1, point], frame[e, 2, point]
                    dv = cross3(wkx, wky, wkz, vx, vy, vz)  # d(point vector)/dq_k
                    t1 = cross3(dlx, dly, dlz, vx, vy, vz)
                    t2 = cross3(lx, ly_, lz, dv[0], dv[1], dv[2])
                    ov = cross3(ox, oy, oz, vx, vy, vz)
                    t3 = cross3(dwx, dwy, dwz, ov[0], ov[1], ov[2])
                    dov = cross3(dwx, dwy, dwz, vx, vy, vz)
                    t4 = cross3(ox, oy, oz, dov[0], dov[1], dov[2])
                    odv = cross3(ox, oy, oz, dv[0], dv[1], dv[2])
                    t5 = cross3(ox, oy, oz, odv[0], odv[1], odv[2])
                    if point == 0:
                        for i in range(3):
                            node_out[t, i, k] = (node_out[s, i, k] + t1[i] + t2[i] + t3[i]
                                                 + t4[i] + t5[i])
                    else:
                        for i in range(3):
                            frame_out[e, point - 1, i, k] = t1[i] + t2[i] + t3[i] + t4[i] + t5[i]
