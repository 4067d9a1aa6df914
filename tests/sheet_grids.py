"""Regularly triangulated sheets for the sheet, air-pocket and web tests: a flat
square, a rectangle on the rest sheet, two layers one over the other."""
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


def strip(length: float, width: float, h: float):
    """(rest (n,2), faces (m,3)): a rectangle [0, length] x [0, width] in cells of side h."""
    nx, ny = int(round(length / h)) + 1, int(round(width / h)) + 1
    X, Y = np.meshgrid(np.linspace(0, length, nx), np.linspace(0, width, ny))
    rest = np.c_[X.ravel(), Y.ravel()]
    j, i = np.mgrid[0:ny - 1, 0:nx - 1]
    a = (j * nx + i).ravel()
    f = np.c_[np.c_[a, a + 1, a + nx + 1], np.c_[a, a + nx + 1, a + nx]].reshape(-1, 3)
    return rest, f.astype(np.int32)


def two_layers(gap: float, h: float = 0.25, length=20.0, width=10.0, shift=10.0, z=5.0):
    """Layer A on [0, length] at height z, layer B (far away on the rest sheet)
    on [shift, shift + length] at z + gap: they overlap on length - shift."""
    ra, fa = strip(length, width, h)
    rb = ra + [500.0, 0.0]
    xa = np.c_[ra, np.full(len(ra), z)]
    xb = np.c_[ra[:, 0] + shift, ra[:, 1], np.full(len(ra), z + gap)]
    return np.r_[xa, xb], np.r_[ra, rb], np.r_[fa, fa + len(ra)], len(fa)
