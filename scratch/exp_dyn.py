"""Scratch: reduced dynamics on the stitch map with the full model's exact forces."""
import sys
import time

import h5py
import numpy as np

from rodsim.config.scenario import DampingConfig
from rodsim.fem.assembly import assemble, fixed_dof_mask
from rodsim.methods.exact.basis import FreeSolver, closing_edges, concatenate, correctors, \
    node_fields, ritz
from rodsim.methods.exact.stitch import StitchMap
from rodsim.methods.nonlinear_full.model import NonlinearModel
from rodsim.methods.nonlinear_full.stepper import GeneralizedAlpha
from rodsim.modal.eigen import lowest_eigenpairs
from rodsim.storage.graph_file import read_graph

sys.path.insert(0, "/tmp/wt_rx/tests")
from test_nonlinear_full_common import loads_of  # noqa


def node_masses(graph):
    from rodsim.fem.sections import section_properties
    rho_a = graph.material.density * section_properties(graph.section).area
    m = np.zeros(graph.node_count)
    np.add.at(m, graph.edge_nodes.ravel(), np.repeat(0.5 * rho_a * graph.edge_length, 2))
    return m


def build(graph, loads, m=8, use_correctors=True, extra=None):
    K, M = assemble(graph)
    fixed = fixed_dof_mask(graph)
    free = np.flatnonzero(~fixed.ravel())
    Kf = K.tocsr()[free][:, free]
    Mf = M.tocsr()[free][:, free]
    res = lowest_eigenpairs(Kf.tocsc(), Mf.tocsc(), m, shift=0.0, zero_tolerance=1e-9)
    vals, vecs = res.eigenvalue, res.vector
    shapes = np.zeros((6 * graph.node_count, m))
    shapes[free] = vecs[:, :m]
    parts = [node_fields(graph, shapes.reshape(graph.node_count, 6, m))]
    solve = FreeSolver(K, free)
    st = []
    for p in loads.patterns:
        f = np.zeros((graph.node_count, 6))
        np.add.at(f, p.nodes, p.values)
        st.append(solve(f.ravel()))
    if st:
        parts.append(node_fields(graph, np.array(st).T.reshape(graph.node_count, 6, -1)))
    anchored = fixed[:, :3].all(axis=1)
    closing = closing_edges(graph, anchored)
    if use_correctors and closing.size:
        parts.append(correctors(graph, solve, closing))
    if extra is not None:
        parts.append(extra)
    fields = concatenate(parts)
    nm = node_masses(graph)
    fields, eig = ritz(graph, fields, K, M, anchored, nm)
    return StitchMap(graph.node_position, graph.edge_nodes, anchored, fields, nm), eig, closing


