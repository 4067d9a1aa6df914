// The Python module fabsim._core is bound here and only here: every file of
// core/bindings registers the functions of one concept of the library through
// one of these functions, and module.cpp calls them all. A binding converts
// arrays, checks their shapes, releases the GIL and calls the library; the
// library (core/geometry, solvers, sheet, film, drops) knows nothing of Python.
#pragma once
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_threads(nb::module_ &m);               // threads.cpp
void bind_sheet_membrane(nb::module_ &m);        // sheet_membrane.cpp      sheet/elastoplastic_membrane.h (eq 4.1-4.7)
void bind_quasistatic(nb::module_ &m);           // sheet_forming_step.cpp  sheet/quasistatic_forming_step.h (§4.3.2)
void bind_sheet_self_contact(nb::module_ &m);    // sheet_self_contact.cpp  sheet/sheet_self_contact.h (§4.7: not in the thesis)
void bind_mesh_bvh(nb::module_ &m);              // geometry_bvh.cpp        geometry/closest_point_bvh.h
void bind_sdf_grid(nb::module_ &m);              // geometry_sdf.cpp        geometry/signed_distance_grid.h (eq 4.8)
void bind_pattern_map(nb::module_ &m);           // sheet_pattern_map.cpp   sheet/pattern_pixel_map.h (§4.3.3)
void bind_mold_depressions(nb::module_ &m);      // sheet_mold_depressions.cpp sheet/mold_depressions.h (§4.4)
void bind_mold_undercut(nb::module_ &m);         // sheet_forming_maps.cpp  sheet/mold_undercut.h (§4.3.2)
void bind_sheet_webs(nb::module_ &m);            // sheet_forming_maps.cpp  sheet/sheet_webs.h (§4.7)
void bind_film_stokes(nb::module_ &m);           // film_stokes.cpp         film/stokes_film.h (§3.3.2, eq 3.2)
void bind_film_particles(nb::module_ &m);        // film_particles.cpp      film/pixel_particles.h (§3.3.6)
void bind_film_pixel_map(nb::module_ &m);        // film_pixel_map.cpp      film/pixel_map.h (§3.3.6 φ)
void bind_film_viscous(nb::module_ &m);          // film_viscous_sheet.cpp  film/viscous_sheet.h (§3.3.3, eq 3.3-3.5)
void bind_drop_mesh(nb::module_ &m);             // drops_mesh.cpp          drops/drop_mesh.h (§2.2)
void bind_drop_solids(nb::module_ &m);           // drops_solids.cpp        drops/solids.h
void bind_external_forces(nb::module_ &m);       // drops_operators.cpp     drops/external_forces.h (§2.3.1, eq 2.1-2.3)
void bind_mean_curvature_flow(nb::module_ &m);   // drops_operators.cpp     drops/mean_curvature_flow.h (§2.3.2, eq 2.4-2.7)
void bind_contact_angle(nb::module_ &m);         // drops_operators.cpp     drops/contact_angle.h (§2.3.3, eq 2.8)
void bind_volume_correction(nb::module_ &m);     // drops_operators.cpp     drops/volume_correction.h (§2.3.4, eq 2.9-2.11)
void bind_tangential_relaxation(nb::module_ &m); // drops_operators.cpp     drops/tangential_relaxation.h
void bind_drop_remesh(nb::module_ &m);           // drops_topology.cpp      drops/remesh.h (§2.4.1, §2.4.2)
void bind_drop_intersect(nb::module_ &m);        // drops_topology.cpp      drops/merge_detection.h (§2.4.3)
void bind_drop_mesh_check(nb::module_ &m);       // drops_topology.cpp      drops/mesh_health.h
void bind_drop_fold_repair(nb::module_ &m);      // drops_topology.cpp      drops/fold_repair.h
void bind_drop_resample(nb::module_ &m);         // drops_topology.cpp      drops/resample.h
