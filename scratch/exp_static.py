"""Scratch: static equilibria of the full exact energy on reduced maps (not the product)."""
import sys
import time

import numpy as np
import scipy.linalg as sl
import scipy.optimize as so
import scipy.sparse as sp
import scipy.sparse.linalg as spl

sys.path.insert(0, "/tmp/wt_rx/tests")
from test_nonlinear_full_common import PAPER_EI, loads_of, rod, square_frame  # noqa

from rodsim.fem.assembly import assemble, fixed_dof_mask  # noqa
from rodsim.methods.nonlinear_full import solve_static  # noqa
from rodsim.methods.nonlinear_full.model import NonlinearModel  # noqa
from rodsim.rotations import exp_map, left_jacobian, log_map, rotate  # noqa


class Stitch:
    """X(q): node rotations exp(W q), edge chords exp(w_e)(d_e + S q), positions by LSQ."""

    def __init__(self, graph, W, S):
        self.rest = graph.node_position
        self.e = graph.edge_nodes
        n, m = graph.node_count, len(self.e)
        self.d = self.rest[self.e[:, 1]] - self.rest[self.e[:, 0]]
        rows = np.repeat(np.arange(m), 2)
        D = sp.csr_matrix((np.tile([-1.0, 1.0], m), (rows, self.e.ravel())), shape=(m, n))
        anch = fixed_dof_mask(graph)[:, :3].all(axis=1)
        self.free = np.flatnonzero(~anch)
        self.anch = np.flatnonzero(anch)
        self.Df = D[:, self.free].tocsr()
        self.Da = D[:, self.anch].tocsr()
        self.solve = spl.factorized((self.Df.T @ self.Df).tocsc())
        self.W, self.S = W, S

    def config(self, q):
        w = self.W @ q
        eps = self.S @ q
        we = 0.5 * (w[self.e[:, 0]] + w[self.e[:, 1]])
        c = rotate(we, self.d + eps)
        rhs = self.Df.T @ (c - self.Da @ self.rest[self.anch])
        x = self.rest.copy()
        x[self.free] = np.column_stack([self.solve(rhs[:, k]) for k in range(3)])
        return x, exp_map(w), (w, we, c)

    def vjp(self, q, aux, r):
        """dE/dq for the residual r (N, 6) at config(q)."""
        w, we, c = aux
        y = np.zeros_like(self.rest)
        gx = r[self.free, :3]
        y[self.free] = np.column_stack([self.solve(gx[:, k]) for k in range(3)])
        gc = y[self.e[:, 1]] - y[self.e[:, 0]]
        h = rotate(-we, gc)
        gwe = np.einsum("eji,ej->ei", left_jacobian(we), np.cross(c, gc))
        gw = np.einsum("nji,nj->ni", left_jacobian(w), r[:, 3:])
        np.add.at(gw, self.e[:, 0], 0.5 * gwe)
        np.add.at(gw, self.e[:, 1], 0.5 * gwe)
        return np.einsum("nik,ni->k", self.W, gw) + np.einsum("eik,ei->k", self.S, h)


def fem_basis(graph, loads, m):
    K, M = assemble(graph)
    free = np.flatnonzero(~fixed_dof_mask(graph).ravel())
    Kf = K.tocsr()[free][:, free].toarray()
    Mf = M.tocsr()[free][:, free].toarray()
    lam, v = sl.eigh(Kf, Mf)
    cols = [v[:, :m]]
    for p in loads.patterns:
        f = np.zeros((graph.node_count, 6))
        np.add.at(f, p.nodes, p.values)
        cols.append(np.linalg.solve(Kf, f.ravel()[free])[:, None])
    B = np.concatenate(cols, axis=1)
    full = np.zeros((6 * graph.node_count, B.shape[1]))
    full[free] = B
    return full.reshape(graph.node_count, 6, -1), (K, M, free, Kf, Mf)


