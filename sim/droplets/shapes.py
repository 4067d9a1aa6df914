"""Drop shapes of the scenes (thesis §2.5): sphere and spherical-cap meshes, the cap's
geometry for a volume and contact angle, the least-squares sphere through points and a
drop's contact base radius; shared by the simulation, its scenes and the bench."""
from __future__ import annotations

import math

import numpy as np

from fabsim.sim.errors import InputError


def sphere_mesh(radius: float, edge_length: float, center=(0.0, 0.0, 0.0)):
    """Icosphere of `radius` [mm] whose mean edge is close to `edge_length` [mm]."""
    import trimesh

    # An icosphere of subdivision s has edges ≈ 1.05 r / 2^s (icosahedron edge 1.05 r).
    s = int(np.clip(round(math.log2(max(1.05 * radius / edge_length, 1.0))), 0, 7))
    m = trimesh.creation.icosphere(subdivisions=s, radius=radius)
    return np.asarray(m.vertices) + np.asarray(center, float), np.asarray(m.faces, dtype=np.int32)


def stitch_rings(a: list[int], az_a: np.ndarray, b: list[int], az_b: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles between two closed rings (vertex ids with azimuths in [0, 2π)), walking both
    in azimuth order and always advancing the ring whose next vertex comes first."""
    na, nb = len(a), len(b)
    tris = []
    if na == 1 or nb == 1:
        apex, ring = (a[0], b) if na == 1 else (b[0], a)
        for k in range(len(ring)):
            tris.append((apex, ring[k], ring[(k + 1) % len(ring)]))
        return tris
    ia = ib = 0
    ta = lambda k: az_a[k % na] + 2 * math.pi * (k // na)
    tb = lambda k: az_b[k % nb] + 2 * math.pi * (k // nb)
    while ia < na or ib < nb:
        if ib >= nb or (ia < na and ta(ia + 1) <= tb(ib + 1)):
            tris.append((a[ia % na], a[(ia + 1) % na], b[ib % nb]))
            ia += 1
        else:
            tris.append((a[ia % na], b[(ib + 1) % nb], b[ib % nb]))
            ib += 1
    return tris


def cap_mesh(volume: float, theta_deg: float, edge_length: float):
    """Closed mesh of a sessile spherical cap of `volume` [mm³] with contact angle
    `theta_deg` resting on z = 0: latitude rings on the cap, concentric rings on the
    base, one shared rim ring. Returns V (n,3), F (m,3) outward, and the cap's R, a, h."""
    th = math.radians(theta_deg)
    if not 1.0 <= theta_deg <= 179.0:
        raise InputError(None, f"initial cap angle must be within 1..179° (got {theta_deg})")
    R = (3 * volume / (math.pi * (2 - 3 * math.cos(th) + math.cos(th) ** 3))) ** (1 / 3)
    a, zc = R * math.sin(th), -R * math.cos(th)
    h = edge_length
    K = max(2, math.ceil(R * th / h))
    verts: list[np.ndarray] = []
    rings: list[tuple[list[int], np.ndarray]] = []

    def add_ring(points: np.ndarray, az: np.ndarray):
        ids = list(range(len(verts), len(verts) + len(points)))
        verts.extend(points)
        rings.append((ids, az))

    for k in range(K + 1):  # cap: apex (k = 0) to rim (k = K)
        psi = th * k / K
        r = R * math.sin(psi)
        n = 1 if k == 0 else max(6, round(2 * math.pi * r / h))
        az = (np.arange(n) + 0.5 * (k % 2)) * 2 * math.pi / n
        pts = np.c_[r * np.cos(az), r * np.sin(az), np.full(n, zc + R * math.cos(psi))]
        if k == K:
            pts[:, 2] = 0.0
        add_ring(pts, az)
    J = max(1, math.ceil(a / h))
    rim_parity = K % 2
    for j in range(J - 1, -1, -1):  # base: rings inside the rim, to the centre
        r = a * j / J
        n = 1 if j == 0 else max(6, round(2 * math.pi * r / h))
        az = (np.arange(n) + 0.5 * ((rim_parity + J - j) % 2)) * 2 * math.pi / n
        add_ring(np.c_[r * np.cos(az), r * np.sin(az), np.zeros(n)], az)
    tris = []
    for (ia, aa), (ib, ab) in zip(rings[:-1], rings[1:]):
        tris += stitch_rings(ia, np.mod(aa, 2 * math.pi), ib, np.mod(ab, 2 * math.pi))
    V = np.asarray(verts, float)
    F = np.asarray(tris, dtype=np.int32)
    # Orient every triangle outward: cap faces away from the sphere centre, base faces down.
    c = V[F].mean(axis=1)
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    on_base = np.all(np.abs(V[F][:, :, 2]) < 1e-12, axis=1)
    out = np.where(on_base[:, None], np.array([0.0, 0.0, -1.0]), c - np.array([0.0, 0.0, zc]))
    flip = np.einsum("ij,ij->i", nrm, out) < 0
    F[flip] = F[flip][:, ::-1]
    return V, F, dict(R=R, a=a, h=R * (1 - math.cos(th)))


def spherical_cap(volume: float, theta_deg: float) -> dict:
    """Sphere radius R, base radius a and height h of the cap of `volume` with contact angle θ."""
    th = math.radians(theta_deg)
    shape = 2 - 3 * math.cos(th) + math.cos(th) ** 3
    if shape <= 0:  # θ = 0: complete wetting, an infinitely thin film
        return dict(R=math.inf, a=math.inf, h=0.0)
    R = (3 * volume / (math.pi * shape)) ** (1 / 3)
    return dict(R=R, a=R * math.sin(th), h=R * (1 - math.cos(th)))


def fit_sphere(P: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares sphere through points (algebraic fit): centre, radius."""
    A = np.c_[2 * P, np.ones(len(P))]
    b = (P ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:3]
    return c, float(math.sqrt(max(sol[3] + c @ c, 0.0)))


# ---------------------------------------------------------------- the simulation


def contact_base_radius(sim) -> float:
    """Mean distance of the contact points from their centroid in the solid's plane (xy)."""
    ids, _ = sim.contact_angles()
    Vn = sim.mesh.V
    if not len(ids):
        return 0.0
    return float(np.hypot(Vn[ids, 0] - Vn[ids, 0].mean(), Vn[ids, 1] - Vn[ids, 1].mean()).mean())
