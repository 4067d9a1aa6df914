"""Test molds for the thermoforming tests: closed, watertight meshes built with
manifold3d (CSG), exported to STL with trimesh. Every factory returns the
written path; dimensions in mm, the base on z = 0, z up.

Independent of the loader (fabsim.sim.model_io): the geometry comes from
manifold3d, the checks in the tests from trimesh.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from manifold3d import Manifold


def to_trimesh(m: Manifold) -> trimesh.Trimesh:
    mesh = m.to_mesh()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mesh.tri_verts, dtype=np.int64)
    tm = trimesh.Trimesh(v, f, process=True)
    assert tm.is_watertight and tm.is_volume, "manifold3d should give a closed solid"
    return tm


def hemisphere_solid(radius: float = 25.0, segments: int = 128) -> Manifold:
    """Hemisphere with a flat base on z = 0 (sphere ∩ upper half box)."""
    box = Manifold.cube((4 * radius, 4 * radius, 2 * radius)).translate((-2 * radius, -2 * radius, 0.0))
    return Manifold.sphere(radius, segments) ^ box


def truncated_cone_solid(height: float = 30.0, r_bottom: float = 20.0, r_top: float = 10.0,
                         segments: int = 96) -> Manifold:
    """The thesis' accuracy mold (§4.6): h 3 cm, bottom r 2 cm on the bed, top r 1 cm."""
    return Manifold.cylinder(height, r_bottom, r_top, segments)


def deep_bowl_solid(outer: float = 90.0, height: float = 45.0, r_cavity: float = 15.0,
                    depth: float = 40.0, segments: int = 96) -> Manifold:
    """A block with a vertical-walled cylindrical cavity open at the top: the
    sheet over the cavity must stretch 1 + 2·depth/r ≈ 6.3× in area to line it."""
    block = Manifold.cube((outer, outer, height)).translate((-outer / 2, -outer / 2, 0.0))
    hole = Manifold.cylinder(depth + 1.0, r_cavity, r_cavity, segments).translate((0.0, 0.0, height - depth))
    return block - hole


def dish_solid(radius: float = 30.0, height: float = 20.0, cavities: tuple = ((0.0, 0.0),),
               cavity_radius: float = 12.0, cavity_depth: float = 8.0, segments: int = 96) -> Manifold:
    """A round block with spherical-cap depressions in its top (centres in x, y):
    the sheet seals the rim of each before it reaches the bottom, trapping air
    (thesis Fig 4.8). The block is an elliptic cylinder when several cavities
    sit side by side (radius stretched along x)."""
    a = cavity_radius
    R = (a * a + cavity_depth ** 2) / (2 * cavity_depth)
    xs = [c[0] for c in cavities]
    rx = radius + 0.5 * (max(xs) - min(xs))
    block = Manifold.cylinder(height, radius, radius, segments).scale((rx / radius, 1.0, 1.0))
    for cx, cy in cavities:
        block = block - Manifold.sphere(R, segments).translate((cx, cy, height - cavity_depth + R))
    return block


def hollow_dish_solid(radius: float = 30.0, height: float = 20.0, cavity_radius: float = 12.0,
                      cavity_depth: float = 8.0, hollow_radius: float = 20.0, hollow_height: float = 6.0,
                      segments: int = 96) -> Manifold:
    """dish_solid (one cavity at the centre) hollowed from below, as prints are to
    save material: a cylindrical hollow open to the bed under the cavity, so that
    straight down from the cavity's floor the channel breaks into the hollow."""
    hollow = Manifold.cylinder(hollow_height + 1.0, hollow_radius, hollow_radius, segments).translate((0, 0, -1.0))
    return dish_solid(radius, height, ((0.0, 0.0),), cavity_radius, cavity_depth, segments) - hollow


