"""Rotations as rotation vectors (axis times angle, rad), vectorized over nodes.

Every function takes arrays of shape (..., 3) or (..., 3, 3) and works on all leading
entries at once. The trigonometric coefficients

    a(t) = sin t / t,   b(t) = (1 - cos t) / t^2,   c(t) = (t - sin t) / t^3

lose all their digits to cancellation as t -> 0, so below ``SERIES_ANGLE`` they come
from their Taylor series (truncated where the next term is below 1e-16 relative):

- ``exp_map(w)``          R = I + a [w]x + b [w]x^2                 (Rodrigues)
- ``left_jacobian(w)``    R~(w) = I + b [w]x + c [w]x^2             (SPEC §2's warp)
- ``right_jacobian(w)``   R~(-w) = R~(w)^T
- ``log_map(R)``          the rotation vector with angle in [0, pi]
- ``rotate`` / ``apply_left_jacobian``: the same maps applied to vectors, no matrices.
"""

from __future__ import annotations

import numpy as np

# Below this angle the series are used. At 0.5 rad the direct formula for c(t) has a
# relative rounding error near 6 eps / t^2 ~ 5e-15, and the series truncated after t^14
# err by at most t^16 / 17! ~ 4e-20, so both are at full precision where they meet.
SERIES_ANGLE = 0.5

# Taylor coefficients in powers of t^2: a = sum (-1)^k t^2k / (2k+1)!, b: / (2k+2)!,
# c: / (2k+3)!, k = 0..7.
_FACTORIALS = np.cumprod(np.r_[1.0, np.arange(1.0, 20.0)])  # 0! .. 19!
_SERIES_A = np.array([(-1) ** k / _FACTORIALS[2 * k + 1] for k in range(8)])
_SERIES_B = np.array([(-1) ** k / _FACTORIALS[2 * k + 2] for k in range(8)])
_SERIES_C = np.array([(-1) ** k / _FACTORIALS[2 * k + 3] for k in range(8)])


def _series(coefficients: np.ndarray, t2: np.ndarray) -> np.ndarray:
    result = np.full_like(t2, coefficients[-1])
    for coefficient in coefficients[-2::-1]:  # Horner in t^2
        result = result * t2 + coefficient
    return result


