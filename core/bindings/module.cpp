// The native core of fabsim: arrays in, arrays out. It knows nothing of
// files, images, JSON or Qt (ARCHITECTURE.md).
#include "bindings/bindings.h"

NB_MODULE(_core, m) {
  m.doc() = "fabsim native core: surface-mesh physics and geometry kernels";
  bind_threads(m);
  bind_sheet_membrane(m);
  bind_quasistatic(m);
  bind_sheet_self_contact(m);
  bind_mesh_bvh(m);
  bind_sdf_grid(m);
  bind_pattern_map(m);
  bind_mold_depressions(m);
  bind_mold_undercut(m);
  bind_sheet_webs(m);
  bind_film_stokes(m);
  bind_film_particles(m);
  bind_film_pixel_map(m);
  bind_film_viscous(m);
  bind_drop_mesh(m);
  bind_drop_solids(m);
  bind_external_forces(m);
  bind_mean_curvature_flow(m);
  bind_contact_angle(m);
  bind_volume_correction(m);
  bind_tangential_relaxation(m);
  bind_drop_remesh(m);
  bind_drop_intersect(m);
  bind_drop_mesh_check(m);
  bind_drop_fold_repair(m);
  bind_drop_resample(m);
}
