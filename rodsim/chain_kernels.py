"""The per-edge loops of the modal chain (``rodsim.chain``), compiled with numba.

The chain is a forest of rigid links (the graph's edges) hinged at the nodes. Edge e has
a parent edge p (or the clamp) and a joint rotation vector theta_e = Theta_e q_t, with
q_t the reduced coordinates of its tree t; its world frame (columns: local x, y, z) is

    Q_e = B_e exp([theta_e]),   B_e = Q_p C_e   (C_e: the rest frame of e in p's frame),

and its end node sits at x_end = x_start + l_e Q_e e_x. The kinematic state of the chain
is described by "points": the node positions (N, 3) and the edges' local y and z axes
(E, 2, 3), whose rates carry the rotary inertia of the cross-sections.

Derivatives (A_e = B_e J_l(theta_e), J_l the SO(3) left Jacobian): joint e turns its
subtree about x_start with the world angular velocity A_e theta_e', so along mode k the
points move by Omega_ek x (x - x_start) summed over the joints on their path, Omega the
running sum of a_ek = A_e Theta_ek. Generalized forces of point loads lambda are
sum_e a_e^T tau_e with tau_e the moment of the loads beyond joint e about its node
(backward pass); their derivative at fixed lambda (the geometric stiffness) needs the
derivative of J_l, written here in closed form:

    D J_l(theta)[v] u = beta (theta.v) theta x u + b v x u + gamma (theta.v) theta x (theta x u)
                        + c (v x (theta x u) + theta x (v x u)),

with a = sin t / t, b = (1 - cos t) / t^2, c = (t - sin t) / t^3, beta = b'(t) / t,
gamma = c'(t) / t, t = |theta|, all from Taylor series below ``SERIES_ANGLE``.

Each function is a plain loop over edges in tree order (parents first) that numba
compiles once per machine (``cache=True``); without numba the same code runs as Python
(slowly). Mode arrays are (..., m_max) with the tree's m_t <= m_max leading columns used.
"""

from __future__ import annotations

import math

import numpy as np

from rodsim.rotations import SERIES_ANGLE

try:
    import numba
except ImportError:  # numba is optional (the 'fast' extra)
    numba = None

HAVE_NUMBA = numba is not None


def _jit(function):
    if numba is None:
        return function
    return numba.njit(cache=True, error_model="numpy")(function)


def _series(sign_term) -> np.ndarray:
    return np.array([sign_term(k) for k in range(9)], dtype=np.float64)


# Taylor coefficients in powers of t^2 (9 terms: the next is below 1e-19 at t = 0.5).
_SA = _series(lambda k: (-1) ** k / math.factorial(2 * k + 1))
_SB = _series(lambda k: (-1) ** k / math.factorial(2 * k + 2))
_SC = _series(lambda k: (-1) ** k / math.factorial(2 * k + 3))
_SBETA = _series(lambda k: (-1) ** (k + 1) * 2 * (k + 1) / math.factorial(2 * k + 4))
_SGAMMA = _series(lambda k: (-1) ** (k + 1) * 2 * (k + 1) / math.factorial(2 * k + 5))
_SERIES_T2 = SERIES_ANGLE**2


@_jit
def _horner(coefficients, t2):
    value = coefficients[coefficients.size - 1]
    for k in range(coefficients.size - 2, -1, -1):
        value = value * t2 + coefficients[k]
    return value


@_jit
def _coefficients(t2):
    """(a, b, c, beta, gamma) of the module docstring at t^2 = ``t2`` as a 5-tuple."""
    if t2 < _SERIES_T2:
        return (_horner(_SA, t2), _horner(_SB, t2), _horner(_SC, t2), _horner(_SBETA, t2),
                _horner(_SGAMMA, t2))
    t = math.sqrt(t2)
    s, co = math.sin(t), math.cos(t)
    return (s / t, (1.0 - co) / t2, (t - s) / (t2 * t), (t * s - 2.0 * (1.0 - co)) / (t2 * t2),
            (t * (1.0 - co) - 3.0 * (t - s)) / (t2 * t2 * t))


@_jit
def coefficients(t2, out):
    """out[0:5] = (a, b, c, beta, gamma) of the module docstring at t^2 = ``t2``."""
    out[0], out[1], out[2], out[3], out[4] = _coefficients(t2)


@_jit
def _cross(u, v, out):
    out[0] = u[1] * v[2] - u[2] * v[1]
    out[1] = u[2] * v[0] - u[0] * v[2]
    out[2] = u[0] * v[1] - u[1] * v[0]


@_jit
def _joint(theta_modes, e, k0, m, values):
    """Theta_e values[k0:k0 + m] as a 3-tuple: joint e's rotation vector (or its rate) for
    the coordinates ``values`` of its tree."""
    x = y = z = 0.0
    for k in range(m):
        value = values[k0 + k]
        x += theta_modes[e, 0, k] * value
        y += theta_modes[e, 1, k] * value
        z += theta_modes[e, 2, k] * value
    return x, y, z


