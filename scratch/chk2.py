import numpy as np, sys
sys.path.insert(0,'scratch')
from exp_static import *
sq = square_frame(side=0.2, per_side=16)
loads = loads_of(sq, gravity=(0, -2.45, 0))
phi, _ = fem_basis(sq, loads, 8)
W, S = node_to_rs(sq, phi)
rng = np.random.default_rng(0)
for name, (WW, SS) in {'S only': (0*W, S), 'W only': (W, 0*S)}.items():
    st = Stitch(sq, WW, SS)
    q = rng.normal(size=W.shape[-1]) * 0.01
    x0,R0,aux = st.config(q)
    a = rng.normal(size=x0.shape)
    r = np.zeros((sq.node_count,6)); r[:,:3]=a
    g = st.vjp(q, aux, r)
    h=1e-7
    fd = np.array([(np.sum(a*st.config(q+h*np.eye(len(q))[k])[0]) - np.sum(a*st.config(q-h*np.eye(len(q))[k])[0]))/(2*h) for k in range(len(q))])
    print(name, np.abs(fd-g).max(), np.abs(g).max())