def table_solid(r_pillar: float = 6.0, height: float = 20.0, r_top: float = 14.0, top: float = 8.0,
                segments: int = 128) -> Manifold:
    """A pillar on the bed under a wider disc (a mushroom, a table with a thick
    top): the disc's underside overhangs the bed by r_top - r_pillar all round."""
    pillar = Manifold.cylinder(height + 1.0, r_pillar, r_pillar, segments)
    disc = Manifold.cylinder(top, r_top, r_top, segments).translate((0.0, 0.0, height))
    return pillar + disc


def sd_table(points: np.ndarray, r_pillar: float = 6.0, height: float = 20.0, r_top: float = 14.0,
             top: float = 8.0) -> np.ndarray:
    """An upper bound of table_solid's signed distance inside it: the min of the two
    cylinders' exact distances, the pillar taken up through the disc (the same solid),
    so that inside the larger depth counts; the true depth is at least as large.
    (k,3) mm -> (k,) mm, negative inside."""
    def cyl(p, r, z0, z1):
        dr = np.hypot(p[:, 0], p[:, 1]) - r
        dz = np.maximum(z0 - p[:, 2], p[:, 2] - z1)
        out = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
        return np.where((dr > 0) | (dz > 0), out, np.maximum(dr, dz))
    return np.minimum(cyl(points, r_pillar, 0.0, height + top), cyl(points, r_top, height, height + top))


def cube_solid(side: float) -> Manifold:
    return Manifold.cube((side, side, side)).translate((-side / 2, -side / 2, 0.0))


def write_stl(m: Manifold | trimesh.Trimesh, path: Path) -> Path:
    tm = m if isinstance(m, trimesh.Trimesh) else to_trimesh(m)
    path = Path(path)
    tm.export(path)
    return path


def hemisphere(path: Path, radius: float = 25.0) -> Path:
    return write_stl(hemisphere_solid(radius), path)


def truncated_cone(path: Path, height: float = 30.0, r_bottom: float = 20.0, r_top: float = 10.0) -> Path:
    return write_stl(truncated_cone_solid(height, r_bottom, r_top), path)


def deep_bowl(path: Path, **kw) -> Path:
    return write_stl(deep_bowl_solid(**kw), path)


def dish(path: Path, **kw) -> Path:
    return write_stl(dish_solid(**kw), path)


def hollow_dish(path: Path, **kw) -> Path:
    return write_stl(hollow_dish_solid(**kw), path)


def cube(path: Path, side: float) -> Path:
    return write_stl(cube_solid(side), path)


def hemisphere_shell_open_base(path: Path, radius: float = 25.0) -> Path:
    """The hemisphere's curved surface only: its one hole is the open base on the bed."""
    tm = to_trimesh(hemisphere_solid(radius))
    base = np.all(np.abs(tm.vertices[tm.faces][:, :, 2]) < 1e-9, axis=1)
    shell = trimesh.Trimesh(tm.vertices, tm.faces[~base], process=True)
    assert not shell.is_watertight
    return write_stl(shell, path)


def hemisphere_with_top_hole(path: Path, radius: float = 25.0, hole_below_top: float = 3.0) -> Path:
    """A closed hemisphere with the faces near its top removed: a hole that is not the base."""
    tm = to_trimesh(hemisphere_solid(radius))
    top = np.all(tm.vertices[tm.faces][:, :, 2] > radius - hole_below_top, axis=1)
    assert top.any()
    holed = trimesh.Trimesh(tm.vertices, tm.faces[~top], process=True)
    assert not holed.is_watertight
    return write_stl(holed, path)


