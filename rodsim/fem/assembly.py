"""Global stiffness and mass matrices of a rod graph, and its fixed DOFs.

DOFs are node-major in world axes: node i owns rows 6i..6i+5 = (u_x, u_y, u_z, psi_x,
psi_y, psi_z). Each edge contributes four 6 x 6 node blocks (a, b) = (00, 01, 10, 11).
``BlockPattern`` sorts these contributions once by (block row, block column). Assembly
walks the block rows in chunks: it computes each chunk's contributions in world axes
(``elements.world_blocks``), sums the diagonal blocks (off-diagonal ones have a single
contribution unless edges repeat) and writes the CSR entries of those rows. Temporaries
stay chunk-sized, in cache; K and M share one index structure.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rodsim.errors import InputError
from rodsim.fem.elements import mass_scalars, stiffness_scalars, world_blocks
from rodsim.fem.sections import section_properties
from rodsim.geometry.graph import RodGraph

if TYPE_CHECKING:
    import scipy.sparse as sp

DOF_PER_NODE = 6
FIXED_COLUMNS = {"all": slice(0, 6), "position": slice(0, 3), "rotation": slice(3, 6)}
_CHUNK_CONTRIBUTIONS = 1 << 11  # ~1.5 MB of temporaries: they stay in L2 (4x faster here)


@dataclass(frozen=True, eq=False)
class BlockPattern:
    """Where the node blocks of every edge land in the (6N, 6N) matrices.

    Attributes:
        node_count: N.
        contribution_edge: (4E,) edge of each contribution, sorted by (row, column).
        contribution_code: (4E,) int8 2a + b: the edge's node block (a, b).
        slot_start: (block_count + 1,) first contribution of each distinct block, then 4E.
        slot_row: (block_count,) block row (node) of each distinct block.
        slot_col: (block_count,) block column of each distinct block.
        row_slots: (N + 1,) block-row pointers into the distinct blocks.
        indptr: (6N + 1,) CSR row pointers.
    """

    node_count: int
    contribution_edge: np.ndarray
    contribution_code: np.ndarray
    slot_start: np.ndarray
    slot_row: np.ndarray
    slot_col: np.ndarray
    row_slots: np.ndarray
    indptr: np.ndarray

    @classmethod
    def from_edges(cls, edge_nodes: np.ndarray, node_count: int) -> BlockPattern:
        """Pattern of (edge_count, 2) node pairs; blocks of repeated pairs are summed."""
        first, second = edge_nodes[:, 0].astype(np.int64), edge_nodes[:, 1].astype(np.int64)
        rows = np.stack([first, first, second, second], axis=1).reshape(-1)
        cols = np.stack([first, second, first, second], axis=1).reshape(-1)
        key = rows * node_count + cols
        order = np.argsort(key, kind="stable")
        sorted_key = key[order]
        is_start = np.ones(order.size, dtype=bool)
        is_start[1:] = sorted_key[1:] != sorted_key[:-1]
        slot_start = np.flatnonzero(is_start)
        slot_row, slot_col = np.divmod(sorted_key[slot_start], node_count)
        row_slots = np.zeros(node_count + 1, dtype=np.int64)
        np.cumsum(np.bincount(slot_row, minlength=node_count), out=row_slots[1:])
        indptr = np.zeros(DOF_PER_NODE * node_count + 1, dtype=np.int64)
        np.cumsum(np.repeat(DOF_PER_NODE * np.diff(row_slots), DOF_PER_NODE), out=indptr[1:])
        return cls(node_count=node_count, contribution_edge=order // 4,
                   contribution_code=(order % 4).astype(np.int8),
                   slot_start=np.append(slot_start, order.size), slot_row=slot_row,
                   slot_col=slot_col, row_slots=row_slots, indptr=indptr)

    @property
    def block_count(self) -> int:
        return int(self.slot_row.size)

    def row_chunks(self) -> list[tuple[int, int]]:
        """Block-row ranges [I0, I1) of about ``_CHUNK_CONTRIBUTIONS`` contributions each."""
        total = self.contribution_edge.size
        row_start = self.slot_start[self.row_slots]
        cuts = np.searchsorted(row_start, np.arange(_CHUNK_CONTRIBUTIONS, total,
                                                    _CHUNK_CONTRIBUTIONS))
        bounds = np.unique(np.concatenate([[0], cuts, [self.node_count]]))
        return list(zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True))

    def _offsets(self, s0: int, s1: int) -> np.ndarray:
        """(s1 - s0, 36) CSR data offsets, relative to 36 s0, of entries (s, 6 i + j).

        Block row I holds slots row_slots[I]..row_slots[I+1]; its CSR data is laid out
        as (6 rows i, nb_I slots, 6 columns j) from offset 36 row_slots[I].
        """
        row = self.slot_row[s0:s1]
        first = self.row_slots[row]
        count = self.row_slots[row + 1] - first
        base = 36 * (first - s0) + 6 * (np.arange(s0, s1) - first)
        offsets = (base[:, None, None] + (6 * count)[:, None, None] * np.arange(6)[None, :, None]
                   + np.arange(6)[None, None, :])
        return offsets.reshape(-1, 36)

    def assemble(self, scalars: dict[str, np.ndarray], edge_frame: np.ndarray
                 ) -> dict[str, sp.csr_matrix]:
        """Sum element matrices given by template scalars into (6N, 6N) CSR matrices.

        Args:
            scalars: "stiffness" and/or "mass" -> (E, T) template coefficients.
            edge_frame: (E, 3, 3) edge frames, rows local x, y, z in world axes.
        """
        nnz = 36 * self.block_count
        data = {name: np.empty(nnz) for name in scalars}
        indices = np.empty(nnz, dtype=np.int32 if nnz < 2**31 else np.int64)
        column_run = np.arange(6)
        for row0, row1 in self.row_chunks():
            s0, s1 = int(self.row_slots[row0]), int(self.row_slots[row1])
            if s0 == s1:
                continue
            c0, c1 = int(self.slot_start[s0]), int(self.slot_start[s1])
            edges = self.contribution_edge[c0:c1]
            blocks = world_blocks({name: values[edges] for name, values in scalars.items()},
                                  edge_frame[edges], self.contribution_code[c0:c1])
            offsets = self._offsets(s0, s1)
            chunk = slice(36 * s0, 36 * s1)
            columns = DOF_PER_NODE * self.slot_col[s0:s1, None, None] + column_run
            indices[chunk][offsets] = np.broadcast_to(columns, (s1 - s0, 6, 6)).reshape(-1, 36)
            # Off-diagonal blocks have one contribution (unless edges repeat); sum the rest.
            starts = self.slot_start[s0:s1 + 1] - c0
            counts = np.diff(starts)
            single = np.flatnonzero(counts == 1)
            multi = np.flatnonzero(counts > 1)
            multi_counts = counts[multi]
            multi_starts = np.zeros(multi.size, dtype=np.int64)
            np.cumsum(multi_counts[:-1], out=multi_starts[1:])
            take = np.repeat(starts[multi] - multi_starts, multi_counts) + \
                np.arange(int(multi_counts.sum()))
            for name, values in blocks.items():
                summed = np.empty((s1 - s0, 36))
                summed[single] = values[starts[single]]
                if multi.size:
                    summed[multi] = np.add.reduceat(values[take], multi_starts, axis=0)
                data[name][chunk][offsets] = summed
        import scipy.sparse as sp

        size = DOF_PER_NODE * self.node_count
        indptr = self.indptr.astype(indices.dtype)
        return {name: sp.csr_matrix((values, indices, indptr), shape=(size, size))
                for name, values in data.items()}


def template_scalars(graph: RodGraph, names: tuple[str, ...] = ("stiffness", "mass")
                     ) -> dict[str, np.ndarray]:
    """Per-edge template coefficients {"stiffness": (E, 8), "mass": (E, 4)} (those named)."""
    length = graph.edge_length
    bad = np.flatnonzero(~(length > 0))
    if bad.size:
        edge = int(bad[0])
        raise InputError(f"graph edge {edge} (nodes {graph.edge_nodes[edge].tolist()}) has "
                         "zero length; rebuild the graph with a larger weld distance")
    props = section_properties(graph.section)
    makers = {"stiffness": stiffness_scalars, "mass": mass_scalars}
    scalars = {name: makers[name](length, props, graph.material) for name in names}
    # A zero stiffness coefficient is a mechanism (reported by compute_modes); zero mass,
    # inf or NaN cannot be solved at all.
    for name, values in scalars.items():
        valid = (values > 0) if name == "mass" else (values >= 0)
        bad = np.flatnonzero(~(np.isfinite(values) & valid).all(axis=1))
        if bad.size:
            edge = int(bad[0])
            raise InputError(f"graph edge {edge}: its {name} coefficients are "
                             f"{'zero or ' if name == 'mass' else ''}not finite (section, "
                             "material or length out of floating-point range); check their "
                             "units and rebuild the graph")
    return scalars


def assemble(graph: RodGraph, *, pattern: BlockPattern | None = None
             ) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Global (6N, 6N) float64 stiffness K and consistent mass M, node-major, world axes.

    ``pattern`` may be passed to reuse the index structure of the same edge list.
    """
    if pattern is None:
        pattern = BlockPattern.from_edges(graph.edge_nodes, graph.node_count)
    matrices = pattern.assemble(template_scalars(graph), graph.edge_frame)
    return matrices["stiffness"], matrices["mass"]


