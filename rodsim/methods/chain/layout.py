"""What the chain's compiled steps share with Python: the order of the settings vector
and the scratch arrays (``newton.chain_steps``). Kept out of the kernel modules so that a
run stepping with the ahead-of-time module (``rodsim.methods.ahead``) imports none of them.
"""

from __future__ import annotations

import numpy as np

SETTINGS = ("alpha_m", "alpha_f", "beta", "gamma", "mass_damping", "stiffness_damping",
            "tolerance", "refresh", "max_turn")


def workspace(node_count: int, edge_count: int, mode_count: int) -> tuple:
    """The scratch arrays of ``chain_steps`` (float64; ``newton._views`` names their rows): 12
    (M,) vectors, 7 (N, 3) node arrays, 4 (E, 3, 3) frames, 5 (E, 3) edge vectors, the
    (E, 5) rotation coefficients and 3 (E, 2, 3) section-axis arrays."""
    return (np.empty((12, mode_count)), np.empty((7, node_count, 3)),
            np.empty((4, edge_count, 3, 3)), np.empty((5, edge_count, 3)),
            np.empty((edge_count, 5)), np.empty((3, edge_count, 2, 3)))