def checker_texture(path: Path, size: int = 256, cells: int = 8) -> Path:
    """A colourful checkerboard PNG (for `projection='top'`)."""
    from PIL import Image

    y, x = np.mgrid[0:size, 0:size]
    c = ((x * cells // size) + (y * cells // size)) % 2
    img = np.zeros((size, size, 3), np.uint8)
    img[..., 0] = np.where(c, 230, 30)
    img[..., 1] = (x * 255 // (size - 1)).astype(np.uint8)
    img[..., 2] = (y * 255 // (size - 1)).astype(np.uint8)
    Image.fromarray(img).save(path)
    return Path(path)


# --------------------------------------------------------------------------- analytic signed distances
# Positive outside, negative inside; exact inside the solid (what a penetration
# check needs: the depth below the surface); outside, only the sign is used. Independent of the pipeline's BVH and SDF grid. (trimesh's own
# signed_distance needs the optional rtree package, which fabsim does not
# depend on.) For an intersection of convex sets the depth of an inside point
# is the smallest depth below any of the sets' boundaries.

def sd_hemisphere(points: np.ndarray, radius: float = 25.0) -> np.ndarray:
    p = np.asarray(points, np.float64)
    return np.maximum(np.linalg.norm(p, axis=1) - radius, -p[:, 2])


def sd_truncated_cone(points: np.ndarray, height: float = 30.0, r_bottom: float = 20.0,
                      r_top: float = 10.0) -> np.ndarray:
    p = np.asarray(points, np.float64)
    rho = np.linalg.norm(p[:, :2], axis=1)
    z = p[:, 2]
    r_at_z = r_bottom - (r_bottom - r_top) * z / height
    cos_a = height / np.hypot(height, r_bottom - r_top)
    side = (rho - r_at_z) * cos_a
    return np.maximum.reduce([side, -z, z - height])


def sd_deep_bowl(points: np.ndarray, outer: float = 90.0, height: float = 45.0, r_cavity: float = 15.0,
                 depth: float = 40.0) -> np.ndarray:
    """Block minus the cavity: inside depth = min(depth below the block's faces,
    distance to the (convex) cavity cylinder)."""
    p = np.asarray(points, np.float64)
    half = outer / 2
    block = np.maximum.reduce([np.abs(p[:, 0]) - half, np.abs(p[:, 1]) - half, -p[:, 2], p[:, 2] - height])
    rho = np.linalg.norm(p[:, :2], axis=1)
    z_floor = height - depth
    d_rho = np.maximum(rho - r_cavity, 0.0)
    d_z = np.maximum(z_floor - p[:, 2], 0.0)
    outside_cavity = np.hypot(d_rho, d_z)
    inside_cavity = np.minimum(r_cavity - rho, p[:, 2] - z_floor)  # > 0 inside the cavity
    to_cavity = np.where((d_rho > 0) | (d_z > 0), outside_cavity, -inside_cavity)
    # solid = block \ cavity = block ∩ complement(cavity)
    return np.maximum(block, -to_cavity)


def sd_with_bed(sd_mold: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The solid the sheet meets is mold ∪ bed (z < 0)."""
    return np.minimum(sd_mold, np.asarray(points)[:, 2])


def facet_tolerance(solid: Manifold, sd_fn, samples: int = 50000) -> float:
    """How far the faceted mesh departs from the analytic surface (mm)."""
    tm = to_trimesh(solid)
    pts, _ = trimesh.sample.sample_surface(tm, samples, seed=0)
    return float(np.abs(sd_fn(pts)).max())


def two_posts_solid(height: float = 30.0, radius: float = 6.0, gap: float = 8.0, segments: int = 48) -> Manifold:
    """Two upright cylinders on the bed, `gap` mm apart along x: the sheet drawn
    down between them folds onto itself in a web."""
    post = Manifold.cylinder(height, radius, radius, segments)
    c = radius + 0.5 * gap
    return post.translate((-c, 0.0, 0.0)) + post.translate((c, 0.0, 0.0))


def blade_solid(length: float = 40.0, width: float = 3.0, height: float = 25.0) -> Manifold:
    """A thin upright wall on the bed: the sheet draped over it folds into a web
    at each of its ends."""
    return Manifold.cube((width, length, height)).translate((-width / 2, -length / 2, 0.0))