def strain_operator(graph: RodGraph) -> sp.csr_matrix:
    """G (6E, 6N), the square root of the stiffness: K = G^T G, K as ``assemble``'s.

    Row 6e + r of G is a weighted strain of edge e in its local axes: r = 0 stretch
    sqrt(E A / L) x.(u_1 - u_0); r = 1 twist sqrt(G J / L) x.(psi_1 - psi_0); r = 2, 3
    bending in the x-y plane and r = 4, 5 in the x-z plane. The Hermite element's bending
    energy is (E I / L) (4 t_0^2 + 4 t_0 t_1 + 4 t_1^2) in the end rotations relative to
    the chord, t_a = z.psi_a - y.(u_1 - u_0) / L in the x-y plane (t_a = y.psi_a +
    z.(u_1 - u_0) / L in x-z, where psi_y = -du_z/dx), so its two rows are sqrt(E I / L)
    (2 t_0 + t_1) and sqrt(3 E I / L) t_1 (the Cholesky factor of [[4, 2], [2, 4]]).

    A Rayleigh quotient |G phi|^2 / phi^T M phi is accurate to ~eps sqrt(lambda
    lambda_max), where phi^T (K phi) with the assembled K is accurate only to ~eps
    lambda_max: the eigen-solver refines with G the modes of models whose spectrum spans
    more than double precision (``rodsim.modal.eigen``).
    """
    import scipy.sparse as sp

    scalars = template_scalars(graph, ("stiffness",))["stiffness"]  # validates the edges
    length = graph.edge_length
    first = graph.edge_nodes[:, 0].astype(np.int64)
    second = graph.edge_nodes[:, 1].astype(np.int64)
    axis_x, axis_y, axis_z = (graph.edge_frame[:, k] for k in range(3))
    row0 = DOF_PER_NODE * np.arange(graph.edge_count)
    rows, cols, vals = [], [], []

    def add(row: np.ndarray, node: np.ndarray, offset: int, axis: np.ndarray,
            weight: np.ndarray) -> None:  # row += weight * axis . dof[node, offset:offset+3]
        for k in range(3):
            rows.append(row)
            cols.append(DOF_PER_NODE * node + offset + k)
            vals.append(weight * axis[:, k])

    stretch = np.sqrt(scalars[:, 0])
    add(row0, second, 0, axis_x, stretch)
    add(row0, first, 0, axis_x, -stretch)
    twist = np.sqrt(scalars[:, 1])
    add(row0 + 1, second, 3, axis_x, twist)
    add(row0 + 1, first, 3, axis_x, -twist)
    # scalars[:, 4] and [:, 7] are E I_z / L and E I_y / L: (rotation axis, chord
    # direction, sign of the chord term) per plane.
    for plane, (rotation, chord, sign, bending) in enumerate(
            ((axis_z, axis_y, -1.0, scalars[:, 4]), (axis_y, axis_z, 1.0, scalars[:, 7]))):
        root = np.sqrt(bending)
        row = row0 + 2 + 2 * plane
        add(row, first, 3, rotation, 2.0 * root)  # 2 t_0 + t_1
        add(row, second, 3, rotation, root)
        add(row, second, 0, chord, 3.0 * sign * root / length)
        add(row, first, 0, chord, -3.0 * sign * root / length)
        root3 = np.sqrt(3.0) * root  # sqrt(3) t_1
        add(row + 1, second, 3, rotation, root3)
        add(row + 1, second, 0, chord, sign * root3 / length)
        add(row + 1, first, 0, chord, -sign * root3 / length)
    shape = (DOF_PER_NODE * graph.edge_count, DOF_PER_NODE * graph.node_count)
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=shape)