def node_to_rs(graph, phi):
    """(N, 6, k) linear (u, psi) fields -> W (N, 3, k), S (E, 3, k) linear strain."""
    e = graph.edge_nodes
    d = graph.node_position[e[:, 1]] - graph.node_position[e[:, 0]]
    u, psi = phi[:, :3], phi[:, 3:]
    we = 0.5 * (psi[e[:, 0]] + psi[e[:, 1]])
    S = u[e[:, 1]] - u[e[:, 0]] - np.cross(we, d[:, :, None], axisa=1, axisb=1, axisc=1)
    return psi.copy(), S


def snapshot_rs(graph, x, R):
    e = graph.edge_nodes
    d = graph.node_position[e[:, 1]] - graph.node_position[e[:, 0]]
    w = log_map(R)
    we = 0.5 * (w[e[:, 0]] + w[e[:, 1]])
    eps = rotate(-we, x[e[:, 1]] - x[e[:, 0]]) - d
    return w, eps


def orthonormalize(W, S, scale, tol=1e-9):
    A = np.concatenate([W.reshape(-1, W.shape[-1]) * scale, S.reshape(-1, S.shape[-1])])
    A = A / np.maximum(np.linalg.norm(A, axis=0), 1e-300)
    U, s, _ = np.linalg.svd(A, full_matrices=False)
    keep = s > tol * s[0]
    Q = U[:, keep]
    nW = W.shape[0] * 3
    return Q[:nW].reshape(W.shape[0], 3, -1) / scale, Q[nW:].reshape(S.shape[0], 3, -1)


class Problem:
    def __init__(self, graph, loads, forces):
        self.graph, self.loads, self.forces = graph, loads, forces
        self.model = NonlinearModel(graph, loads=loads, fixed_dof=fixed_dof_mask(graph))

    def energy_grad(self, st, q, lam):
        x, R, aux = st.config(q)
        fac = self.model.loads.full().scaled(lam)
        e = self.model.strain_energy(x, R) + self.model.gravity_energy(x, R, fac)
        for nodes, F in self.forces:
            e -= lam * np.sum(F * (x[nodes] - self.model.rest[nodes]))
        r = self.model.evaluate(x, R, fac).residual
        return e, st.vjp(q, aux, r)


def internal_grad_z(graph, model, st_full, z):
    x, R, aux = st_full.config(z)
    fac = model.loads.full().scaled(0.0)
    r = model.evaluate(x, R, fac).residual
    return st_full.vjp(z, aux, r)


def modal_derivatives(graph, model, phi, Kf, free, pairs, h=1e-4):
    """MD_ij in node (u, psi) space by central differences of the internal force in z."""
    n = graph.node_count
    eye = np.eye(6 * n).reshape(n, 6, 6 * n)
    Wz, Sz = node_to_rs(graph, eye)
    stz = Stitch(graph, Wz, Sz)
    flat = phi.reshape(6 * n, -1)
    out = []
    for i, j in pairs:
        a, b = flat[:, i], flat[:, j]
        sa, sb = h / np.abs(a).max(), h / np.abs(b).max()
        g = (internal_grad_z(graph, model, stz, sa * a + sb * b)
             - internal_grad_z(graph, model, stz, sa * a - sb * b)
             - internal_grad_z(graph, model, stz, -sa * a + sb * b)
             + internal_grad_z(graph, model, stz, -sa * a - sb * b)) / (4 * sa * sb)
        md = np.zeros(6 * n)
        md[free] = -np.linalg.solve(Kf, g[free])
        out.append(md)
    return np.array(out).T.reshape(n, 6, -1)


class Result:
    pass


def safe_eg(prob, st, q, lam):
    try:
        return prob.energy_grad(st, q, lam)
    except Exception:  # noqa
        return np.inf, None


