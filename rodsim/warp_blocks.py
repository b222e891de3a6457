"""Modal warping kernels over blocks of nodes, laid out so that LLVM vectorizes them.

Layout. ``BlockedModes.data`` holds the modes of n nodes in blocks of ``size`` nodes,
shape (block_count, 6, m, size): DOF row j (u_x, u_y, u_z, psi_x, psi_y, psi_z) in world
axes, mode k, then the block's nodes, zero-padded. Every inner loop runs over the
contiguous nodes of one (j, k) row, so numba/LLVM turns it into SIMD code. Measured on
blub_fish's modes (10,786 nodes, 8 modes): the node-major (n, 6, m) layout of
``rodsim.warp_kernels`` compiles to scalar code, and w = Psi q over a plain (6, m, n)
layout took 154 us against 33 us in blocks: its 24 streams, n doubles apart, conflict in
the cache. Index arithmetic stays inside numba's multi-dimensional indexing: a flat signed
offset made LLVM emit gathers (3x slower).

A block has ``LANES`` = 8 lanes of consecutive slots, each holding nodes of one component
(``BLOCK`` = 128 nodes, 16 a lane, for a global basis; 8 x 32 = 256 for hair, one strand a
lane). The elementwise work runs over the whole block; only the sums (force, Jacobian)
and amplitudes go lane by lane where a block's lanes belong to different components
("uniform" blocks of one component sum over the whole block). On the mohawk (71,296
nodes in lanes of one strand, 8 modes, float32 data) a force pass costs ~11 ns a node
with a block's data in the cache and 14-22 ns streamed from memory; the Jacobian adds
~12-18 ns (``pipelines/bench_scale.py``).

One compiled pass (``_block_pass``) does, for the nodes of a block set and modal
amplitudes q, what a step needs from them, sharing w_i = Psi_i q and the rotation
coefficients a, b, c (``rodsim.rotations``) between its parts:

- the modal force f = sum_i Phi_i^T diag(R_i^T, R_i^T) F_i of world loads F_i rotated
  into the node frames R_i = exp([w_i]), and its Jacobian df/dq (see
  ``rodsim.warp_kernels``); without moments among the loads their rows are skipped (the
  force pass ~25% faster; consistent gravity loads do carry nodal moments);
- the warped positions x_i = x0_i + R~(w_i) U_i q, velocities R(w_i) U_i q' and the
  rotation vectors w_i themselves.

``blocked_step`` is a whole implicit or explicit modal warping step (the method of
``rodsim.dynamics.WarpingStepper``) with the positions at the converged amplitudes
computed inside the last force evaluation, so that a step with every node
reconstructed costs two passes over the modes. Mode data may be float32 (half the
memory traffic); the arithmetic is float64 except the Jacobian (float32 factors and sums:
it only shapes the Newton matrix; convergence is judged on the float64 residual). For a
per-component basis Newton converges component by component, each component's modes a
slice of q; where every block holds whole components (``BlockedModes.local``: hair) it
iterates block by block, the block's mode data in the cache, instead of pass by pass over
all the blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rodsim.warp_kernels import HAVE_NUMBA, numba

LANES = 8  # lanes of a block, each along the nodes of one component (one AVX-512 vector)
BLOCK = 128  # nodes per block of a global basis (5-10% faster than 64); the Jacobian's
# float32 scratch is 2 x 3 m BLOCK x 4 bytes: in L1 up to m = 8, in L2 beyond
STRAND = 32  # nodes per lane of a per-component basis (one TressFX strand)
SIZES = (BLOCK, LANES * STRAND)  # block sizes: each compiles a kernel of its own (the size
# is a compile-time constant there, which the vectorizer needs for the sums: 2x slower else)

# The rotation coefficients a = sin t / t, b = (1 - cos t) / t^2, c = (t - sin t) / t^3
# without sin and cos calls, so that they vectorize: with x = t / 4, Taylor series in x^2
# give s = sin x / x and cos x (at x = pi / 2 the first term left out, k = 12, is below
# 1e-18); two angle doublings give sin h / h = s cos x and cos h = 1 - 2 x^2 s^2 at
# h = t / 2, then a = (sin h / h) cos h and b = (sin h / h)^2 / 2, free of cancellation.
# c = (1 - a) / t^2 loses ~6 eps / t^2 relative, so below t^2 = 1/4 its own series is
# used (the first term left out, k = 8, is below 1e-20 there). Beyond t = 2 pi (a node
# turned by more than a full turn) a block falls back to sin and cos.
_TERMS = 12
_FACTORIAL = np.cumprod(np.r_[1.0, np.arange(1.0, 2.0 * _TERMS + 3.0)])
_SERIES = np.array([[(-1) ** k / _FACTORIAL[2 * k + offset] for k in range(_TERMS)]
                    for offset in (1, 0, 3)])  # (3, _TERMS): sin x / x, cos x, c(t)
C_SERIES_LIMIT = 0.25
_C_TERMS = 8
SERIES_LIMIT = (2.0 * math.pi) ** 2


@dataclass(frozen=True, eq=False)
class BlockedModes:
    """Modes of ``node_count`` nodes in blocks (see the module docstring).

    A block has ``LANES`` lanes of ``size / LANES`` consecutive slots each;
    a lane holds nodes of one component of a per-component basis (``rodsim.modes.
    ComponentModalBasis``), whose modes are a slice of the amplitude vector; a global basis
    is one component.

    Attributes:
        data: (block_count, 6, m, size) float64 or float32, sqrt(kg)^-1 (m, rad): each
            node's rows in the m modes of its component.
        rest: (block_count, 3, size) float64 rest positions, m (zeros where padded).
        node_index: (block_count, size) int64: the node (0..node_count-1, the order of the
            arrays given to the builder) in each slot, -1 where padded.
        lane_mode: (block_count, LANES) int64 index of each lane's first mode in q.
        lane_component: (block_count, LANES) int64 each lane's component (Newton block);
            an empty lane has the last lane's (its data are zeros).
        component_count: components (1 for a global basis).
        nodes: (node_count,) int64 graph node indices of the nodes.
        local: every block holds whole components (so Newton iterates block by block).
    """

    data: np.ndarray
    rest: np.ndarray
    node_index: np.ndarray
    lane_mode: np.ndarray
    lane_component: np.ndarray
    component_count: int
    nodes: np.ndarray
    local: bool = False

    @property
    def node_count(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def mode_count(self) -> int:
        """Modes of one component (m)."""
        return int(self.data.shape[2])

    @property
    def block_count(self) -> int:
        return int(self.data.shape[0])


def _layout(node_component: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """Node slots (block_count, LANES length), lane components (block_count, LANES) and
    whether every block holds whole components: each component's nodes in order,
    ``length`` to a lane (slots lane length .. lane length + length - 1), its lanes one
    after the other, starting a new block where a component would straddle one that it
    fits in; slots padded with -1, a padding lane given the component before it."""
    order = np.argsort(node_component, kind="stable")
    labels, starts, counts = np.unique(node_component[order], return_index=True,
                                       return_counts=True)
    lanes = -(-counts // length)  # lanes of each component
    first = np.zeros(labels.size, dtype=np.int64)
    position = 0
    for index, needed in enumerate(lanes.tolist()):  # per component, set-up only
        if needed <= LANES and position % LANES + needed > LANES:
            position += LANES - position % LANES
        first[index] = position
        position += needed
    block_count = -(-position // LANES)
    slots = np.full((block_count, LANES * length), -1, dtype=np.int64)
    rank = np.arange(order.size) - np.repeat(starts, counts)  # position in its component
    owner = np.repeat(np.arange(labels.size), counts)
    lane = first[owner] + rank // length
    slots[lane // LANES, (lane % LANES) * length + rank % length] = order
    component = np.full(block_count * LANES, -1, dtype=np.int64)
    component[np.repeat(first, lanes) + np.arange(int(lanes.sum())) - np.repeat(
        np.cumsum(lanes) - lanes, lanes)] = np.repeat(labels, lanes)
    filled = np.maximum.accumulate(np.where(component >= 0, np.arange(component.size), 0))
    component = component[filled] if component.size else component
    whole = bool(np.all(lanes <= LANES) and np.array_equal(labels, np.arange(labels.size)))
    return slots, np.maximum(component, 0).reshape(block_count, LANES), whole


def _gather(array: np.ndarray, slots: np.ndarray, dtype) -> np.ndarray:
    """(n, r, ...) -> (block_count, r, ..., size) at the slots' nodes, zeros where -1."""
    padded = np.concatenate([array, np.zeros((1, *array.shape[1:]), dtype=array.dtype)])
    gathered = padded[np.where(slots >= 0, slots, array.shape[0])].astype(dtype)
    return np.ascontiguousarray(np.moveaxis(gathered, 1, -1))


