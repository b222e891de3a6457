import numpy as np, sys
sys.path.insert(0,'scratch')
from exp_static import *
sq = square_frame(side=0.2, per_side=16)
loads = loads_of(sq, gravity=(0, -2.45, 0))
prob = Problem(sq, loads, [])
phi, _ = fem_basis(sq, loads, 8)
W, S = node_to_rs(sq, phi)
W, S = orthonormalize(W, S, float(np.mean(prob.model.props.rest_length)))
st = Stitch(sq, W, S)
rng = np.random.default_rng(0)
q = rng.normal(size=W.shape[-1]) * 0.05
e, g = prob.energy_grad(st, q, 1.0)
for h in (1e-4, 1e-5, 1e-6):
    fd = np.array([(prob.energy_grad(st, q + h*np.eye(len(q))[k], 1.0)[0] - prob.energy_grad(st, q - h*np.eye(len(q))[k], 1.0)[0])/(2*h) for k in range(len(q))])
    print(h, np.abs(fd-g).max(), np.abs(g).max())
print(np.linalg.norm(W.reshape(-1,9),axis=0), np.linalg.norm(S.reshape(-1,9),axis=0))
print('---')
for scale_q in (1e-3, 1e-2):
    q = rng.normal(size=W.shape[-1]) * scale_q
    for lam in (0.0, 1.0):
        e, g = prob.energy_grad(st, q, lam)
        h=1e-6*scale_q
        fd = np.array([(prob.energy_grad(st, q + h*np.eye(len(q))[k], lam)[0] - prob.energy_grad(st, q - h*np.eye(len(q))[k], lam)[0])/(2*h) for k in range(len(q))])
        print(scale_q, lam, np.abs(fd-g).max(), np.abs(g).max())
# check x FD vs position part only: energy = sum(a . x) linear
x0,R0,aux = st.config(q)
a = rng.normal(size=x0.shape)
r = np.zeros((sq.node_count,6)); r[:,:3]=a
g = st.vjp(q, aux, r)
fd = np.array([(np.sum(a*st.config(q+h*np.eye(len(q))[k])[0]) - np.sum(a*st.config(q-h*np.eye(len(q))[k])[0]))/(2*h) for k in range(len(q))])
print('pos', np.abs(fd-g).max(), np.abs(g).max())