def newton_min(prob, st, q, lam, iters=60, tol=1e-11):
    k = q.size
    e, g = safe_eg(prob, st, q, lam)
    nit = 0
    for nit in range(iters):
        h = 1e-7
        H = np.empty((k, k))
        for j in range(k):
            dq = np.zeros(k)
            dq[j] = h
            H[:, j] = (prob.energy_grad(st, q + dq, lam)[1] - prob.energy_grad(st, q - dq, lam)[1]) / (2 * h)
        H = 0.5 * (H + H.T)
        lam_min = np.linalg.eigvalsh(H)[0]
        shift = 0.0 if lam_min > 1e-12 * abs(np.linalg.eigvalsh(H)[-1]) else -lam_min + 1e-8 * abs(np.linalg.eigvalsh(H)[-1])
        p = -np.linalg.solve(H + shift * np.eye(k), g)
        t = 1.0
        while t > 1e-6:
            e2, g2 = safe_eg(prob, st, q + t * p, lam)
            if e2 <= e + 1e-4 * t * (g @ p):
                break
            t *= 0.5
        q, e, g = q + t * p, e2, g2
        if np.linalg.norm(t * p) < tol * max(1.0, np.linalg.norm(q)):
            break
    r = Result()
    r.fun, r.nit, r.x = e, nit, q
    return r


def solve_reduced(prob, st, steps=10, q0=None):
    k = st.W.shape[-1]
    q = np.zeros(k) if q0 is None else q0
    for lam in np.linspace(1.0 / steps, 1.0, steps):
        res = newton_min(prob, st, q, lam)
        q = res.x
    x, R, _ = st.config(q)
    return x, R, q, res


def reference(graph, loads, increments=20):
    path = solve_static(graph, loads=loads, fixed_dof=fixed_dof_mask(graph), increments=increments)
    assert path.complete, path.message
    out = []
    for lam, s in path.steps:
        qf = s.q.reshape(-1, 6)
        out.append((lam, graph.node_position + qf[:, :3], exp_map(qf[:, 3:])))
    return out


def run_case(name, graph, loads, forces, variants, m=8):
    t0 = time.time()
    path = reference(graph, loads)
    xf = path[-1][1]
    U = np.linalg.norm(xf - graph.node_position, axis=1).max()
    prob = Problem(graph, loads, forces)
    phi, (K, M, free, Kf, Mf) = fem_basis(graph, loads, m)
    scale = float(np.mean(np.linalg.norm(prob.model.props.rest_length)))
    scale = float(np.mean(prob.model.props.rest_length))
    print(f"{name}: U = {U:.4g} m, full path {len(path)} steps, {time.time() - t0:.1f} s",
          flush=True)
    for variant in variants:
        t1 = time.time()
        cols = phi
        if "md" in variant:
            idx = list(range(phi.shape[-1]))
            pairs = [(i, j) for a, i in enumerate(idx) for j in idx[a:]]
            md = modal_derivatives(graph, prob.model, phi, Kf, free, pairs)
            cols = np.concatenate([phi, md], axis=2)
        W, S = node_to_rs(graph, cols)
        if "cor" in variant:
            Wc, Sc = correctors(graph, Kf, free, closing_edges(graph))
            W = np.concatenate([W, Wc], axis=2)
            S = np.concatenate([S, Sc], axis=2)
        if "snap" in variant:
            count = int(variant.split("snap")[1].split("+")[0])
            picks = np.linspace(0, len(path) - 1, count + 1).round().astype(int)[1:]
            ws, es = zip(*[snapshot_rs(graph, path[i][1], path[i][2]) for i in picks],
                         strict=True)
            W = np.concatenate([W, np.stack(ws, axis=-1)], axis=2)
            S = np.concatenate([S, np.stack(es, axis=-1)], axis=2)
        W, S = orthonormalize(W, S, scale)
        st = Stitch(graph, W, S)
        try:
            x, R, q, res = solve_reduced(prob, st)
            err = np.linalg.norm(x - xf, axis=1).max() / U
            ef = prob.energy_grad(st, np.zeros(W.shape[-1]), 1.0)[0]
            e_red = res.fun
            # full energy at the full solution
            model = prob.model
            fac = model.loads.full()
            e_full = model.strain_energy(xf, path[-1][2]) + model.gravity_energy(
                xf, path[-1][2], fac) - sum(np.sum(F * (xf[n] - graph.node_position[n]))
                                            for n, F in forces)
            print(f"  {variant:14s} k={W.shape[-1]:3d}: err/U = {err:.3e}  E_red {e_red:.6e} "
                  f"E_full {e_full:.6e} ({res.nit} it, {time.time() - t1:.1f} s)", flush=True)
            del ef
        except Exception as exc:  # noqa
            print(f"  {variant}: failed {exc!r}", flush=True)