def block_modes(phi: np.ndarray, rest: np.ndarray, nodes: np.ndarray, *,
                dtype=np.float64) -> BlockedModes:
    """Blocks of a global basis: ``phi`` (n, 6, m) (mode index last, as
    ``dynamics._modal_slices``) and rest positions ``rest`` (n, 3) m of graph nodes
    ``nodes`` (n,)."""
    n = phi.shape[0]
    slots, component, _ = _layout(np.zeros(n, dtype=np.int64), BLOCK // LANES)
    return BlockedModes(data=_gather(phi, slots, dtype), rest=_gather(rest, slots, np.float64),
                        node_index=slots, lane_mode=np.zeros_like(component),
                        lane_component=component, component_count=1,
                        nodes=np.asarray(nodes, dtype=np.int64), local=False)


def block_component_modes(node_shape: np.ndarray, rest: np.ndarray,
                          node_component: np.ndarray, *, length: int = STRAND,
                          dtype=np.float64) -> BlockedModes:
    """Blocks of a per-component basis: ``node_shape`` (N, 6, m) each node's rows in its
    component's m modes, ``node_component`` (N,) component c owning modes c m .. c m + m - 1,
    ``length`` nodes to a lane (LANES ``length`` one of ``SIZES``; 32: one TressFX strand)."""
    if LANES * length not in SIZES:
        raise ValueError(f"lane length {length}: kernels are compiled for blocks of {SIZES} "
                         f"nodes, {LANES} lanes")
    slots, component, whole = _layout(node_component, length)
    m = node_shape.shape[2]
    return BlockedModes(data=_gather(node_shape, slots, dtype),
                        rest=_gather(rest, slots, np.float64), node_index=slots,
                        lane_mode=component * m, lane_component=component,
                        component_count=int(node_component.max(initial=-1)) + 1,
                        nodes=np.arange(node_shape.shape[0], dtype=np.int64), local=whole)


def block_loads(modes: BlockedModes, values: np.ndarray) -> np.ndarray:
    """World load patterns (P, n, 6) N, N m on the nodes of ``modes`` (their order) ->
    (block_count, P, 6, size) float64."""
    return _gather(np.moveaxis(values, 0, 1), modes.node_index, np.float64)


if HAVE_NUMBA:
    _S = _SERIES.copy()
    # As in warp_kernels: reassociation lets LLVM vectorize the sums; no-NaN/no-inf
    # assumptions are left out so that NaN reaches the divergence check.
    _FAST = {"reassoc", "contract", "arcp", "nsz"}
    _JIT = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": _FAST}
    # Helpers inlined in numba's IR, so that reference counting of the array views they
    # take is pruned with the caller's (each count is an atomic instruction).
    _INLINE = {**_JIT, "inline": "always"}

    @numba.njit(**_INLINE)
    def _coefficients(t2, a, b, c):
        """a, b, c (size,) of t2 (size,) = |w|^2 (see ``_SERIES``)."""
        largest = 0.0
        for i in range(t2.shape[0]):
            largest = max(largest, t2[i])
        for i in range(t2.shape[0]):
            x2 = t2[i] * (1.0 / 16.0)
            s = _S[0, _TERMS - 1]
            co = _S[1, _TERMS - 1]
            for term in range(_TERMS - 2, -1, -1):
                s = s * x2 + _S[0, term]
                co = co * x2 + _S[1, term]
            sh = s * co
            ch = 1.0 - 2.0 * x2 * s * s
            ai = sh * ch
            ci = _S[2, _C_TERMS - 1]
            for term in range(_C_TERMS - 2, -1, -1):
                ci = ci * t2[i] + _S[2, term]
            direct = (1.0 - ai) / max(t2[i], C_SERIES_LIMIT)
            a[i] = ai
            b[i] = 0.5 * sh * sh
            c[i] = ci if t2[i] < C_SERIES_LIMIT else direct
        if largest >= SERIES_LIMIT:  # more than a full turn somewhere: sin and cos there
            for i in range(t2.shape[0]):
                x = t2[i]
                if x >= SERIES_LIMIT:
                    t = math.sqrt(x)
                    s, co = math.sin(t), math.cos(t)
                    a[i], b[i], c[i] = s / t, (1.0 - co) / x, (t - s) / (x * t)

    # The kernels index arrays directly instead of taking row views: numba counts the
    # references of every view it makes with an atomic instruction, and in these loops
    # that cost more than the arithmetic (measured: blocks of 32 nodes ran 2x slower).
    @numba.njit(**_INLINE)
    def _combine_lane(data, block, row, q, base, start, count, out):
        """out[r, start + j] += sum_k data[block, row + r, k, start + j] q[base + k] for
        r = 0..2, j < count: four modes to a sweep over the slots, so that the sums make
        a quarter of the loads and stores of one mode at a time (2.5x faster)."""
        m = data.shape[2]
        k = 0
        while k + 4 <= m:
            q0, q1, q2, q3 = q[base + k], q[base + k + 1], q[base + k + 2], q[base + k + 3]
            for r in range(3):
                for j in range(count):
                    i = start + j
                    out[r, i] += ((data[block, row + r, k, i] * q0
                                   + data[block, row + r, k + 1, i] * q1)
                                  + (data[block, row + r, k + 2, i] * q2
                                     + data[block, row + r, k + 3, i] * q3))
            k += 4
        while k < m:
            qk = q[base + k]
            for r in range(3):
                for j in range(count):
                    out[r, start + j] += data[block, row + r, k, start + j] * qk
            k += 1

    @numba.njit(**_INLINE)
    def _combine(size, data, block, row, q, lane_mode, uniform, out):
        """out[r, i] = sum_k data[block, row + r, k, i] q[lane_mode[block, lane] + k] with
        the lane of slot i, r = 0..2."""
        length = size // LANES
        for r in range(3):
            for i in range(size):
                out[r, i] = 0.0
        if uniform:  # one mode at a time measured faster here (blub_fish: 5-10%)
            for r in range(3):
                for k in range(data.shape[2]):
                    qk = q[lane_mode[block, 0] + k]
                    for i in range(size):
                        out[r, i] += data[block, row + r, k, i] * qk
            return
        for s in range(LANES):
            _combine_lane(data, block, row, q, lane_mode[block, s], s * length, length, out)

    @numba.njit(**_INLINE)
    def _turn(size, w, a, b, v, row, sign):
        """v[row:row+3] <- v + sign a w x v + b w x (w x v): R v (sign 1) or R^T v (-1)
        with (a, b) the rotation's coefficients; (b, c) with sign 1 give R~(w) v."""
        for i in range(size):
            w0, w1, w2 = w[0, i], w[1, i], w[2, i]
            v0, v1, v2 = v[row, i], v[row + 1, i], v[row + 2, i]
            x0 = w1 * v2 - w2 * v1
            x1 = w2 * v0 - w0 * v2
            x2 = w0 * v1 - w1 * v0
            sa = sign * a[i]
            v[row, i] = v0 + sa * x0 + b[i] * (w1 * x2 - w2 * x1)
            v[row + 1, i] = v1 + sa * x1 + b[i] * (w2 * x0 - w0 * x2)
            v[row + 2, i] = v2 + sa * x2 + b[i] * (w0 * x1 - w1 * x0)

    # Sums over a compile-time count of slots (size or size // LANES), which they vectorize.
    @numba.njit(**_INLINE)
    def _project(data, block, k, g, torque, start, count):
        """sum_i data[block, :, k, i] . g[:, i] over slots start .. start + count (the rows
        3..5 only with ``torque``), summed as it goes: no per-slot array stored and read."""
        total = 0.0
        if torque:
            for j in range(count):
                i = start + j
                total += ((data[block, 0, k, i] * g[0, i] + data[block, 1, k, i] * g[1, i]
                           + data[block, 2, k, i] * g[2, i])
                          + (data[block, 3, k, i] * g[3, i] + data[block, 4, k, i] * g[4, i]
                             + data[block, 5, k, i] * g[5, i]))
        else:
            for j in range(count):
                i = start + j
                total += (data[block, 0, k, i] * g[0, i] + data[block, 1, k, i] * g[1, i]
                          + data[block, 2, k, i] * g[2, i])
        return total

    @numba.njit(**_INLINE)
    def _dot_sum(left, right, k, l, start, count):
        """sum left_k . right_l over slots start .. start + count (float32)."""
        total = np.float32(0.0)
        for j in range(count):
            i = start + j
            total += (left[k, 0, i] * right[0, l, i] + left[k, 1, i] * right[1, l, i]
                      + left[k, 2, i] * right[2, l, i])
        return total

    @numba.njit(**_INLINE)
    def _tile_sums(left, right, k, l, start, count):
        """sum left_k+a . right_l+b over slots start .. start + count for a < 4, b < 2:
        eight sums from 18 loads a slot (one row and column at a time: 9 loads for two)."""
        s00 = s01 = s10 = s11 = s20 = s21 = s30 = s31 = np.float32(0.0)
        for j in range(count):
            i = start + j
            x0, y0, z0 = right[0, l, i], right[1, l, i], right[2, l, i]
            x1, y1, z1 = right[0, l + 1, i], right[1, l + 1, i], right[2, l + 1, i]
            a, b, c = left[k, 0, i], left[k, 1, i], left[k, 2, i]
            s00 += a * x0 + b * y0 + c * z0
            s01 += a * x1 + b * y1 + c * z1
            a, b, c = left[k + 1, 0, i], left[k + 1, 1, i], left[k + 1, 2, i]
            s10 += a * x0 + b * y0 + c * z0
            s11 += a * x1 + b * y1 + c * z1
            a, b, c = left[k + 2, 0, i], left[k + 2, 1, i], left[k + 2, 2, i]
            s20 += a * x0 + b * y0 + c * z0
            s21 += a * x1 + b * y1 + c * z1
            a, b, c = left[k + 3, 0, i], left[k + 3, 1, i], left[k + 3, 2, i]
            s30 += a * x0 + b * y0 + c * z0
            s31 += a * x1 + b * y1 + c * z1
        return s00, s01, s10, s11, s20, s21, s30, s31

    @numba.njit(**_INLINE)
    def _add_jacobian(left, right, start, count, jacobian, component):
        """jacobian[component, k, l] += sum left_k . right_l over slots start .. start +
        count, for all k, l < m: in tiles of 4 x 2, the rows and columns left over one by
        one."""
        m = left.shape[0]
        k = 0
        while k + 4 <= m:
            l = 0
            while l + 2 <= m:
                sums = _tile_sums(left, right, k, l, start, count)
                for a in range(4):
                    jacobian[component, k + a, l] += sums[2 * a]
                    jacobian[component, k + a, l + 1] += sums[2 * a + 1]
                l += 2
            if l < m:
                for a in range(4):
                    jacobian[component, k + a, l] += _dot_sum(left, right, k + a, l, start,
                                                              count)
            k += 4
        while k < m:
            for l in range(m):
                jacobian[component, k, l] += _dot_sum(left, right, k, l, start, count)
            k += 1

    @numba.njit(**_INLINE)
    def _load_row(size, g, loads, coefficients, block, j):
        """g[j] = the world load's row j on the block's slots."""
        for i in range(size):
            g[j, i] = 0.0
        for p in range(loads.shape[1]):
            cp = coefficients[p]
            for i in range(size):
                g[j, i] += cp * loads[block, p, j, i]

    @numba.njit(**_INLINE)
    def _scatter(size, values, node_index, block, on, out):
        """out[node] = values[:, i] (3 rows) for the slots of ``block`` that hold a node, in
        the lanes that are ``on``."""
        for i in range(size):
            node = node_index[block, i]
            if node >= 0 and on[i // (size // LANES)]:
                for r in range(3):
                    out[node, r] = values[r, i]

    # The pass, its work arrays and Newton's iterations are inlined where they are used, so
    # that LLVM sees the work arrays allocated there: taken as arguments, it cannot rule out
    # that they alias, and the Jacobian ran 1.5-2x slower.
    @numba.njit(**_INLINE)
    def _scratch(size, m):
        """Work arrays of ``_pass_blocks``."""
        return (np.empty((3, size)), np.empty((3, size)), np.zeros((6, size)), np.empty(size),
                np.empty(size), np.empty(size), np.empty(size), np.empty(LANES, dtype=np.bool_),
                np.empty((3, m, size), dtype=np.float32),
                np.empty((m, 3, size), dtype=np.float32), np.empty(size),
                np.empty((3, size), dtype=np.float32), np.empty(size, dtype=np.float32),
                np.empty(size, dtype=np.float32), np.empty((6, size), dtype=np.float32))

    @numba.njit(**_JIT)
    def _block_pass(size, arguments):
        """``_pass_blocks`` over all the blocks."""
        numba.literally(size)
        data = arguments[0]
        _pass_blocks(size, arguments, 0, data.shape[0], _scratch(size, data.shape[2]))

    @numba.njit(**_INLINE)
    def _pass_blocks(size, arguments, first_block, last_block, scratch):
        """One pass over blocks first_block .. last_block - 1 (layouts of ``BlockedModes``;
        ``size`` = data.shape[3], a compile-time constant so that the sums vectorize):
        sets force (K,) and jacobian (C, m, m) of their components when asked (K
        amplitudes, C components); writes positions, velocities and rotations
        (node_count, 3) when asked. Only the lanes of components with ``active`` (C,) True
        count (only their force, Jacobian and nodes are set). ``torque``: whether the loads
        have moments (their rows 3..5 are zero otherwise). ``arguments``: (data,
        node_index, lane_mode, lane_component, loads, torque, coefficients, q, rest, force,
        jacobian, do_force, do_jacobian, positions, do_positions, velocity_q, velocities,
        do_velocities, rotations, do_rotations, active); ``scratch``: from ``_scratch``."""
        (data, node_index, lane_mode, lane_component, loads, torque, coefficients, q, rest,
         force, jacobian, do_force, do_jacobian, positions, do_positions, velocity_q,
         velocities, do_velocities, rotations, do_rotations, active) = arguments
        w, u, g, t2, a, b, c, on, right, left, partial, w32, b32, c32, g32 = scratch
        m = data.shape[2]
        load_rows = 6 if torque else 3
        length = size // LANES
        # Zero what is summed: for every component in a pass over all the blocks (one
        # with no nodes too), else for those of the blocks' lanes (consecutive).
        whole = first_block == 0 and last_block == data.shape[0]
        last = -1
        for index in range(active.shape[0] if whole else (last_block - first_block) * LANES):
            component = index if whole else lane_component[first_block + index // LANES,
                                                           index % LANES]
            if component != last and active[component]:
                last = component
                if do_force:
                    for k in range(component * m, component * m + m):
                        force[k] = 0.0
                if do_jacobian:
                    for k in range(m):
                        for l in range(m):
                            jacobian[component, k, l] = 0.0
        for block in range(first_block, last_block):
            visit = False
            uniform = True
            first = lane_mode[block, 0]
            for s in range(LANES):
                on[s] = active[lane_component[block, s]]
                visit = visit or on[s]
                uniform = uniform and lane_mode[block, s] == first
            if not visit:
                continue
            _combine(size, data, block, 3, q, lane_mode, uniform, w)
            for i in range(size):
                t2[i] = w[0, i] * w[0, i] + w[1, i] * w[1, i] + w[2, i] * w[2, i]
            _coefficients(t2, a, b, c)
            if do_rotations:
                _scatter(size, w, node_index, block, on, rotations)
            if do_positions:
                _combine(size, data, block, 0, q, lane_mode, uniform, u)
                _turn(size, w, b, c, u, 0, 1.0)  # R~(w) u
                for r in range(3):
                    for i in range(size):
                        u[r, i] += rest[block, r, i]
                _scatter(size, u, node_index, block, on, positions)
            if do_velocities:
                _combine(size, data, block, 0, velocity_q, lane_mode, uniform, u)
                _turn(size, w, a, b, u, 0, 1.0)  # R(w) u'
                _scatter(size, u, node_index, block, on, velocities)
            if not do_force:
                continue
            for j in range(3):
                _load_row(size, g, loads, coefficients, block, j)
            if torque:
                for j in range(3, 6):
                    _load_row(size, g, loads, coefficients, block, j)
            _turn(size, w, a, b, g, 0, -1.0)  # R^T F_t
            if torque:
                _turn(size, w, a, b, g, 3, -1.0)  # R^T F_r
            for k in range(m):  # f_k += sum_i Phi_k,i . G_i
                if uniform:  # elementwise first, then one sum (faster for whole blocks)
                    for i in range(size):
                        partial[i] = (data[block, 0, k, i] * g[0, i]
                                      + data[block, 1, k, i] * g[1, i]
                                      + data[block, 2, k, i] * g[2, i])
                    if torque:
                        for i in range(size):
                            partial[i] += (data[block, 3, k, i] * g[3, i]
                                           + data[block, 4, k, i] * g[4, i]
                                           + data[block, 5, k, i] * g[5, i])
                    total = 0.0
                    for i in range(size):
                        total += partial[i]
                    force[first + k] += total
                else:  # summed as it goes, lane by lane (faster for lanes of 32)
                    for s in range(LANES):
                        if on[s]:
                            force[lane_mode[block, s] + k] += _project(
                                data, block, k, g, torque, s * length, length)
            if not do_jacobian:
                continue
            # The Jacobian only shapes the Newton matrix, so float32 is ample for it (the
            # residual, in float64, decides convergence); it halves the cost of the
            # 3 m^2 products per node, which dominate (pipelines/bench_step.py).
            # right_l = J_r(w) Psi_l = Psi_l - b w x Psi_l + c w x (w x Psi_l), per mode l,
            # and left_k, in float32 too (twice the lanes).
            for r in range(3):
                for i in range(size):
                    w32[r, i] = w[r, i]
            for i in range(size):
                b32[i] = b[i]
                c32[i] = c[i]
            for l in range(m):
                for i in range(size):
                    w0, w1, w2 = w32[0, i], w32[1, i], w32[2, i]
                    p0 = np.float32(data[block, 3, l, i])
                    p1 = np.float32(data[block, 4, l, i])
                    p2 = np.float32(data[block, 5, l, i])
                    x0 = w1 * p2 - w2 * p1
                    x1 = w2 * p0 - w0 * p2
                    x2 = w0 * p1 - w1 * p0
                    right[0, l, i] = p0 - b32[i] * x0 + c32[i] * (w1 * x2 - w2 * x1)
                    right[1, l, i] = p1 - b32[i] * x1 + c32[i] * (w2 * x0 - w0 * x2)
                    right[2, l, i] = p2 - b32[i] * x2 + c32[i] * (w0 * x1 - w1 * x0)
            # left_k = Phi_t,k x G_t + Phi_r,k x G_r (G_r = 0 without moments).
            for r in range(load_rows):
                for i in range(size):
                    g32[r, i] = g[r, i]
            for k in range(m):
                for i in range(size):
                    e0 = np.float32(data[block, 0, k, i])
                    e1 = np.float32(data[block, 1, k, i])
                    e2 = np.float32(data[block, 2, k, i])
                    left[k, 0, i] = e1 * g32[2, i] - e2 * g32[1, i]
                    left[k, 1, i] = e2 * g32[0, i] - e0 * g32[2, i]
                    left[k, 2, i] = e0 * g32[1, i] - e1 * g32[0, i]
                if torque:
                    for i in range(size):
                        h0 = np.float32(data[block, 3, k, i])
                        h1 = np.float32(data[block, 4, k, i])
                        h2 = np.float32(data[block, 5, k, i])
                        left[k, 0, i] += h1 * g32[5, i] - h2 * g32[4, i]
                        left[k, 1, i] += h2 * g32[3, i] - h0 * g32[5, i]
                        left[k, 2, i] += h0 * g32[4, i] - h1 * g32[3, i]
            if uniform:  # J[k, l] += sum_i left_k . right_l
                _add_jacobian(left, right, 0, size, jacobian, lane_component[block, 0])
            else:  # over each lane's slots
                for s in range(LANES):
                    if on[s]:
                        _add_jacobian(left, right, s * length, length, jacobian,
                                      lane_component[block, s])

    # Small dense systems, one per component (hair: 2,228 of 8 x 8), indexed, not sliced:
    # numpy's LAPACK calls cost ~1 us of overhead each, and so did copies and views.
    @numba.njit(**_INLINE)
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

    @numba.njit(**_INLINE)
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

    @numba.njit(**_INLINE)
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
         positions, fuse, out) = arguments
        (q_hat, b0, value, jacobian, force, trial, residual, active, placed, empty, scratch,
         factors, pivot, history, history_norm, history_count, renewing, stalled, distance,
         component_evaluations) = work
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
                    for k in range(component * m, component * m + m):
                        trial[k] = q_hat[k] + b0[k] * force[k]
            with_positions = fuse and iteration > 0
            _pass_blocks(size, (data, node_index, lane_mode, lane_component, loads, torque,
                                coefficients, trial, rest, value, jacobian, True,
                                with_jacobian, positions, with_positions, q, empty, False,
                                empty, False, active), first_block, last_block, scratch)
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

    @numba.njit(**_JIT)
    def _blocked_step(size, arguments):
        """One modal warping step. out (3, K) receives q1, v1 and the force. With ``fuse``
        (the force nodes are all the nodes) ``positions`` receive the positions at q1,
        each component's from its last force evaluation where it converged there.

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
        tolerance, iterations, rest, positions, fuse, components, out, local,
        component_evaluations)."""
        numba.literally(size)
        (q, v, transition, load, data, node_index, lane_mode, lane_component, loads, torque,
         coefficients, fixed, guess, use_guess, implicit, tolerance, iterations, rest,
         positions, fuse, components, out, local, component_evaluations) = arguments
        count = q.shape[0]
        m = data.shape[2]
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
        scratch = _scratch(size, m)
        evaluations = 0
        jacobians = 0
        converged = True
        if not implicit or not use_guess:
            _block_pass(size, (data, node_index, lane_mode, lane_component, loads, torque,
                               coefficients, q, rest, value, jacobian, True, False, empty,
                               False, q, empty, False, empty, False, active))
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
                    component_evaluations)
            step_arguments = arguments[:20] + (out,)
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
                _block_pass(size, (data, node_index, lane_mode, lane_component, loads,
                                   torque, coefficients, out[0], rest, value, jacobian, False,
                                   False, positions, True, q, empty, False, empty, False,
                                   missing))
            written = True
        return evaluations, converged, written, jacobians

    # One entry point per block size, the size a literal there (a literal argument given
    # from Python would be dispatched anew at every call: 0.6 s); the arguments travel as
    # one tuple.
    @numba.njit(**_JIT)
    def _pass_128(arguments):
        return _block_pass(128, arguments)

    @numba.njit(**_JIT)
    def _pass_256(arguments):
        return _block_pass(256, arguments)

    @numba.njit(**_JIT)
    def _step_128(arguments):
        return _blocked_step(128, arguments)

    @numba.njit(**_JIT)
    def _step_256(arguments):
        return _blocked_step(256, arguments)

    _PASSES = {128: _pass_128, 256: _pass_256}
    _STEPS = {128: _step_128, 256: _step_256}