def rotation_coefficients(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, c) of the module docstring for rotation vectors ``w`` (..., 3).

    Returns three arrays of shape ``w.shape[:-1]``, accurate to a few ulp at every angle.
    """
    w = np.asarray(w, dtype=np.float64)
    t2 = np.einsum("...i,...i->...", w, w)
    t = np.sqrt(t2)
    small = t < SERIES_ANGLE
    safe = np.where(small, 1.0, t)
    sin, cos = np.sin(safe), np.cos(safe)
    a = np.where(small, _series(_SERIES_A, t2), sin / safe)
    b = np.where(small, _series(_SERIES_B, t2), (1.0 - cos) / safe**2)
    c = np.where(small, _series(_SERIES_C, t2), (safe - sin) / safe**3)
    return a, b, c


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices: skew(v) @ x == cross(v, x)."""
    v = np.asarray(v, dtype=np.float64)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _quadratic_map(w: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """I + first [w]x + second [w]x^2 as (..., 3, 3)."""
    k = skew(w)
    return (np.eye(3) + first[..., None, None] * k
            + second[..., None, None] * (k @ k))


def exp_map(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors ``w`` (..., 3) in rad."""
    a, b, _ = rotation_coefficients(w)
    return _quadratic_map(w, a, b)


def left_jacobian(w: np.ndarray) -> np.ndarray:
    """The SO(3) left Jacobian R~(w) (..., 3, 3): exp([w]) - I == R~(w) [w]x."""
    _, b, c = rotation_coefficients(w)
    return _quadratic_map(w, b, c)


def right_jacobian(w: np.ndarray) -> np.ndarray:
    """The SO(3) right Jacobian R~(-w) (..., 3, 3): exp(w + d) ~ exp(w) exp(J_r d)."""
    _, b, c = rotation_coefficients(w)
    return _quadratic_map(w, -b, c)


def _apply_quadratic(w, v, first, second) -> np.ndarray:
    wv = np.cross(w, v)
    return v + first[..., None] * wv + second[..., None] * np.cross(w, wv)


def rotate(w: np.ndarray, v: np.ndarray) -> np.ndarray:
    """exp([w]) v for rotation vectors ``w`` (..., 3) and vectors ``v`` (..., 3)."""
    a, b, _ = rotation_coefficients(w)
    return _apply_quadratic(w, v, a, b)


def apply_left_jacobian(w: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R~(w) v for rotation vectors ``w`` (..., 3) and vectors ``v`` (..., 3)."""
    _, b, c = rotation_coefficients(w)
    return _apply_quadratic(w, v, b, c)


def log_map(rotation: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) with angle in [0, pi] of rotation matrices (..., 3, 3).

    Near pi the axis comes from the symmetric part R + R^T = 2 cos t I + 2 (1 - cos t) n n^T
    instead of the vanishing skew part, so it stays accurate there.
    """
    rotation = np.asarray(rotation, dtype=np.float64)
    skew_part = 0.5 * np.stack([
        rotation[..., 2, 1] - rotation[..., 1, 2],
        rotation[..., 0, 2] - rotation[..., 2, 0],
        rotation[..., 1, 0] - rotation[..., 0, 1],
    ], axis=-1)  # sin(t) n
    cos = np.clip(0.5 * (np.trace(rotation, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    sin = np.linalg.norm(skew_part, axis=-1)
    angle = np.arctan2(sin, cos)
    # Away from pi: w = t / sin t * (sin t n); t / sin t has a series at small t.
    t2 = angle**2
    near_zero = angle < SERIES_ANGLE
    ratio = np.where(near_zero, 1.0 / _series(_SERIES_A, t2),
                     angle / np.where(near_zero, 1.0, np.maximum(sin, 1e-300)))
    result = ratio[..., None] * skew_part
    near_pi = cos < -0.9
    if np.any(near_pi):
        sym = rotation[near_pi]
        outer = (0.5 * (sym + np.swapaxes(sym, -1, -2))
                 - cos[near_pi][..., None, None] * np.eye(3))
        outer /= (1.0 - cos[near_pi])[..., None, None]
        column = np.argmax(np.einsum("...ii->...i", outer), axis=-1)
        axis = np.take_along_axis(outer, column[..., None, None], axis=-1)[..., 0]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        # The sign of the axis: the skew part is sin(t) n, sin(t) >= 0.
        sign = np.where(np.einsum("...i,...i->...", axis, skew_part[near_pi]) < 0, -1.0, 1.0)
        result[near_pi] = (sign * angle[near_pi])[..., None] * axis
    return result


def _quaternions(w: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (cos(t/2), sin(t/2) n) of rotation vectors w (..., 3)."""
    half = 0.5 * np.sqrt(_squared_norm(w))
    out = np.empty((*w.shape[:-1], 4))
    out[..., 0] = np.cos(half)
    small = half < 1e-4  # sin(h) / (2 h) = (1 - h^2 / 6) / 2 to 1e-17 there
    ratio = np.where(small, 0.5 - half**2 / 12.0,
                     np.sin(half) / np.where(small, 1.0, 2.0 * half))
    out[..., 1:] = ratio[..., None] * w
    return out


def _squared_norm(v: np.ndarray) -> np.ndarray:
    """|v|^2 over the last axis of length 3 (a reduction over it is several times slower)."""
    return v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2]


def _left_product(quaternion: np.ndarray) -> np.ndarray:
    """(4, 4) L with L p = quaternion * p (Hamilton product) for p as a column."""
    s, x, y, z = quaternion
    return np.array([[s, -x, -y, -z], [x, s, -z, y], [y, z, s, -x], [z, -y, x, s]])


def compose(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of exp([first]) exp([second]), angle in [0, pi].

    By the unit quaternions' product (for one ``first`` and many ``second``, as a stored
    frame's rotations on a moving support, one (n, 4) x (4, 4) product): no 3 x 3
    matrices, several times faster than log_map(exp_map(first) @ exp_map(second)) on
    blub_fish's 10,786 nodes, to a few ulp of the angle.
    """
    first, second = (np.asarray(w, dtype=np.float64) for w in (first, second))
    right = _quaternions(second)
    if first.ndim == 1:
        product = right @ _left_product(_quaternions(first)).T
        s, v = product[..., 0], product[..., 1:]
    else:  # the Hamilton product, turn by turn
        left = _quaternions(first)
        s1, v1, s2, v2 = left[..., 0], left[..., 1:], right[..., 0], right[..., 1:]
        s = s1 * s2 - np.sum(v1 * v2, axis=-1)
        v = s1[..., None] * v2 + s2[..., None] * v1 + np.cross(v1, v2)
    flip = np.where(s < 0.0, -1.0, 1.0)  # q and -q are one rotation: keep t <= pi
    s = flip * s
    size = np.sqrt(_squared_norm(v))  # sin(t/2)
    # t / sin(t/2) = 2 atan2(sin(t/2), cos(t/2)) / sin(t/2); -> 2 / cos(t/2) as t -> 0
    tiny = size < 1e-8  # there the ratio's next term, size^2 / 3, is below 1e-16
    ratio = np.where(tiny, 2.0 / np.where(tiny, s, 1.0),
                     2.0 * np.arctan2(size, s) / np.where(tiny, 1.0, size))
    return (flip * ratio)[..., None] * v
