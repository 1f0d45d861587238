"""Transfer of nodal coordinates between ANCF meshes of the same beam.

The coordinates of a fine mesh follow from a coarse one by evaluating the coarse
elements' interpolation r = S e (paper eq. 30, Omar-Shabana shape functions) and
its x and y derivatives at the fine nodes on the centre line (eta = 0). The map is
linear, e_fine = T e_coarse, and exact for every configuration the coarse mesh can
represent. The inversion uses it to start Newton on a fine mesh from a coarse
solution (mesh continuation).
"""
from __future__ import annotations

import numpy as np

from .element import shape_functions


def transfer_matrix(coarse, fine) -> np.ndarray:
    """T (n_fine, n_coarse) with e_fine = T e_coarse; both AncfManipulator of one beam."""
    if abs(coarse.length - fine.length) > 1e-12 * coarse.length:
        raise ValueError('meshes of beams of different length')
    Lc = coarse.Le
    x = np.linspace(0.0, fine.length, fine.N + 1)
    elem = np.minimum((x / Lc).astype(int), coarse.N - 1)
    xi = x / Lc - elem
    s, s_x, s_y = shape_functions(xi, np.zeros_like(xi), Lc)       # (N_f + 1, 6) each
    T = np.zeros((fine.n, coarse.n))
    for k in range(fine.N + 1):
        for a in range(6):                       # nodal vector a of the coarse element
            col = 6 * elem[k] + 2 * a
            for row, sh in ((0, s), (2, s_x), (4, s_y)):
                for c in range(2):
                    T[6 * k + row + c, col + c] += sh[k, a]
    return T
