"""The SO(3) terms of the modal chain's kernels, and their small in-register helpers.

The rotation coefficients of a joint rotation vector theta, t = |theta|:
a = sin t / t, b = (1 - cos t) / t^2, c = (t - sin t) / t^3, beta = b'(t) / t and
gamma = c'(t) / t, from Taylor series below ``SERIES_ANGLE``, and the derivative of the
SO(3) left Jacobian J_l in closed form:

    D J_l(theta)[v] u = beta (theta.v) theta x u + b v x u + gamma (theta.v) theta x (theta x u)
                        + c (v x (theta x u) + theta x (v x u)).

3 x 3 matrices travel as row-major 9-tuples (in registers, no views). Every function of
the chain's kernels is compiled by numba once per machine (``kernel``: ``cache=True``,
see ``rodsim.methods.compiled`` for how edits of a sibling module recompile them);
without numba the same code runs as Python (slowly).
"""

from __future__ import annotations

import math

import numpy as np

from rodsim.methods.compiled import jit
from rodsim.rotations import SERIES_ANGLE

kernel = jit(error_model="numpy")  # the decorator of every chain kernel


def _series(sign_term) -> np.ndarray:
    return np.array([sign_term(k) for k in range(9)], dtype=np.float64)


# Taylor coefficients in powers of t^2 (9 terms: the next is below 1e-19 at t = 0.5).
SERIES_A = _series(lambda k: (-1) ** k / math.factorial(2 * k + 1))
SERIES_B = _series(lambda k: (-1) ** k / math.factorial(2 * k + 2))
SERIES_C = _series(lambda k: (-1) ** k / math.factorial(2 * k + 3))
SERIES_BETA = _series(lambda k: (-1) ** (k + 1) * 2 * (k + 1) / math.factorial(2 * k + 4))
SERIES_GAMMA = _series(lambda k: (-1) ** (k + 1) * 2 * (k + 1) / math.factorial(2 * k + 5))
SERIES_T2 = SERIES_ANGLE**2


@kernel
def horner(coefficients, t2):
    value = coefficients[coefficients.size - 1]
    for k in range(coefficients.size - 2, -1, -1):
        value = value * t2 + coefficients[k]
    return value


@kernel
def rotation_terms(t2):
    """(a, b, c, beta, gamma) of the module docstring at t^2 = ``t2`` as a 5-tuple."""
    if t2 < SERIES_T2:
        return (horner(SERIES_A, t2), horner(SERIES_B, t2), horner(SERIES_C, t2),
                horner(SERIES_BETA, t2), horner(SERIES_GAMMA, t2))
    t = math.sqrt(t2)
    s, co = math.sin(t), math.cos(t)
    return (s / t, (1.0 - co) / t2, (t - s) / (t2 * t), (t * s - 2.0 * (1.0 - co)) / (t2 * t2),
            (t * (1.0 - co) - 3.0 * (t - s)) / (t2 * t2 * t))


@kernel
def coefficients(t2, out):
    """out[0:5] = (a, b, c, beta, gamma) of the module docstring at t^2 = ``t2``."""
    out[0], out[1], out[2], out[3], out[4] = rotation_terms(t2)


@kernel
def joint_vector(theta_modes, e, k0, m, values):
    """Theta_e values[k0:k0 + m] as a 3-tuple: joint e's rotation vector (or its rate) for
    the coordinates ``values`` of its tree."""
    x = y = z = 0.0
    for k in range(m):
        value = values[k0 + k]
        x += theta_modes[e, 0, k] * value
        y += theta_modes[e, 1, k] * value
        z += theta_modes[e, 2, k] * value
    return x, y, z


# Array copies as loops: ``a[:] = b`` between arrays compiles numpy's broadcasting with its
# shape-mismatch message (seconds of compile, measured), for shapes known to match.
@kernel
def copy1(out, values):
    for i in range(values.shape[0]):
        out[i] = values[i]


@kernel
def copy2(out, values):
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            out[i, j] = values[i, j]


@kernel
def copy3(out, values):
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            for k in range(values.shape[2]):
                out[i, j, k] = values[i, j, k]


@kernel
def quadratic9(tx, ty, tz, first, second):
    """I + first [theta]x + second [theta]x^2, row-major 9-tuple."""
    d = 1.0 - second * (tx * tx + ty * ty + tz * tz)
    return (second * tx * tx + d, second * tx * ty - first * tz, second * tx * tz + first * ty,
            second * ty * tx + first * tz, second * ty * ty + d, second * ty * tz - first * tx,
            second * tz * tx - first * ty, second * tz * ty + first * tx, second * tz * tz + d)