def closing_edges(graph):
    """Edges not in a BFS spanning forest grown from the position-anchored nodes (one
    ground node) and from each unanchored component's first node."""
    import collections
    n = graph.node_count
    anch = fixed_dof_mask(graph)[:, :3].all(axis=1)
    adj = [[] for _ in range(n)]
    for k, (a, b) in enumerate(graph.edge_nodes):
        adj[a].append((b, k))
        adj[b].append((a, k))
    seen = anch.copy()
    used = np.zeros(len(graph.edge_nodes), bool)
    queue = collections.deque(np.flatnonzero(anch))
    order = list(np.flatnonzero(anch)) + list(range(n))
    for start in order:
        if not seen[start]:
            seen[start] = True
            queue.append(start)
        while queue:
            i = queue.popleft()
            for j, k in adj[i]:
                if not seen[j]:
                    seen[j] = True
                    used[k] = True
                    queue.append(j)
    # edges between two anchored nodes carry no unknowns: not loops of the stitch
    both = anch[graph.edge_nodes].all(axis=1)
    return np.flatnonzero(~used & ~both)


def correctors(graph, Kf, free, edges):
    import dataclasses
    n = graph.node_count
    out = []
    for e in edges:
        single = dataclasses.replace(graph, edge_nodes=graph.edge_nodes[e:e + 1],
                                     edge_frame=graph.edge_frame[e:e + 1])
        Ke, _ = assemble(single)
        a, b = graph.edge_nodes[e]
        for k in range(3):
            u0 = np.zeros((n, 6))
            u0[b, k] = 1.0
            f = Ke @ u0.ravel()
            z = np.zeros(6 * n)
            z[free] = np.linalg.solve(Kf, f[free])
            out.append((z.reshape(n, 6), e, k))
    W = np.stack([z[:, 3:] for z, _, _ in out], axis=-1)
    _, S = node_to_rs(graph, np.stack([z for z, _, _ in out], axis=-1))
    for col, (_, e, k) in enumerate(out):
        S[e, k, col] -= 1.0
    return W, S


if __name__ == "__main__":
    which = sys.argv[1].split(",")
    variants = sys.argv[2].split(",") if len(sys.argv) > 2 else ["base", "cor"]
    if "frame" in which:
        sq = square_frame(side=0.2, per_side=16)
        for g in (1.0, 2.45):
            run_case(f"square frame g={g}", sq, loads_of(sq, gravity=(0, -g, 0)), [], variants)
    if "both" in which:
        cc = rod(33, fixed=(([0, 32], "all"),))
        for g in (9.8, 98.0):
            run_case(f"clamped both g={g}", cc, loads_of(cc, gravity=(0, -g, 0)), [], variants)
    if "rod" in which:
        g1 = rod(32)
        for g in (4.9, 9.8, 19.6):
            run_case(f"paper rod g={g}", g1, loads_of(g1, gravity=(0, -g, 0)), [], variants)
        for p in (1, 2, 5, 10):
            F = np.array([0, -p * PAPER_EI / 0.2**2, 0])
            run_case(f"paper rod P={p}", g1, loads_of(g1, point=(([31], F, (0, 0, 0), "world"),)),
                     [([31], F)], variants)

