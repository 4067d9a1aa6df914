// The undercut map (mold_undercut.h).
#include "sheet/mold_undercut.h"

#include <limits>

namespace sheet {

using Eigen::Vector3d;

namespace {

constexpr int kSamples = 4;
// barycentric sample points: the centroid and the three points halfway
// between it and each corner's side, a quarter of the face each
const double kBary[kSamples][3] = {{1.0 / 3, 1.0 / 3, 1.0 / 3},
                                   {2.0 / 3, 1.0 / 6, 1.0 / 6},
                                   {1.0 / 6, 2.0 / 3, 1.0 / 6},
                                   {1.0 / 6, 1.0 / 6, 2.0 / 3}};
// a unit normal with z below this faces down (an exactly vertical wall, z = 0
// up to rounding, does not: a sheet coming down slides along it)
constexpr double kFacingDownZ = -1e-6;

}  // namespace

void mold_undercut(const geometry::MeshBVH &bvh, double bed_z, double tol, Eigen::VectorXd &undercut,
                   Eigen::VectorXd &above_bed) {
  const auto &V = bvh.V();
  const auto &F = bvh.F();
  const int m = bvh.n_faces();
  undercut.setZero(m);
  above_bed.setZero(m);
  const Vector3d up(0.0, 0.0, 1.0);
  constexpr double kInf = std::numeric_limits<double>::infinity();
#pragma omp parallel for schedule(dynamic, 64)
  for (int f = 0; f < m; ++f) {
    const Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    Vector3d n = (b - a).cross(c - a);
    const double len = n.norm();
    if (!(len > 0)) continue;  // degenerate: no area to count
    n /= len;
    const bool facing_down = n.z() < kFacingDownZ;
    int above = 0, shadowed = 0;
    for (const auto &w : kBary) {
      const Vector3d s = w[0] * a + w[1] * b + w[2] * c;
      if (!(s.z() > bed_z + tol)) continue;
      ++above;
      if (facing_down) {
        ++shadowed;
        continue;
      }
      int hit;
      // off the surface along the normal so the face's own neighbours at a
      // crease do not shadow the sample
      bvh.first_ray_hit(s + tol * n, up, tol, kInf, hit, f);
      if (hit >= 0) ++shadowed;
    }
    undercut[f] = double(shadowed) / kSamples;
    above_bed[f] = double(above) / kSamples;
  }
}

}  // namespace sheet