class Reduced:
    def __init__(self, graph, loads, damping, dt, stitch, rho=0.5):
        self.graph, self.stitch, self.dt = graph, stitch, dt
        self.model = NonlinearModel(graph, loads=loads, fixed_dof=fixed_dof_mask(graph),
                                    damping=damping)
        self.scheme = GeneralizedAlpha.from_spectral_radius(rho)
        self.k = stitch.fields.count

    def residual(self, t, q, v, a):
        pose = self.stitch.pose(q)
        vel = self.stitch.apply(pose, v)
        acc = self.stitch.apply(pose, a) + self.stitch.curvature(pose, v)
        ev = self.model.evaluate(pose.position, pose.rotation, self.model.loads.factors(t),
                                 velocity=vel, acceleration=acc)
        return self.stitch.transpose(pose, ev.residual), pose

    def initial(self):
        k = self.k
        q, v = np.zeros(k), np.zeros(k)
        # consistent acceleration: solve R(0, 0, a) = 0 (linear in a)
        r0, _ = self.residual(0.0, q, v, np.zeros(k))
        cols = np.array([self.residual(0.0, q, v, np.eye(k)[j])[0] - r0 for j in range(k)]).T
        a = np.linalg.solve(cols, -r0)
        return q, v, a, a.copy()

    def step(self, t, q0, v0, a0, vd0, tol=1e-9, iters=30):
        s = self.scheme
        h = self.dt
        am, af, beta, gamma = s.alpha_m, s.alpha_f, s.beta, s.gamma

        def kin(q1):
            acc = (q1 - q0 - h * v0 - h * h * (0.5 - beta) * a0) / (beta * h * h)
            v1 = v0 + h * ((1 - gamma) * a0 + gamma * acc)
            vd1 = ((1 - am) * acc + am * a0 - af * vd0) / (1 - af)
            return v1, vd1, acc

        def res(q1):
            v1, vd1, _ = kin(q1)
            return self.residual(t + h, q1, v1, vd1)[0]

        pred = (vd0 - am * a0) / (1 - am)
        q1 = q0 + h * v0 + h * h * (0.5 - beta) * a0 + h * h * beta * pred
        r = res(q1)
        scale = None
        J = None
        for it in range(iters):
            if J is None:
                eps = 1e-7
                J = np.array([(res(q1 + eps * e) - res(q1 - eps * e)) / (2 * eps)
                              for e in np.eye(self.k)]).T
                self.matrices += 1
            dq = -np.linalg.solve(J, r)
            step = 1.0
            while True:
                try:
                    r_new = res(q1 + step * dq)
                    if np.linalg.norm(r_new) < np.linalg.norm(r) or step < 1e-3:
                        break
                except Exception:  # noqa
                    pass
                step *= 0.5
                if step < 1e-4:
                    raise RuntimeError(f"line search failed at t={t}")
            dq = step * dq
            q1 = q1 + dq
            if np.linalg.norm(r_new) > 0.3 * np.linalg.norm(r):
                J = None
            r = r_new
            if np.linalg.norm(dq) < tol * max(1e-12, np.linalg.norm(q1 - q0)) + 1e-14:
                break
        else:
            raise RuntimeError(f"no convergence at t={t}: |r|={np.linalg.norm(r)}")
        v1, vd1, acc = kin(q1)
        return q1, v1, acc, vd1, it + 1

    def run(self, steps):
        self.matrices = 0
        q, v, a, vd = self.initial()
        out = [self.stitch.pose(q).position]
        its = 0
        for n in range(steps):
            q, v, a, vd, it = self.step(n * self.dt, q, v, a, vd)
            its += it
            out.append(self.stitch.pose(q).position)
        return np.array(out), its / steps


def compare(traj, ref):
    rest = ref[0]
    U = np.linalg.norm(ref - rest, axis=-1).max()
    d = np.linalg.norm(traj - ref[:len(traj)], axis=-1)
    return d[-1].max() / U, np.sqrt(np.mean(d.max(axis=1) ** 2)) / U, U


SCENES = {
    "frame2.45": ("loop_square_frame", "square_frame_2.45", (0, -2.45, 0)),
    "frame9.8": ("loop_square_frame", "square_frame_9.8", (0, -9.8, 0)),
    "both9.8": ("loop_clamped_both", "clamped_both_9.8", (0, -9.8, 0)),
    "both98": ("loop_clamped_both", "clamped_both_98", (0, -98.0, 0)),
    "lattice": ("loop_lattice", "lattice", (0, -9.8, 0)),
}

if __name__ == "__main__":
    scene = sys.argv[1]
    m = int(sys.argv[2]) if len(sys.argv) > 2 else 8
    cor = (sys.argv[3] != "nocor") if len(sys.argv) > 3 else True
    steps = int(sys.argv[4]) if len(sys.argv) > 4 else 300
    gname, rname, g = SCENES[scene]
    graph = read_graph(f"/work/main/outputs/report/graphs/{gname}.h5")
    ref = h5py.File(f"/work/main/outputs/report/runs/e-{rname}-nonlinear_full.h5")["node/position"][:]
    loads = loads_of(graph, gravity=g)
    t0 = time.time()
    stitch, eig, closing = build(graph, loads, m=m, use_correctors=cor)
    print(f"{scene}: k={stitch.fields.count} closing={closing.size} build {time.time()-t0:.1f}s"
          f" f={np.sqrt(np.abs(eig[:4]))/2/np.pi} .. {np.sqrt(abs(eig[-1]))/2/np.pi:.4g} Hz")
    red = Reduced(graph, loads, DampingConfig(2.0, 0.0), 1 / 30, stitch)
    t0 = time.time()
    traj, its = red.run(steps)
    s, r, U = compare(traj, ref)
    print(f"  settled {s:.3e} rms {r:.3e} (U={U:.4g}) its/step {its:.2f} matrices {red.matrices}"
          f" {time.time()-t0:.1f}s", flush=True)
    np.save(f"/tmp/wt_rx/scratch/traj_{scene}_{m}_{cor}.npy", traj)
