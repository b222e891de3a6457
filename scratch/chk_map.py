import numpy as np, sys
sys.path.insert(0,'tests')
from test_nonlinear_full_common import *
from rodsim.methods.exact.stitch import StitchMap, Fields, rotation_rate_derivative
from rodsim.rotations import log_map, exp_map, left_jacobian
rng = np.random.default_rng(1)
# rotation_rate_derivative vs FD
for scale in (0.1, 2.0):
    w = rng.normal(size=(5,3))*scale; a = rng.normal(size=(5,3))
    h=1e-6
    fd = (np.einsum('nij,nj->ni', left_jacobian(w+h*a), a) - np.einsum('nij,nj->ni', left_jacobian(w-h*a), a))/(2*h)
    print('omega dot', scale, np.abs(fd - rotation_rate_derivative(w,a)).max())
for name, g in [('frame', square_frame(side=0.2, per_side=4)), ('free', square_frame(side=0.2, per_side=4, fixed=()))]:
    n, e = g.node_count, g.edge_count
    k = 5
    f = Fields(rng.normal(size=(n,3,k)), rng.normal(size=(e,3,k))*0.01, rng.normal(size=(n,3,k))*0.01)
    anch = fixed_dof_mask(g)[:, :3].all(axis=1)
    m = StitchMap(g.node_position, g.edge_nodes, anch, f, np.ones(n))
    q = rng.normal(size=k)*0.3; v = rng.normal(size=k)
    P = m.pose(q)
    J = m.jacobian(P)
    h = 1e-6
    Pp, Pm = m.pose(q+h*v), m.pose(q-h*v)
    dx = (Pp.position - Pm.position)/(2*h)
    dphi = log_map(Pp.rotation @ np.swapaxes(Pm.rotation,1,2))/(2*h)
    Jv = np.concatenate([dx,dphi],1)
    print(name, 'J', np.abs(J@v - Jv).max(), 'apply', np.abs(m.apply(P,v)-Jv).max())
    # curvature: FD of apply along v
    c_fd = (m.apply(Pp, v) - m.apply(Pm, v))/(2*h)
    print(name, 'curv', np.abs(m.curvature(P, v) - c_fd).max(), np.abs(c_fd).max())
    r = rng.normal(size=(n,6))
    print(name, 'transpose', np.abs(m.transpose(P, r) - np.einsum('nik,ni->k', J, r)).max())