@_jit
def _quadratic(tx, ty, tz, first, second):
    """I + first [theta]x + second [theta]x^2, row-major 9-tuple."""
    d = 1.0 - second * (tx * tx + ty * ty + tz * tz)
    return (second * tx * tx + d, second * tx * ty - first * tz, second * tx * tz + first * ty,
            second * ty * tx + first * tz, second * ty * ty + d, second * ty * tz - first * tx,
            second * tz * tx - first * ty, second * tz * ty + first * tx, second * tz * tz + d)


@_jit
def _load(matrix, e):
    """matrix[e] (3, 3) as a row-major 9-tuple (in registers, no view)."""
    return (matrix[e, 0, 0], matrix[e, 0, 1], matrix[e, 0, 2], matrix[e, 1, 0], matrix[e, 1, 1],
            matrix[e, 1, 2], matrix[e, 2, 0], matrix[e, 2, 1], matrix[e, 2, 2])


@_jit
def _store(matrix, e, value):
    for i in range(3):
        for j in range(3):
            matrix[e, i, j] = value[3 * i + j]


@_jit
def _product(a, b):
    """a b of row-major 9-tuples."""
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6], a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8], a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
            a[3] * b[1] + a[4] * b[4] + a[5] * b[7], a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6], a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])


@_jit
def _cross3(ux, uy, uz, vx, vy, vz):
    return uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx


@_jit
def _djl(tx, ty, tz, b, c, beta, gamma, vx, vy, vz, ux, uy, uz):
    """D J_l(theta)[v] u as a 3-tuple (``djl_apply``)."""
    tv = tx * vx + ty * vy + tz * vz
    tux, tuy, tuz = _cross3(tx, ty, tz, ux, uy, uz)
    ttux, ttuy, ttuz = _cross3(tx, ty, tz, tux, tuy, tuz)
    vux, vuy, vuz = _cross3(vx, vy, vz, ux, uy, uz)
    vtux, vtuy, vtuz = _cross3(vx, vy, vz, tux, tuy, tuz)
    tvux, tvuy, tvuz = _cross3(tx, ty, tz, vux, vuy, vuz)
    return (beta * tv * tux + b * vux + gamma * tv * ttux + c * (vtux + tvux),
            beta * tv * tuy + b * vuy + gamma * tv * ttuy + c * (vtuy + tvuy),
            beta * tv * tuz + b * vuz + gamma * tv * ttuz + c * (vtuz + tvuz))


@_jit
def djl_apply(theta, coefficient, v, u, out):
    """out = D J_l(theta)[v] u (3,) with ``coefficient`` = (a, b, c, beta, gamma)."""
    out[0], out[1], out[2] = _djl(theta[0], theta[1], theta[2], coefficient[1], coefficient[2],
                                  coefficient[3], coefficient[4], v[0], v[1], v[2], u[0], u[1],
                                  u[2])


@_jit
def djl_form(theta, coefficient, w, out):
    """out[k, l] = w . (D J_l(theta)[e_l] e_k) (3, 3): the bilinear form of the derivative."""
    b, c, beta, gamma = coefficient[1], coefficient[2], coefficient[3], coefficient[4]
    tx, ty, tz = theta[0], theta[1], theta[2]
    wtx, wty, wtz = _cross3(w[0], w[1], w[2], tx, ty, tz)
    wttx, wtty, wttz = _cross3(wtx, wty, wtz, tx, ty, tz)
    w_dot_t = w[0] * tx + w[1] * ty + w[2] * tz
    left = (beta * wtx + gamma * wttx - c * w[0], beta * wty + gamma * wtty - c * w[1],
            beta * wtz + gamma * wttz - c * w[2])
    for k in range(3):
        out[k, 0] = left[k] * tx
        out[k, 1] = left[k] * ty
        out[k, 2] = left[k] * tz
        out[k, k] += c * w_dot_t
    # + b [w]x + c [w x theta]x
    sx, sy, sz = b * w[0] + c * wtx, b * w[1] + c * wty, b * w[2] + c * wtz
    out[0, 1] -= sz
    out[0, 2] += sy
    out[1, 0] += sz
    out[1, 2] -= sx
    out[2, 0] -= sy
    out[2, 1] += sx


# -- the configuration ------------------------------------------------------------------------
@_jit
def pose(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q,
         rest_position, position, frame, joint_base, joint_map, rotation, coefficient):
    """The chain at reduced coordinates ``q`` (M,).

    Writes position (N, 3) (clamped nodes keep their rest position), frame (E, 3, 3) Q_e,
    joint_base (E, 3, 3) B_e, joint_map (E, 3, 3) A_e = B_e J_l(theta_e), rotation (E, 3)
    theta_e and coefficient (E, 5) the (a, b, c, beta, gamma) of theta_e.
    """
    position[:] = rest_position
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            tx, ty, tz = _joint(theta_modes, e, k0, m, q)
            rotation[e, 0], rotation[e, 1], rotation[e, 2] = tx, ty, tz
            co = _coefficients(tx * tx + ty * ty + tz * tz)
            for i in range(5):
                coefficient[e, i] = co[i]
            p = parent[e]
            base = _load(relative, e)
            if p >= 0:
                base = _product(_load(frame, p), base)
            _store(joint_base, e, base)
            turn = _product(base, _quadratic(tx, ty, tz, co[0], co[1]))
            _store(frame, e, turn)
            _store(joint_map, e, _product(base, _quadratic(tx, ty, tz, co[1], co[2])))
            s, t = start[e], end[e]
            position[t, 0] = position[s, 0] + length[e] * turn[0]
            position[t, 1] = position[s, 1] + length[e] * turn[3]
            position[t, 2] = position[s, 2] + length[e] * turn[6]


