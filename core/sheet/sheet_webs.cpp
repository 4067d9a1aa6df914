// The web map (sheet_webs.h).
#include "sheet/sheet_webs.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace sheet {

using Eigen::Vector3d;
using geometry::MeshBVH;

void sheet_web_gaps(const MeshBVH &formed, const Eigen::Ref<const MeshBVH::RowMatX3d> &rest, double radius,
                    double rest_separation, Eigen::VectorXd &gap, Eigen::VectorXi &partner) {
  const auto &X = formed.V();
  const auto &F = formed.F();
  const int m = formed.n_faces();
  if (rest.rows() != X.rows()) throw std::invalid_argument("sheet_web_gaps: rest must have one row per vertex");
  constexpr double kInf = std::numeric_limits<double>::infinity();
  gap.setConstant(m, kInf);
  partner.setConstant(m, -1);
  const double sep2 = rest_separation * rest_separation;
#pragma omp parallel
  {
    std::vector<MeshBVH::Hit> near;
#pragma omp for schedule(dynamic, 128)
    for (int i = 0; i < m; ++i) {
      const int a = F(i, 0), b = F(i, 1), c = F(i, 2);
      const Vector3d ci = (X.row(a) + X.row(b) + X.row(c)).transpose() / 3.0;
      const Vector3d ri = (rest.row(a) + rest.row(b) + rest.row(c)).transpose() / 3.0;
      near.clear();
      formed.faces_within(ci, radius, near);
      double best = kInf;
      int best_face = -1;
      for (const MeshBVH::Hit &h : near) {
        const int j = h.face;
        bool shares = false;
        for (int k = 0; k < 3; ++k) shares |= F(j, k) == a || F(j, k) == b || F(j, k) == c;
        if (shares) continue;
        const Vector3d rq = h.bary[0] * rest.row(F(j, 0)).transpose() + h.bary[1] * rest.row(F(j, 1)).transpose() +
                            h.bary[2] * rest.row(F(j, 2)).transpose();
        if ((rq - ri).squaredNorm() <= sep2) continue;
        // ties to the smaller face: the answer does not depend on the traversal
        if (h.sqr_dist < best || (h.sqr_dist == best && j < best_face)) {
          best = h.sqr_dist;
          best_face = j;
        }
      }
      if (best_face >= 0) {
        gap[i] = std::sqrt(best);
        partner[i] = best_face;
      }
    }
  }
}

}  // namespace sheet
