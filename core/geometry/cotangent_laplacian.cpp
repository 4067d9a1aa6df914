// The cotangent Laplacian (geometry/cotangent_laplacian.h).
#include "geometry/cotangent_laplacian.h"

namespace geometry {

using Eigen::Vector3d;

namespace {

// Mixed Voronoi areas (Meyer et al. 2003) from a triangle's corner
// cotangents: the Voronoi part unless a corner is obtuse.
void add_mixed_areas(const int id[3], const double cot[3], const double e2[3], double s, Eigen::VectorXd &areas) {
  int obtuse = -1;
  for (int o = 0; o < 3; ++o)
    if (cot[o] < 0) obtuse = o;
  if (obtuse < 0) {
    for (int o = 0; o < 3; ++o) {
      const double a = e2[o] * cot[o] / 8.0;
      areas[id[(o + 1) % 3]] += a;
      areas[id[(o + 2) % 3]] += a;
    }
  } else {
    const double area = 0.5 * s;
    for (int o = 0; o < 3; ++o) areas[id[o]] += (o == obtuse ? 0.5 : 0.25) * area;
  }
}

}  // namespace

void cotangent_laplacian_values(const RowMatX3d &V, const RowMatX3i &F, const MeshTopology &t, double clamp,
                                std::vector<double> &val, Eigen::VectorXd *areas) {
  val.assign(t.lap_col.size(), 0.0);
  if (areas) areas->setZero(V.rows());
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int id[3] = {F(f, 0), F(f, 1), F(f, 2)};
    const Vector3d p[3] = {V.row(id[0]), V.row(id[1]), V.row(id[2])};
    double cot[3], e2[3], s;
    triangle_cotangents<3>(p, clamp, cot, e2, &s);
    triangle_edge_weights(id, cot, clamp, [&](int o, int i, int j, double h) {
      val[t.slot(f, 2 * o)] -= h;
      val[t.slot(f, 2 * o + 1)] -= h;
      val[t.lap_diag[i]] += h;
      val[t.lap_diag[j]] += h;
    });
    if (areas && s > 0) add_mixed_areas(id, cot, e2, s, *areas);
  }
}

SpMat cotangent_laplacian_matrix(const MeshTopology &t, const std::vector<double> &val) {
  const int n = int(t.lap_diag.size());
  SpMat L(n, n);
  L.resizeNonZeros(Eigen::Index(val.size()));
  std::copy(t.lap_off.begin(), t.lap_off.end(), L.outerIndexPtr());
  std::copy(t.lap_col.begin(), t.lap_col.end(), L.innerIndexPtr());
  std::copy(val.begin(), val.end(), L.valuePtr());
  return L;
}

void laplacian_multiply(const MeshTopology &t, const std::vector<double> &val, const RowMatX3d &X, RowMatX3d &Y) {
  const int n = int(t.lap_diag.size());
  Y.resize(n, 3);
  for (int i = 0; i < n; ++i) {
    double y0 = 0, y1 = 0, y2 = 0;
    for (int q = t.lap_off[i]; q < t.lap_off[i + 1]; ++q) {
      const double v = val[q];
      const int j = t.lap_col[q];
      y0 += v * X(j, 0);
      y1 += v * X(j, 1);
      y2 += v * X(j, 2);
    }
    Y(i, 0) = y0;
    Y(i, 1) = y1;
    Y(i, 2) = y2;
  }
}

SpMat cotangent_laplacian_2d(const double *V2, int n, const int32_t *F, int m, double clamp) {
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(12 * (size_t)m);
  for (int f = 0; f < m; ++f) {
    const int id[3] = {F[3 * f], F[3 * f + 1], F[3 * f + 2]};
    const Eigen::Vector2d p[3] = {Eigen::Vector2d(V2[2 * id[0]], V2[2 * id[0] + 1]),
                                  Eigen::Vector2d(V2[2 * id[1]], V2[2 * id[1] + 1]),
                                  Eigen::Vector2d(V2[2 * id[2]], V2[2 * id[2] + 1])};
    double cot[3], e2[3], s;
    triangle_cotangents<2>(p, clamp, cot, e2, &s);
    triangle_edge_weights(id, cot, clamp, [&](int, int i, int j, double h) {
      trip.emplace_back(i, j, -h);
      trip.emplace_back(j, i, -h);
      trip.emplace_back(i, i, h);
      trip.emplace_back(j, j, h);
    });
  }
  SpMat K(n, n);
  K.setFromTriplets(trip.begin(), trip.end());
  return K;
}

}  // namespace geometry