@_jit
def _link_motion(joint_map, joint_base, hx, hy, hz, rx, ry, rz, ax, ay, az, p, e, omega, alpha):
    """The world angular velocity and acceleration of link e (ox, oy, oz, lx, ly, lz), also
    written to omega[e], alpha[e] (E, 3): its joint's rates r and accelerations a through
    the joint map and base (9-tuples; h the rate-squared term ``_djl``), plus its parent
    p's (p >= 0, already written: parents come first)."""
    a_, b_ = joint_map, joint_base
    wx = a_[0] * rx + a_[1] * ry + a_[2] * rz  # the joint's world angular velocity
    wy = a_[3] * rx + a_[4] * ry + a_[5] * rz
    wz = a_[6] * rx + a_[7] * ry + a_[8] * rz
    bx = b_[0] * hx + b_[1] * hy + b_[2] * hz + a_[0] * ax + a_[1] * ay + a_[2] * az
    by = b_[3] * hx + b_[4] * hy + b_[5] * hz + a_[3] * ax + a_[4] * ay + a_[5] * az
    bz = b_[6] * hx + b_[7] * hy + b_[8] * hz + a_[6] * ax + a_[7] * ay + a_[8] * az
    if p >= 0:
        cx, cy, cz = _cross3(omega[p, 0], omega[p, 1], omega[p, 2], wx, wy, wz)
        ox, oy, oz = omega[p, 0] + wx, omega[p, 1] + wy, omega[p, 2] + wz
        lx, ly, lz = alpha[p, 0] + cx + bx, alpha[p, 1] + cy + by, alpha[p, 2] + cz + bz
    else:
        ox, oy, oz, lx, ly, lz = wx, wy, wz, bx, by, bz
    omega[e, 0], omega[e, 1], omega[e, 2] = ox, oy, oz
    alpha[e, 0], alpha[e, 1], alpha[e, 2] = lx, ly, lz
    return ox, oy, oz, lx, ly, lz


@_jit
def _point_motion(ox, oy, oz, lx, ly, lz, dx, dy, dz):
    """Velocity and the two acceleration terms of the offset d (world) on a link turning at
    omega o with angular acceleration l, relative to the link's start: o x d, l x d and
    o x (o x d) (kept apart: the callers add them in their own order)."""
    ux, uy, uz = _cross3(ox, oy, oz, dx, dy, dz)
    uux, uuy, uuz = _cross3(ox, oy, oz, ux, uy, uz)
    gx, gy, gz = _cross3(lx, ly, lz, dx, dy, dz)
    return ux, uy, uz, gx, gy, gz, uux, uuy, uuz