class ElementMass:
    """The consistent mass M (6N, 6N) of ``graph`` as an operator: ``M @ x`` for x (6N,) or
    (6N, k) sums the edges' 6 x 6 node blocks (``elements.world_blocks``), the same
    entries as ``assemble``'s matrix (summed in another order: equal to rounding);
    ``tocsr()`` assembles that matrix (scipy) for the methods that need it."""

    def __init__(self, graph: RodGraph) -> None:
        self.graph = graph
        edges = graph.edge_nodes.astype(np.int64)
        count = edges.shape[0]
        code = np.tile(np.arange(4, dtype=np.int8), count)  # blocks 00, 01, 10, 11
        edge = np.repeat(np.arange(count), 4)
        self._rows = edges[edge, code // 2]
        self._cols = edges[edge, code % 2]
        scalars = template_scalars(graph, ("mass",))["mass"]
        self._blocks = world_blocks({"mass": scalars[edge]}, graph.edge_frame[edge],
                                    code)["mass"].reshape(-1, 6, 6)
        size = DOF_PER_NODE * graph.node_count
        self.shape = (size, size)
        self._matrix = None

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        nodes = x.reshape(self.graph.node_count, DOF_PER_NODE, -1)
        out = np.zeros_like(nodes)
        np.add.at(out, self._rows, self._blocks @ nodes[self._cols])
        return out.reshape(x.shape)

    def tocsr(self) -> sp.csr_matrix:
        if self._matrix is None:
            self._matrix = assemble(self.graph)[1]
        return self._matrix


def fixed_dof_mask(graph: RodGraph) -> np.ndarray:
    """(N, 6) bool, True for DOFs fixed by ``graph.constraints`` on ``graph.node_sets``."""
    fixed = np.zeros((graph.node_count, DOF_PER_NODE), dtype=bool)
    for constraint in graph.constraints:
        where = f"graph constraint on node set {constraint.node_set!r}"
        if constraint.node_set not in graph.node_sets:
            raise InputError(f"{where}: no such node set in the graph; rebuild it with "
                             "rodsim build")
        if constraint.fix not in FIXED_COLUMNS:
            raise InputError(f"{where}: fix {constraint.fix!r} is not one of all, position, "
                             "rotation; rebuild the graph with rodsim build")
        nodes = np.asarray(graph.node_sets[constraint.node_set], dtype=np.int64)
        if nodes.size and (nodes.min() < 0 or nodes.max() >= graph.node_count):
            raise InputError(f"{where}: node indices outside 0..{graph.node_count - 1}; "
                             "rebuild the graph with rodsim build")
        fixed[nodes, FIXED_COLUMNS[constraint.fix]] = True
    return fixed
