"""A flat, regularly triangulated square sheet for the sheet and air-pocket tests."""
from __future__ import annotations

import numpy as np


def flat_grid(n: int, size: float):
    """(x (n*n,3) in z = 0, faces (2(n-1)^2,3) int32, rim (n*n,) bool): a square of side
    `size` mm centred at the origin, each cell split along the same diagonal."""
    t = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(t, t)
    x = np.c_[X.ravel(), Y.ravel(), np.zeros(n * n)]
    j, i = np.mgrid[0:n - 1, 0:n - 1]
    a = (j * n + i).ravel()
    b, c, d = a + 1, a + n + 1, a + n
    faces = np.c_[np.c_[a, b, c], np.c_[a, c, d]].reshape(-1, 3).astype(np.int32)
    rim = np.zeros(n * n, bool)
    rim[:n] = rim[-n:] = rim[::n] = rim[n - 1::n] = True
    return x, faces, rim
