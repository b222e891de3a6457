import numpy as np, sys
sys.path.insert(0,'scratch')
from exp_static import *
sq = square_frame(side=0.2, per_side=16)
g=float(sys.argv[1]) if len(sys.argv)>1 else 2.45
loads = loads_of(sq, gravity=(0, -g, 0))
prob = Problem(sq, loads, [])
path = reference(sq, loads)
xf, Rf = path[-1][1], path[-1][2]
U = np.linalg.norm(xf - sq.node_position, axis=1).max()
phi, (K, M, free, Kf, Mf) = fem_basis(sq, loads, 8)
ws, es = snapshot_rs(sq, xf, Rf)
print('max |w*|', np.abs(ws).max(), 'max |eps*|', np.abs(es).max())
scale = float(np.mean(prob.model.props.rest_length))
def test(cols, label):
    W, S = node_to_rs(sq, cols)
    W, S = orthonormalize(W, S, scale)
    st = Stitch(sq, W, S)
    A = np.concatenate([W.reshape(-1, W.shape[-1]) * scale, S.reshape(-1, S.shape[-1])])
    b = np.concatenate([ws.ravel() * scale, es.ravel()])
    q, *_ = np.linalg.lstsq(A, b, rcond=None)
    x, R, _ = st.config(q)
    wp = W @ q
    fac = prob.model.loads.full()
    e = prob.model.strain_energy(x, R) + prob.model.gravity_energy(x, R, fac)
    ef = prob.model.strain_energy(xf, Rf) + prob.model.gravity_energy(xf, Rf, fac)
    # rotation-only fit, strain from fit
    Aw = W.reshape(-1, W.shape[-1])
    qw, *_ = np.linalg.lstsq(Aw, ws.ravel(), rcond=None)
    print(f'{label}: k={W.shape[-1]} w err {np.abs(wp-ws).max():.3e} (w-only fit {np.abs(Aw@qw-ws.ravel()).max():.3e}), eps err {np.abs(S@q-es).max():.3e}, pos err/U {np.linalg.norm(x-xf,axis=1).max()/U:.3e}, E {e:.5e} vs {ef:.5e}, strain {prob.model.strain_energy(x,R):.3e} vs {prob.model.strain_energy(xf,Rf):.3e}')
test(phi, 'base')
for m in (16, 32, 64):
    p2, _ = fem_basis(sq, loads, m)
    test(p2, f'modes{m}+1')
W, S = node_to_rs(sq, phi)
Aw = W.reshape(-1, W.shape[-1])
qw, *_ = np.linalg.lstsq(Aw, ws.ravel(), rcond=None)
fit = (Aw@qw).reshape(-1,3)
np.set_printoptions(precision=3, suppress=True, linewidth=200)
print(np.c_[np.arange(64), ws, fit][::2])
