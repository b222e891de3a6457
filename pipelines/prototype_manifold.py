"""Prototype: how close do reduced kinematic maps get to the full model's equilibrium?"""
import sys, time
import numpy as np
import scipy.optimize as so
import scipy.sparse as sp
import scipy.sparse.linalg as spl
sys.path.insert(0, '/work/main/tests')
from test_nonlinear_full_common import make_graph, loads_of, rod, square_frame, PAPER_EI, RUBBER
from rodsim.fem.assembly import assemble, fixed_dof_mask
from rodsim.methods.nonlinear_full import solve_static
from rodsim.methods.nonlinear_full.model import NonlinearModel
from rodsim.rotations import exp_map, left_jacobian
from rodsim.modal.eigen import lowest_eigenpairs

def basis_of(graph, loads, m):
    K, M = assemble(graph)
    fixed = fixed_dof_mask(graph).ravel()
    free = np.flatnonzero(~fixed)
    Kf = K.tocsr()[free][:, free]; Mf = M.tocsr()[free][:, free]
    import scipy.linalg as sl
    w, v = sl.eigh(Kf.toarray(), Mf.toarray())
    shapes = [v[:, :m]]
    n6 = 6 * graph.node_count
    for p in loads.patterns:
        f = np.zeros((graph.node_count, 6)); f[p.nodes] += p.values
        s = spl.spsolve(Kf.tocsc(), f.ravel()[free])
        shapes.append(s[:, None])
    B = np.concatenate(shapes, axis=1)
    # M-orthonormalize
    Q, _ = np.linalg.qr(B)
    full = np.zeros((n6, Q.shape[1])); full[free] = Q
    return full.reshape(graph.node_count, 6, -1)

class Map:
    def __init__(self, graph, basis, kind):
        self.g, self.b, self.kind = graph, basis, kind
        self.rest = graph.node_position
        n = graph.node_count
        edges = graph.edge_nodes
        self.edges = edges
        if kind == 'stitch':
            rows = np.repeat(np.arange(len(edges)), 2)
            D = sp.csr_matrix((np.tile([-1.0, 1.0], len(edges)), (rows, edges.ravel())), shape=(len(edges), n))
            anchored = fixed_dof_mask(graph)[:, :3].all(axis=1)
            self.free_nodes = np.flatnonzero(~anchored)
            self.D = D
            Df = D[:, self.free_nodes]
            self.L = spl.factorized((Df.T @ Df).tocsc())
            self.Df = Df
            self.Da = D[:, np.flatnonzero(anchored)]
            self.anch = np.flatnonzero(anchored)
    def config(self, q):
        u = self.b[:, :3] @ q; w = self.b[:, 3:] @ q
        R = exp_map(w)
        if self.kind == 'linear':
            return self.rest + u, R
        # stitch: chords rotated by the edges' mean rotation, with strain
        e = self.edges
        d = self.rest[e[:, 1]] - self.rest[e[:, 0]]
        we = 0.5 * (w[e[:, 0]] + w[e[:, 1]])
        strain = d + u[e[:, 1]] - u[e[:, 0]] - np.cross(we, d)
        c = np.einsum('eij,ej->ei', exp_map(we), strain)
        rhs = c - self.Da @ self.rest[self.anch]
        x = self.rest.copy()
        sol = np.column_stack([self.L(self.Df.T @ rhs[:, k]) for k in range(3)])
        x[self.free_nodes] = sol
        return x, R

def potential(model, factors, forces, x, R):
    e = model.strain_energy(x, R) + model.gravity_energy(x, R, factors)
    for nodes, F in forces:
        e -= np.sum(F * (x[nodes] - model.rest[nodes]))
    return e

