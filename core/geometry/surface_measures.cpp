// Normals and mixed Voronoi areas (geometry/surface_measures.h).
#include "geometry/surface_measures.h"

#include <Eigen/Geometry>

namespace geometry {

using Eigen::Vector3d;

RowMatX3d face_normals_x2(const RowMatX3d &V, const RowMatX3i &F) {
  RowMatX3d N(F.rows(), 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    N.row(f) = (b - a).cross(c - a);
  }
  return N;
}

RowMatX3d vertex_normals(const RowMatX3d &V, const RowMatX3i &F) {
  const RowMatX3d FN = face_normals_x2(V, F);
  RowMatX3d N = RowMatX3d::Zero(V.rows(), 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) N.row(F(f, k)) += FN.row(f);
  for (Eigen::Index i = 0; i < N.rows(); ++i) {
    double l = N.row(i).norm();
    if (l > 0) N.row(i) /= l;
  }
  return N;
}

Eigen::VectorXd mixed_areas(const RowMatX3d &V, const RowMatX3i &F) {
  Eigen::VectorXd A = Eigen::VectorXd::Zero(V.rows());
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int i[3] = {F(f, 0), F(f, 1), F(f, 2)};
    Vector3d p[3] = {V.row(i[0]), V.row(i[1]), V.row(i[2])};
    const double area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).norm();
    if (!(area > 0)) continue;
    // Angle at corner k is obtuse iff the dot product of its two edges is negative.
    int obtuse = -1;
    for (int k = 0; k < 3; ++k)
      if ((p[(k + 1) % 3] - p[k]).dot(p[(k + 2) % 3] - p[k]) < 0) obtuse = k;
    if (obtuse < 0) {
      // Voronoi region: corner k gets (|e_kj|² cot(angle opposite e_kj)) / 8 over its two edges.
      for (int k = 0; k < 3; ++k) {
        const int j = (k + 1) % 3, o = (k + 2) % 3;  // edge k-j, opposite corner o
        Vector3d u = p[k] - p[o], w = p[j] - p[o];
        const double cot = u.dot(w) / u.cross(w).norm();
        const double e2 = (p[j] - p[k]).squaredNorm();
        A[i[k]] += e2 * cot / 8.0;
        A[i[j]] += e2 * cot / 8.0;
      }
    } else {
      for (int k = 0; k < 3; ++k) A[i[k]] += (k == obtuse ? 0.5 : 0.25) * area;
    }
  }
  return A;
}

}  // namespace geometry