@kernel
def load9(matrix, e):
    """matrix[e] (3, 3) as a row-major 9-tuple (in registers, no view)."""
    return (matrix[e, 0, 0], matrix[e, 0, 1], matrix[e, 0, 2], matrix[e, 1, 0], matrix[e, 1, 1],
            matrix[e, 1, 2], matrix[e, 2, 0], matrix[e, 2, 1], matrix[e, 2, 2])


@kernel
def store9(matrix, e, value):
    for i in range(3):
        for j in range(3):
            matrix[e, i, j] = value[3 * i + j]


@kernel
def product9(a, b):
    """a b of row-major 9-tuples."""
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6], a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8], a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
            a[3] * b[1] + a[4] * b[4] + a[5] * b[7], a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6], a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])


@kernel
def cross3(ux, uy, uz, vx, vy, vz):
    return uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx


@kernel
def djl(tx, ty, tz, b, c, beta, gamma, vx, vy, vz, ux, uy, uz):
    """D J_l(theta)[v] u as a 3-tuple (``djl_apply``)."""
    tv = tx * vx + ty * vy + tz * vz
    tux, tuy, tuz = cross3(tx, ty, tz, ux, uy, uz)
    ttux, ttuy, ttuz = cross3(tx, ty, tz, tux, tuy, tuz)
    vux, vuy, vuz = cross3(vx, vy, vz, ux, uy, uz)
    vtux, vtuy, vtuz = cross3(vx, vy, vz, tux, tuy, tuz)
    tvux, tvuy, tvuz = cross3(tx, ty, tz, vux, vuy, vuz)
    return (beta * tv * tux + b * vux + gamma * tv * ttux + c * (vtux + tvux),
            beta * tv * tuy + b * vuy + gamma * tv * ttuy + c * (vtuy + tvuy),
            beta * tv * tuz + b * vuz + gamma * tv * ttuz + c * (vtuz + tvuz))


@kernel
def djl_apply(theta, coefficient, v, u, out):
    """out = D J_l(theta)[v] u (3,) with ``coefficient`` = (a, b, c, beta, gamma)."""
    out[0], out[1], out[2] = djl(theta[0], theta[1], theta[2], coefficient[1], coefficient[2],
                                  coefficient[3], coefficient[4], v[0], v[1], v[2], u[0], u[1],
                                  u[2])


@kernel
def djl_form(theta, coefficient, w, out):
    """out[k, l] = w . (D J_l(theta)[e_l] e_k) (3, 3): the bilinear form of the derivative."""
    b, c, beta, gamma = coefficient[1], coefficient[2], coefficient[3], coefficient[4]
    tx, ty, tz = theta[0], theta[1], theta[2]
    wtx, wty, wtz = cross3(w[0], w[1], w[2], tx, ty, tz)
    wttx, wtty, wttz = cross3(wtx, wty, wtz, tx, ty, tz)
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


@kernel
def log_vector(r):
    """The rotation vector (angle in [0, pi]) of a rotation matrix given as a row-major
    9-tuple, as ``rodsim.rotations.log_map``: near pi (cos t < -0.9) the axis comes from
    the symmetric part, elsewhere t / sin t times the skew part (its series at small t)."""
    sx, sy, sz = 0.5 * (r[7] - r[5]), 0.5 * (r[2] - r[6]), 0.5 * (r[3] - r[1])
    cos = min(max(0.5 * (r[0] + r[4] + r[8] - 1.0), -1.0), 1.0)
    sin = math.sqrt(sx * sx + sy * sy + sz * sz)
    angle = math.atan2(sin, cos)
    if cos >= -0.9:
        ratio = (1.0 / horner(SERIES_A, angle * angle) if angle < SERIES_ANGLE
                 else angle / max(sin, 1e-300))
        return ratio * sx, ratio * sy, ratio * sz
    # n n^T = (sym - cos I) / (1 - cos): the column of its largest diagonal entry
    scale = 1.0 / (1.0 - cos)
    d0, d1, d2 = (r[0] - cos) * scale, (r[4] - cos) * scale, (r[8] - cos) * scale
    if d0 >= d1 and d0 >= d2:
        ax, ay, az = d0, 0.5 * (r[1] + r[3]) * scale, 0.5 * (r[2] + r[6]) * scale
    elif d1 >= d2:
        ax, ay, az = 0.5 * (r[1] + r[3]) * scale, d1, 0.5 * (r[5] + r[7]) * scale
    else:
        ax, ay, az = 0.5 * (r[2] + r[6]) * scale, 0.5 * (r[5] + r[7]) * scale, d2
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    sign = -1.0 if ax * sx + ay * sy + az * sz < 0.0 else 1.0
    factor = sign * angle / norm
    return factor * ax, factor * ay, factor * az
