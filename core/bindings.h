// Each concept file of the core registers its own Python bindings through one
// of these functions; module.cpp calls them all. Keep one function per file.
#pragma once
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_threads(nb::module_ &m);        // threads.cpp
void bind_sheet_membrane(nb::module_ &m); // sheet_membrane.cpp   (eq 4.1-4.7)
void bind_quasistatic(nb::module_ &m);    // quasistatic_newton.cpp (§4.3.2)
void bind_mesh_bvh(nb::module_ &m);       // mesh_bvh.cpp (closest point, signed distance)
void bind_sdf_grid(nb::module_ &m);       // sdf_grid.cpp (voxel SDF, trilinear, eq 4.8)
void bind_pattern_map(nb::module_ &m);    // pattern_map.cpp (§4.3.3 per-pixel map)
void bind_mold_depressions(nb::module_ &m); // mold_depressions.cpp (§4.4: can a mold trap air)
void bind_film_stokes(nb::module_ &m);     // film_stokes.cpp (§3.3.2 Stokes film, eq 3.2)
void bind_film_particles(nb::module_ &m);  // film_particles.cpp (§3.3.6 pixel particles)
void bind_film_pixel_map(nb::module_ &m);  // film_pixel_map.cpp (§3.3.6 lattice -> pixel map φ)
void bind_film_viscous(nb::module_ &m);    // film_viscous.cpp (§3.3.3 viscous sheet, eq 3.3-3.5)
void bind_drop_mesh(nb::module_ &m);          // drop_mesh.cpp (§2.2 drop mesh, shared geometry)
void bind_drop_solids(nb::module_ &m);        // drop_solids.cpp (planes, boxes, mesh solids)
void bind_external_forces(nb::module_ &m);    // external_forces.cpp (§2.3.1, eq 2.1-2.3)
void bind_mean_curvature_flow(nb::module_ &m); // mean_curvature_flow.cpp (§2.3.2, eq 2.4-2.7)
void bind_contact_angle(nb::module_ &m);      // contact_angle.cpp (§2.3.3, eq 2.8)
void bind_volume_correction(nb::module_ &m);  // volume_correction.cpp (§2.3.4, eq 2.9-2.11)
void bind_tangential_relaxation(nb::module_ &m); // tangential_relaxation.cpp (stand-in for §2.4.1)
void bind_drop_remesh(nb::module_ &m);        // drop_remesh.cpp (§2.4.1 remeshing, §2.4.2 pinch-off)
void bind_drop_intersect(nb::module_ &m);     // drop_intersect.cpp (§2.4.3 merge detection)
void bind_drop_mesh_check(nb::module_ &m);    // drop_mesh_check.cpp (manifold/inversion check)
void bind_drop_fold_repair(nb::module_ &m);   // drop_fold_repair.cpp (local η where the mesh folded)
void bind_drop_resample(nb::module_ &m);      // drop_resample.cpp (winding number + marching tetrahedra)