_NO_ROWS = np.empty((1, 3))


def has_torque(loads: np.ndarray) -> bool:
    """Whether blocked loads (``block_loads``) have moments: without them the kernels skip
    the rotational rows."""
    return bool(np.any(loads[:, :, 3:]))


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
    _PASSES[modes.data.shape[3]]((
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
                 component_evaluations: np.ndarray | None = None) -> StepResult:
    """One compiled modal warping step over blocked modes (numba only).

    ``positions`` (n, 3): when given (the force nodes are all the nodes), it receives the
    positions at the step's end from the last force evaluation. The Jacobian is taken
    at every step (carrying the Newton matrices across steps was measured to cost more
    evaluations than it saves: ``rodsim.dynamics.WarpingStepper.step``). ``torque``:
    ``has_torque(loads)`` when known (found from ``loads`` otherwise).
    ``component_evaluations`` (component_count,) int64: receives the force evaluations
    each component took.
    """
    count = q.shape[0]
    out = np.empty((3, count))
    if component_evaluations is None:
        component_evaluations = np.empty(modes.component_count, dtype=np.int64)
    use_guess = guess is not None
    fuse = positions is not None
    evaluations, converged, written, jacobians = _STEPS[modes.data.shape[3]]((
        q, v, propagator.transition, propagator.load, modes.data,
        modes.node_index, modes.lane_mode, modes.lane_component, loads,
        has_torque(loads) if torque is None else torque, coefficients, fixed,
        guess if use_guess else q, use_guess, implicit, tolerance, iterations, modes.rest,
        positions if fuse else _NO_ROWS, fuse, modes.component_count, out, modes.local,
        component_evaluations))
    return StepResult(out[0], out[1], out[2], evaluations, jacobians, converged, written)
