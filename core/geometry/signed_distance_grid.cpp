// Voxel signed distance field of a mold (thesis §4.3.1.3, eq 4.8): sampled
// once from the exact mesh distance, then evaluated trilinearly per contact
// query (SdfGridView, signed_distance_grid.h), which is much cheaper than a
// BVH query per vertex per Newton iteration.
#include "geometry/signed_distance_grid.h"

#include <cstdint>

namespace geometry {

void sample_signed_distance_grid(const MeshBVH &bvh, const Eigen::Vector3d &origin, double h, int nx, int ny,
                                 int nz, double *out) {
  const int64_t n = (int64_t)nx * ny * nz;
#pragma omp parallel
  {
    // Neighbouring samples share their closest face more often than not: the
    // previous answer seeds the search bound (it never changes the result).
    MeshBVH::Hit hit;
#pragma omp for schedule(dynamic, 64)
    for (int64_t idx = 0; idx < n; ++idx) {
      const int64_t i = idx % nx, j = (idx / nx) % ny, k = idx / ((int64_t)nx * ny);
      out[idx] = bvh.signed_distance(origin + h * Eigen::Vector3d(double(i), double(j), double(k)),
                                     &hit, hit.face);
    }
  }
}

void eval_signed_distance_grid(const SdfGridView &g, const Eigen::Ref<const RowMatX3d> &P, Eigen::VectorXd &d,
                               RowMatX3d &grad) {
  const Eigen::Index k = P.rows();
  d.resize(k);
  grad.resize(k, 3);
#pragma omp parallel for schedule(static)
  for (Eigen::Index i = 0; i < k; ++i) {
    Eigen::Vector3d gr;
    d[i] = g.eval(P.row(i).transpose(), &gr);
    grad.row(i) = gr;
  }
}

}  // namespace geometry