@_jit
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
            rx, ry, rz = _joint(theta_modes, e, k0, m, rate)
            ax, ay, az = _joint(theta_modes, e, k0, m, direction)
            tx, ty, tz = _djl(rotation[e, 0], rotation[e, 1], rotation[e, 2], coefficient[e, 1],
                              coefficient[e, 2], coefficient[e, 3], coefficient[e, 4], rx, ry,
                              rz, rx, ry, rz)
            ox, oy, oz, lx, ly, lz = _link_motion(
                _load(joint_map, e), _load(joint_base, e), tx, ty, tz, rx, ry, rz, ax, ay, az,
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


@_jit
def positions(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q,
              rest_position, position, frame):
    """``pose``'s position (N, 3) and frame (E, 3, 3) alone (the same arithmetic)."""
    position[:] = rest_position
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            tx, ty, tz = _joint(theta_modes, e, k0, m, q)
            t2 = tx * tx + ty * ty + tz * tz
            if t2 < _SERIES_T2:
                first, second = _horner(_SA, t2), _horner(_SB, t2)
            else:
                t = math.sqrt(t2)
                first, second = math.sin(t) / t, (1.0 - math.cos(t)) / t2
            p = parent[e]
            base = _load(relative, e)
            if p >= 0:
                base = _product(_load(frame, p), base)
            turn = _product(base, _quadratic(tx, ty, tz, first, second))
            _store(frame, e, turn)
            s, t = start[e], end[e]
            position[t, 0] = position[s, 0] + length[e] * turn[0]
            position[t, 1] = position[s, 1] + length[e] * turn[3]
            position[t, 2] = position[s, 2] + length[e] * turn[6]


@_jit
def _pose_motion(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes,
                 q, rate, direction, rest_position, position, frame, joint_map,
                 node_velocity, frame_velocity, node_acceleration, frame_acceleration, omega,
                 alpha):
    """``pose`` at q (position, frame, joint_map only: the rest is for the Newton matrix,
    whose rare builds pose again), then ``motion`` at (rate, direction), in one pass down
    the trees (the same arithmetic: the link's frames stay in registers); omega, alpha
    (E, 3): scratch."""
    position[:] = rest_position
    node_velocity[:] = 0.0
    node_acceleration[:] = 0.0
    for tree in range(tree_edges.size - 1):
        k0 = tree_modes[tree]
        m = tree_modes[tree + 1] - k0
        for e in range(tree_edges[tree], tree_edges[tree + 1]):
            tx = ty = tz = rx = ry = rz = ax = ay = az = 0.0
            for k in range(m):  # the three sums of ``_joint`` in one sweep of Theta_e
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
            co = _coefficients(tx * tx + ty * ty + tz * tz)
            p = parent[e]
            b_ = _load(relative, e)
            if p >= 0:
                b_ = _product(_load(frame, p), b_)
            turn = _product(b_, _quadratic(tx, ty, tz, co[0], co[1]))
            _store(frame, e, turn)
            a_ = _product(b_, _quadratic(tx, ty, tz, co[1], co[2]))
            _store(joint_map, e, a_)
            s, t = start[e], end[e]
            le = length[e]
            position[t, 0] = position[s, 0] + le * turn[0]
            position[t, 1] = position[s, 1] + le * turn[3]
            position[t, 2] = position[s, 2] + le * turn[6]
            # ``motion``
            hx, hy, hz = _djl(tx, ty, tz, co[1], co[2], co[3], co[4], rx, ry, rz, rx, ry, rz)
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


@_jit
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
            cx, cy, cz = _cross3(position[t, 0] - position[s, 0], position[t, 1] - position[s, 1],
                                 position[t, 2] - position[s, 2], fx, fy, fz)
            mx, my, mz = mx + cx, my + cy, mz + cz
            for axis in range(2):
                cx, cy, cz = _cross3(frame[e, 0, axis + 1], frame[e, 1, axis + 1],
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
            a_ = _load(joint_map, e)
            gx = a_[0] * mx + a_[3] * my + a_[6] * mz
            gy = a_[1] * mx + a_[4] * my + a_[7] * mz
            gz = a_[2] * mx + a_[5] * my + a_[8] * mz
            for k in range(m):
                out[k0 + k] += (theta_modes[e, 0, k] * gx + theta_modes[e, 1, k] * gy
                                + theta_modes[e, 2, k] * gz)


@_jit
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


@_jit
def _tree_products(left, right, tree_edges, tree_modes, rows_per_edge, out, symmetrize):
    """out[tree] (T, m, m) += left^T right over each tree's rows (one BLAS product each)."""
    for tree in range(tree_edges.size - 1):
        m = tree_modes[tree + 1] - tree_modes[tree]
        r0, r1 = rows_per_edge * tree_edges[tree], rows_per_edge * tree_edges[tree + 1]
        product = np.dot(np.ascontiguousarray(left[r0:r1, :m].T),
                         np.ascontiguousarray(right[r0:r1, :m]))
        for k in range(m):
            for l2 in range(m):
                if symmetrize:
                    out[tree, k, l2] += 0.5 * (product[k, l2] + product[l2, k])
                else:
                    out[tree, k, l2] += product[k, l2]


@_jit
def _mass_rows(start, end, edge_mass, section_inertia, node_jacobian, frame_jacobian):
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


@_jit
def mass_matrix(start, end, edge_mass, section_inertia, tree_edges, tree_modes, node_jacobian,
                frame_jacobian, out):
    """out[tree] (T, m, m) += J^T M J of each tree (``_mass_rows``)."""
    rows = _mass_rows(start, end, edge_mass, section_inertia, node_jacobian, frame_jacobian)
    _tree_products(rows, rows, tree_edges, tree_modes, 15, out, False)


@_jit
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
            joint_rate[0], joint_rate[1], joint_rate[2] = _joint(theta_modes, e, k0, m, rate)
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
            wrx, wry, wrz = _cross3(ox, oy, oz, ax_, ay_, az_)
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
                c1 = _cross3(px, py, pz, akx, aky, akz)
                if p >= 0:
                    c2 = _cross3(joint_omega[p, 0, k], joint_omega[p, 1, k],
                                 joint_omega[p, 2, k], rx, ry, rz)
                    dax = dalpha[p, 0, k] + c1[0] + c2[0] + bx
                    day = dalpha[p, 1, k] + c1[1] + c2[1] + by
                    daz = dalpha[p, 2, k] + c1[2] + c2[2] + bz
                else:
                    dax, day, daz = c1[0] + bx, c1[1] + by, c1[2] + bz
                dalpha[e, 0, k], dalpha[e, 1, k], dalpha[e, 2, k] = dax, day, daz
                wx, wy, wz = joint_omega[e, 0, k], joint_omega[e, 1, k], joint_omega[e, 2, k]
                # d/dv_k of alpha x r + omega x (omega x r)
                t1 = _cross3(dax, day, daz, ax_, ay_, az_)
                t2 = _cross3(wx, wy, wz, wrx, wry, wrz)
                wkr = _cross3(wx, wy, wz, ax_, ay_, az_)
                t3 = _cross3(ox, oy, oz, wkr[0], wkr[1], wkr[2])
                node_out[t, 0, k] = node_out[s, 0, k] + t1[0] + t2[0] + t3[0]
                node_out[t, 1, k] = node_out[s, 1, k] + t1[1] + t2[1] + t3[1]
                node_out[t, 2, k] = node_out[s, 2, k] + t1[2] + t2[2] + t3[2]
                for axis in range(2):
                    dx, dy, dz = frame[e, 0, axis + 1], frame[e, 1, axis + 1], frame[
                        e, 2, axis + 1]
                    wd = _cross3(ox, oy, oz, dx, dy, dz)
                    u1 = _cross3(dax, day, daz, dx, dy, dz)
                    u2 = _cross3(wx, wy, wz, wd[0], wd[1], wd[2])
                    wkd = _cross3(wx, wy, wz, dx, dy, dz)
                    u3 = _cross3(ox, oy, oz, wkd[0], wkd[1], wkd[2])
                    frame_out[e, axis, 0, k] = u1[0] + u2[0] + u3[0]
                    frame_out[e, axis, 1, k] = u1[1] + u2[1] + u3[1]
                    frame_out[e, axis, 2, k] = u1[2] + u2[2] + u3[2]


@_jit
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
                cax, cay, caz = _cross3(ax, ay, az, tau[0], tau[1], tau[2])
                csx, csy, csz = _cross3(force[0], force[1], force[2], ax, ay, az)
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
    _tree_products(left, right, tree_edges, tree_modes, 12, out, False)


@_jit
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


@_jit
def world_loads(load_end, rest_frame, frame, node_force, node_torque, follower, has_follower,
                force_out, torque_out):
    """World node forces and moments: the world ones plus the follower ones (``follower``
    (N, 6) in the node frames) turned by the frame of the link that carries each node's
    loads (``load_end``), Q_e Q_e0^T."""
    force_out[:] = node_force
    torque_out[:] = node_torque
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


@_jit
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
            joint_rate[0], joint_rate[1], joint_rate[2] = _joint(theta_modes, e, k0, m, rate)
            djl_apply(rotation[e], coefficient[e], joint_rate, joint_rate, twist)
            for i in range(3):
                rel[i] = (joint_map[e, i, 0] * joint_rate[0] + joint_map[e, i, 1] * joint_rate[1]
                          + joint_map[e, i, 2] * joint_rate[2])
                quad[i] = (joint_base[e, i, 0] * twist[0] + joint_base[e, i, 1] * twist[1]
                           + joint_base[e, i, 2] * twist[2])
            p = parent[e]
            if p >= 0:
                px, py, pz = omega[p, 0], omega[p, 1], omega[p, 2]
                c = _cross3(px, py, pz, rel[0], rel[1], rel[2])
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
                c1 = _cross3(wpx, wpy, wpz, rel[0], rel[1], rel[2])
                dax_ = (c1[0] + joint_base[e, 0, 0] * twist[0] + joint_base[e, 0, 1] * twist[1]
                        + joint_base[e, 0, 2] * twist[2])
                day_ = (c1[1] + joint_base[e, 1, 0] * twist[0] + joint_base[e, 1, 1] * twist[1]
                        + joint_base[e, 1, 2] * twist[2])
                daz_ = (c1[2] + joint_base[e, 2, 0] * twist[0] + joint_base[e, 2, 1] * twist[1]
                        + joint_base[e, 2, 2] * twist[2])  # d(A theta')/dq_k
                # v x (w x v) / 6 in the joint's frame, turned to the world by B.
                wv = _cross3(column[0], column[1], column[2], joint_rate[0], joint_rate[1],
                             joint_rate[2])
                vwv = _cross3(joint_rate[0], joint_rate[1], joint_rate[2], wv[0], wv[1], wv[2])
                for i in range(3):
                    d2[i] = (joint_base[e, i, 0] * vwv[0] + joint_base[e, i, 1] * vwv[1]
                             + joint_base[e, i, 2] * vwv[2]) / 6.0
                c2 = _cross3(px, py, pz, dax_, day_, daz_)
                c3 = _cross3(wpx, wpy, wpz, quad[0], quad[1], quad[2])
                if p >= 0:
                    c4 = _cross3(domega[p, 0, k], domega[p, 1, k], domega[p, 2, k], rel[0],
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
                    dv = _cross3(wkx, wky, wkz, vx, vy, vz)  # d(point vector)/dq_k
                    t1 = _cross3(dlx, dly, dlz, vx, vy, vz)
                    t2 = _cross3(lx, ly_, lz, dv[0], dv[1], dv[2])
                    ov = _cross3(ox, oy, oz, vx, vy, vz)
                    t3 = _cross3(dwx, dwy, dwz, ov[0], ov[1], ov[2])
                    dov = _cross3(dwx, dwy, dwz, vx, vy, vz)
                    t4 = _cross3(ox, oy, oz, dov[0], dov[1], dov[2])
                    odv = _cross3(ox, oy, oz, dv[0], dv[1], dv[2])
                    t5 = _cross3(ox, oy, oz, odv[0], odv[1], odv[2])
                    if point == 0:
                        for i in range(3):
                            node_out[t, i, k] = (node_out[s, i, k] + t1[i] + t2[i] + t3[i]
                                                 + t4[i] + t5[i])
                    else:
                        for i in range(3):
                            frame_out[e, point - 1, i, k] = t1[i] + t2[i] + t3[i] + t4[i] + t5[i]


@_jit
def _newton_matrix(parent, start, end, load_end, length, theta_modes, tree_edges, tree_modes,
                   eigenvalue, edge_mass, section_inertia, frame, base, joint, rotation,
                   coefficient, rate, direction, node_load, frame_load, subtree_force,
                   subtree_moment, c_mass, c_rate, c_stiff, mass_damping, stiffness_damping,
                   out):
    """out (T, m, m): d(residual)/d(a1) of ``chain_step``'s residual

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
    rows = _mass_rows(start, end, edge_mass, section_inertia, node_jacobian, frame_jacobian)
    right = _mass_rows(start, end, edge_mass, section_inertia, node_rate, frame_rate)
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
    _tree_products(rows, right, tree_edges, tree_modes, 15, out, False)


# -- the step ---------------------------------------------------------------------------------
# settings (float64): dt-independent constants of the step, in this order.
SETTINGS = ("alpha_m", "alpha_f", "beta", "gamma", "mass_damping", "stiffness_damping",
            "tolerance", "refresh", "max_turn")


@_jit
def work_size(node_count, edge_count, mode_count):
    """Length of ``chain_step``'s float64 work array (carved by ``_workspace``)."""
    return 12 * mode_count + 21 * node_count + 74 * edge_count


@_jit
def _take(work, offset, size):
    return work[offset:offset + size], offset + size


@_jit
def _workspace(work, node_count, edge_count, mode_count):
    """The work arrays of a step as views of ``work`` (``work_size`` long): (the tuple
    ``_residual`` fills, update (M,), accepted (M,), frame1 (E, 3, 3), the (M,) scratch
    of the Broyden updates: last residual, change of a1, change of the residual, two
    products)."""
    n3, e3, e6, e9 = 3 * node_count, 3 * edge_count, 6 * edge_count, 9 * edge_count
    if work.size < work_size(node_count, edge_count, mode_count):
        raise ValueError("chain_step: work array too short")
    o = 0
    qb, o = _take(work, o, mode_count)
    vb, o = _take(work, o, mode_count)
    direction, o = _take(work, o, mode_count)
    residual, o = _take(work, o, mode_count)
    part, o = _take(work, o, mode_count)
    update, o = _take(work, o, mode_count)
    accepted, o = _take(work, o, mode_count)
    last, o = _take(work, o, mode_count)
    change, o = _take(work, o, mode_count)
    residual_change, o = _take(work, o, mode_count)
    hy, o = _take(work, o, mode_count)
    sh, o = _take(work, o, mode_count)
    position, o = _take(work, o, n3)
    node_velocity, o = _take(work, o, n3)
    node_acc, o = _take(work, o, n3)
    node_load, o = _take(work, o, n3)
    force, o = _take(work, o, n3)
    torque, o = _take(work, o, n3)
    moment, o = _take(work, o, n3)
    frame, o = _take(work, o, e9)
    base, o = _take(work, o, e9)
    joint, o = _take(work, o, e9)
    frame1, o = _take(work, o, e9)
    rotation, o = _take(work, o, e3)
    subtree_force, o = _take(work, o, e3)
    subtree_moment, o = _take(work, o, e3)
    coefficient, o = _take(work, o, 5 * edge_count)
    frame_velocity, o = _take(work, o, e6)
    frame_acc, o = _take(work, o, e6)
    frame_load, o = _take(work, o, e6)
    omega, o = _take(work, o, e3)
    alpha, o = _take(work, o, e3)
    n, e = node_count, edge_count
    arrays = (qb, vb, direction, position.reshape((n, 3)), frame.reshape((e, 3, 3)),
              base.reshape((e, 3, 3)), joint.reshape((e, 3, 3)), rotation.reshape((e, 3)),
              coefficient.reshape((e, 5)), node_velocity.reshape((n, 3)),
              frame_velocity.reshape((e, 2, 3)), node_acc.reshape((n, 3)),
              frame_acc.reshape((e, 2, 3)), node_load.reshape((n, 3)),
              frame_load.reshape((e, 2, 3)), force.reshape((n, 3)), torque.reshape((n, 3)),
              moment.reshape((n, 3)), subtree_force.reshape((e, 3)),
              subtree_moment.reshape((e, 3)), residual, part, omega.reshape((e, 3)),
              alpha.reshape((e, 3)))
    return (arrays, update, accepted, frame1.reshape((e, 3, 3)),
            (last, change, residual_change, hy, sh))


@_jit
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
    _pose_motion(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, qb,
                 vb, direction, rest_position, position, frame, joint, node_velocity,
                 frame_velocity, node_acc, frame_acc, omega, alpha)
    applied = node_force  # and ``moment`` holds -node_torque (``chain_step``)
    if has_follower:
        world_loads(load_end, rest_frame, frame, node_force, node_torque, follower, True,
                    force, torque)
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


@_jit
def _renew(structure, dt, settings, arrays, inverse):
    """inverse (T, m_max, m_max) = each tree's inverse Newton matrix (``_newton_matrix``)
    at the alpha point ``_residual`` left in ``arrays`` (posed again here for the joint
    bases, angles and coefficients, which ``_residual`` does not keep); zero outside the
    tree's m_t."""
    tree_edges, tree_modes = structure[8], structure[9]
    pose(*structure[:3], structure[4], structure[5], structure[7], tree_edges, tree_modes,
         arrays[0], structure[13], *arrays[3:9])
    alpha_m, alpha_f, beta, gamma = settings[0], settings[1], settings[2], settings[3]
    matrix = np.zeros(inverse.shape)
    _newton_matrix(*structure[:5], structure[7], tree_edges, tree_modes, *structure[10:13],
                   *arrays[4:9], arrays[1], arrays[2], arrays[13], arrays[14], arrays[18],
                   arrays[19], 1.0 - alpha_m, (1.0 - alpha_f) * gamma * dt,
                   (1.0 - alpha_f) * beta * dt * dt, settings[4], settings[5], matrix)
    inverse[:] = 0.0
    for tree in range(tree_edges.size - 1):
        m = tree_modes[tree + 1] - tree_modes[tree]
        inverse[tree, :m, :m] = np.linalg.inv(matrix[tree, :m, :m])


@_jit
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


@_jit
def chain_step(structure, q, v, a, dt, settings, iterations, node_force, node_torque, follower,
               has_follower, turning_loads, both_predictors, inverse_in, have_inverse,
               position0, have_position0, work, out, inverse, position1, a_before,
               have_before):
    """One generalized-alpha step (see ``rodsim.chain``) from (q, v, a) (M,) each to
    out (3, M) = (q1, v1, a1), the loads held at the step's alpha_f point: world node forces
    ``node_force`` (N, 3) N, moments ``node_torque`` (N, 3) N m, follower loads
    ``follower`` (N, 6) in the node frames (``turning_loads``: any follower load or
    moment, whose work is taken at the alpha point). ``structure``: the chain and basis
    arrays (``ChainStepper``); ``settings``: the constants named by ``SETTINGS``.

    Newton iterations on a1 from a1 = 2 a - a_before (the acceleration of the step before,
    when ``have_before``: 3.57 -> 3.46 residual evaluations a step on the paper rod) or
    a1 = a or, when ``both_predictors`` (the caller asks for it where the loads jump),
    from the better of a1 = a and q1 = q + dt v: after a sudden load on a stiff, light
    mode, a1 = a throws the first iterate far off. The iterations
    use each tree's inverse Newton matrix ``inverse_in`` (T, m_max, m_max) of the step
    before when ``have_inverse`` and no predictor jump, and renew it (``_newton_matrix``)
    at the first update otherwise and whenever an update shrank the residual by less than
    the factor ``refresh``; each accepted update corrects it by Broyden's rank-one secant
    update (measured on the paper rod at dt = 1/30 over the first 10 s: 3.64 residual
    evaluations and 0.057 matrices per step with ``chain.REFRESH`` and the extrapolated
    predictor, against 3.05 and 1.02 renewing it every step);
    ``inverse`` receives the one last used (the next step's ``inverse_in``). An update
    that would turn a joint by more than ``max_turn`` rad is shortened to that, and one
    that does not lower the residual is halved (up to 4 times; the matrix is renewed
    after). Converged when the largest residual is at most
    ``tolerance`` times the largest of its inertial, load and elastic parts at the first
    iterate; at most ``iterations`` updates.

    ``position0`` (N, 3): the positions at q when ``have_position0`` (else computed);
    writes position1 (N, 3) at q1; ``work``: float64 scratch of ``work_size``. Returns
    (residual evaluations, converged, work of the loads over the step J, matrices built).
    """
    (parent, start, end, load_end, length, relative, rest_frame, theta_modes, tree_edges,
     tree_modes, eigenvalue, edge_mass, section_inertia, rest_position) = structure
    node_count = rest_position.shape[0]
    edge_count = parent.size
    tree_count = tree_edges.size - 1
    mode_count = q.size
    arrays, update, accepted, frame1, secant = _workspace(work, node_count, edge_count,
                                                          mode_count)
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
        neutral, scale = _residual(structure, q, v, a, a1, dt, settings, node_force,
                                   node_torque, follower, has_follower, True, arrays)
        accepted[:] = a1
        used += 1
    if have_before and not both_predictors:
        for k in range(mode_count):
            a1[k] = 2.0 * a[k] - a_before[k]
    else:
        a1[:] = a
    size, scale_a = _residual(structure, q, v, a, a1, dt, settings, node_force, node_torque,
                              follower, has_follower, True, arrays)
    used += 1
    if not size <= neutral:  # also on NaN
        a1[:] = accepted
        size, _ = _residual(structure, q, v, a, a1, dt, settings, node_force, node_torque,
                            follower, has_follower, False, arrays)
        used += 1
    else:
        scale = scale_a
    converged = not size > tolerance * scale
    inverse[:] = inverse_in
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
                x, y, z = _joint(theta_modes, e, k0, m, update)
                turn = max(turn, x * x + y * y + z * z)
        turn = math.sqrt(turn) * beta * dt * dt
        step = max_turn / turn if turn > max_turn else 1.0
        accepted[:] = a1
        last[:] = residual
        for _halving in range(5):
            for k in range(mode_count):
                a1[k] = accepted[k] - step * update[k]
            size, _ = _residual(structure, q, v, a, a1, dt, settings, node_force, node_torque,
                                follower, has_follower, False, arrays)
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
        position[:] = position0
    else:
        positions(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q,
                  rest_position, position, frame)
    positions(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q1,
              rest_position, position1, frame1)
    for n in range(node_count):
        for i in range(3):
            work_done += node_force[n, i] * (position1[n, i] - position[n, i])
    return used, converged, work_done, renewed


@_jit
def chain_steps(structure, q, v, a, dt, settings, iterations, node_force, node_torque, follower,
                has_follower, turning_loads, jump_first, inverse_in, have_inverse, position0,
                have_position0, work, count, states, inverses, positions, works, used,
                renewed, converged, have_inverses, a_before, have_before):
    """Up to ``count`` consecutive ``chain_step`` calls under loads held constant, each
    from the one before (the same arithmetic as the calls one by one: a block costs one
    dispatch). The first step starts from (q, v, a) with ``inverse_in``/``have_inverse``
    and ``position0``/``have_position0`` and ``a_before``/``have_before`` and uses both
    predictors when ``jump_first``; the later ones carry the inverse matrices (held once
    the first is built), positions and accelerations.

    Writes, for step i: states[i] (3, M) (q1, v1, a1), inverses[i] (T, m_max, m_max),
    have_inverses[i] (whether a matrix is held after it), positions[i] (N, 3) at q1,
    works[i] J, used[i] residual evaluations, renewed[i] matrices built, converged[i].
    Stops after the first step that does not converge; returns the steps written.
    """
    for i in range(count):
        if i == 0:
            evaluations, ok, done, built = chain_step(
                structure, q, v, a, dt, settings, iterations, node_force, node_torque,
                follower, has_follower, turning_loads, jump_first, inverse_in, have_inverse,
                position0, have_position0, work, states[0], inverses[0], positions[0],
                a_before, have_before)
            held = have_inverse or built > 0
        else:
            previous = states[i - 1]
            evaluations, ok, done, built = chain_step(
                structure, previous[0], previous[1], previous[2], dt, settings, iterations,
                node_force, node_torque, follower, has_follower, turning_loads, False,
                inverses[i - 1], have_inverses[i - 1], positions[i - 1], True, work,
                states[i], inverses[i], positions[i], a if i == 1 else states[i - 2][2], True)
            held = have_inverses[i - 1] or built > 0
        used[i] = evaluations
        converged[i] = ok
        works[i] = done
        renewed[i] = built
        have_inverses[i] = held
        if not ok:
            return i + 1
    return count


@_jit
def kinetic_parts(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes,
                  rest_position, edge_mass, section_inertia, q, rate, position, frame, base,
                  joint, rotation, coefficient, node_velocity, frame_velocity, node_acc,
                  frame_acc, node_momentum, frame_momentum):
    """``pose`` at q, ``motion`` at the rates ``rate`` and ``consistent_mass`` of the
    velocities in one call: node_velocity (N, 3), frame_velocity (E, 2, 3) and their
    momenta node_momentum, frame_momentum (the kinetic energy is half their products)."""
    pose(parent, start, end, length, relative, theta_modes, tree_edges, tree_modes, q,
         rest_position, position, frame, base, joint, rotation, coefficient)
    motion(parent, start, end, length, theta_modes, tree_edges, tree_modes, frame, base, joint,
           rotation, coefficient, rate, np.zeros_like(rate), node_velocity, frame_velocity,
           node_acc, frame_acc)
    consistent_mass(start, end, edge_mass, section_inertia, node_velocity, frame_velocity,
                    node_momentum, frame_momentum)