def solve_reduced(graph, loads, forces, kind, m, q0=None):
    basis = basis_of(graph, loads, m)
    mp = Map(graph, basis, kind)
    model = NonlinearModel(graph, loads=loads, fixed_dof=fixed_dof_mask(graph))
    factors = model.loads.full()
    k = basis.shape[2]
    def f(q):
        x, R = mp.config(q)
        return potential(model, factors, forces, x, R)
    def grad(q, h=1e-7):
        x, R = mp.config(q)
        ev = model.evaluate(x, R, factors)
        r = ev.residual
        g = np.zeros(k)
        for j in range(k):
            dq = np.zeros(k); dq[j] = h
            xp, Rp = mp.config(q + dq); xm, Rm = mp.config(q - dq)
            dx = (xp - xm) / (2 * h)
            from rodsim.rotations import log_map
            dphi = log_map(Rp @ np.swapaxes(Rm, 1, 2)) / (2 * h)
            g[j] = np.sum(r[:, :3] * dx) + np.sum(r[:, 3:] * dphi)
        return g
    q = np.zeros(k) if q0 is None else q0
    # load continuation
    res = so.minimize(f, q, jac=grad, method='BFGS', options={'gtol': 1e-12, 'maxiter': 5000})
    x, R = mp.config(res.x)
    return x, R, res

def compare(name, graph, loads, forces, m=8):
    t = time.time()
    path = solve_static(graph, loads=loads, fixed_dof=fixed_dof_mask(graph), increments=20)
    qf = path.final.q.reshape(-1, 6)
    xf = graph.node_position + qf[:, :3]
    U = np.linalg.norm(qf[:, :3], axis=1).max()
    out = [f"{name}: full U={U:.4g} m complete={path.complete}"]
    for kind in ('linear', 'stitch'):
        for mm in (m, 2 * m):
            try:
                x, R, res = solve_reduced(graph, loads, forces, kind, mm)
                err = np.linalg.norm(x - xf, axis=1).max() / U
                out.append(f"  {kind:7s} m={mm:3d}(+{len(loads.patterns)}): settled max node err / U = {err:.2e}  ({res.nit} it, {res.message[:30]})")
            except Exception as exc:
                out.append(f"  {kind} m={mm}: failed {exc}")
    print('\n'.join(out), f"{time.time()-t:.1f}s", flush=True)

if __name__ == '__main__':
    L = 0.2
    g = rod(32)
    for gr in (9.8, 19.6):
        compare(f"paper rod g={gr}", g, loads_of(g, gravity=(0, -gr, 0)), [])
    for p in (5, 10):
        P = p * PAPER_EI / L**2
        F = np.array([0, -P, 0])
        compare(f"paper rod P={p}", g, loads_of(g, point=(([31], F, (0, 0, 0), 'world'),)), [([31], F)])
    sq = square_frame(side=0.2, per_side=16)
    for gr in (2.45, 9.8):
        compare(f"square frame g={gr}", sq, loads_of(sq, gravity=(0, -gr, 0)), [])
    cc = rod(33, fixed=(([0, 32], 'all'),))
    for gr in (9.8, 98):
        compare(f"clamped both g={gr}", cc, loads_of(cc, gravity=(0, -gr, 0)), [])

def continuation(name, graph, loads_fn, kind, m, steps=10):
    path = solve_static(graph, loads=loads_fn(1.0), fixed_dof=fixed_dof_mask(graph), increments=20)
    qf = path.final.q.reshape(-1, 6); xf = graph.node_position + qf[:, :3]
    U = np.linalg.norm(qf[:, :3], axis=1).max()
    model = NonlinearModel(graph, loads=loads_fn(1.0), fixed_dof=fixed_dof_mask(graph))
    Rf = exp_map(qf[:, 3:])
    e_full = potential(model, model.loads.full(), [], xf, Rf)
    q = None
    for s in np.linspace(1.0 / steps, 1.0, steps):
        x, R, res = solve_reduced(graph, loads_fn(s), [], kind, m, q0=q)
        q = res.x
    model1 = model
    e_red = potential(model1, model1.loads.full(), [], x, R)
    print(f"{name} {kind} m={m}: err/U={np.linalg.norm(x - xf, axis=1).max() / U:.3e}  E_full={e_full:.6e} E_red={e_red:.6e}", flush=True)
