// Signed distance field on a regular voxel grid, trilinear (thesis §4.3.1.3,
// contact of eq 4.8: "a 2 mm voxel distance field, trilinear").
//
// values: nx*ny*nz samples at origin + (i,j,k)*h, index i + nx*(j + ny*k)
// (x fastest). Negative inside the solid. Units: mm.
#pragma once
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>

#include "geometry/closest_point_bvh.h"

namespace geometry {

struct SdfGridView {
  Eigen::Vector3d origin{0, 0, 0};
  double h = 1.0;
  int nx = 0, ny = 0, nz = 0;
  const double *values = nullptr;
  // 1: trilinear (the thesis, default). 3: Catmull-Rom tricubic, which
  // interpolates the same samples but is C1: trilinear's gradient jumps across
  // voxel faces by O(h * curvature), which gives the contact energy kinks.
  int order = 1;

  // p in grid units, clamped into the box; outside2 gets the squared distance
  // (grid units) it was moved by.
  Eigen::Vector3d grid_coordinates(const Eigen::Vector3d &p, double *outside2) const {
    Eigen::Vector3d q = (p - origin) / h;
    const double lim[3] = {double(nx - 1), double(ny - 1), double(nz - 1)};
    for (int a = 0; a < 3; ++a) {
      if (q[a] < 0) { *outside2 += q[a] * q[a]; q[a] = 0; }
      else if (q[a] > lim[a]) { *outside2 += (q[a] - lim[a]) * (q[a] - lim[a]); q[a] = lim[a]; }
    }
    return q;
  }

  bool empty() const { return values == nullptr || nx < 2 || ny < 2 || nz < 2; }

  double at(int i, int j, int k) const { return values[i + (size_t)nx * (j + (size_t)ny * k)]; }

  // Trilinear value and the gradient of the trilinear interpolant (the
  // contact normal of eq 4.8 is its normalised direction). Outside the grid
  // the point is clamped to the box and the distance to the box is added, so
  // the field stays a valid (over-)estimate and never reports contact there.
  double eval(const Eigen::Vector3d &p, Eigen::Vector3d *grad = nullptr) const {
    // A NaN would pass the clamps below and int(NaN) is undefined (reads
    // outside the grid): report NaN instead.
    if (!p.allFinite()) {
      const double nan = std::numeric_limits<double>::quiet_NaN();
      if (grad) grad->setConstant(nan);
      return nan;
    }
    return order == 3 ? eval_cubic(p, grad) : eval_linear(p, grad);
  }

  double eval_linear(const Eigen::Vector3d &p, Eigen::Vector3d *grad = nullptr) const {
    double outside2 = 0.0;
    Eigen::Vector3d q = grid_coordinates(p, &outside2);
    int i = std::min(int(q[0]), nx - 2), j = std::min(int(q[1]), ny - 2), k = std::min(int(q[2]), nz - 2);
    double fx = q[0] - i, fy = q[1] - j, fz = q[2] - k;
    double c000 = at(i, j, k), c100 = at(i + 1, j, k), c010 = at(i, j + 1, k), c110 = at(i + 1, j + 1, k);
    double c001 = at(i, j, k + 1), c101 = at(i + 1, j, k + 1), c011 = at(i, j + 1, k + 1), c111 = at(i + 1, j + 1, k + 1);
    double c00 = c000 + fx * (c100 - c000), c10 = c010 + fx * (c110 - c010);
    double c01 = c001 + fx * (c101 - c001), c11 = c011 + fx * (c111 - c011);
    double c0 = c00 + fy * (c10 - c00), c1 = c01 + fy * (c11 - c01);
    double d = c0 + fz * (c1 - c0);
    if (grad) {
      double dx0 = (c100 - c000) + fy * ((c110 - c010) - (c100 - c000));
      double dx1 = (c101 - c001) + fy * ((c111 - c011) - (c101 - c001));
      double dy0 = c10 - c00, dy1 = c11 - c01;
      (*grad)[0] = (dx0 + fz * (dx1 - dx0)) / h;
      (*grad)[1] = (dy0 + fz * (dy1 - dy0)) / h;
      (*grad)[2] = (c1 - c0) / h;
    }
    if (outside2 > 0) d += std::sqrt(outside2) * h;
    return d;
  }

  // Catmull-Rom weights of the 4 samples around t in [0,1) and their derivatives.
  static void catmull_rom(double t, double w[4], double dw[4]) {
    double t2 = t * t, t3 = t2 * t;
    w[0] = 0.5 * (-t3 + 2 * t2 - t);
    w[1] = 0.5 * (3 * t3 - 5 * t2 + 2);
    w[2] = 0.5 * (-3 * t3 + 4 * t2 + t);
    w[3] = 0.5 * (t3 - t2);
    dw[0] = 0.5 * (-3 * t2 + 4 * t - 1);
    dw[1] = 0.5 * (9 * t2 - 10 * t);
    dw[2] = 0.5 * (-9 * t2 + 8 * t + 1);
    dw[3] = 0.5 * (3 * t2 - 2 * t);
  }

  double eval_cubic(const Eigen::Vector3d &p, Eigen::Vector3d *grad = nullptr) const {
    double outside2 = 0.0;
    Eigen::Vector3d q = grid_coordinates(p, &outside2);
    int i = std::min(int(q[0]), nx - 2), j = std::min(int(q[1]), ny - 2), k = std::min(int(q[2]), nz - 2);
    double wx[4], wy[4], wz[4], dx[4], dy[4], dz[4];
    catmull_rom(q[0] - i, wx, dx);
    catmull_rom(q[1] - j, wy, dy);
    catmull_rom(q[2] - k, wz, dz);
    double d = 0, gx = 0, gy = 0, gz = 0;
    for (int c = 0; c < 4; ++c) {
      int kk = std::clamp(k - 1 + c, 0, nz - 1);
      for (int b = 0; b < 4; ++b) {
        int jj = std::clamp(j - 1 + b, 0, ny - 1);
        double sx = 0, sdx = 0;
        for (int a = 0; a < 4; ++a) {
          double v = at(std::clamp(i - 1 + a, 0, nx - 1), jj, kk);
          sx += wx[a] * v;
          sdx += dx[a] * v;
        }
        d += wz[c] * wy[b] * sx;
        gx += wz[c] * wy[b] * sdx;
        gy += wz[c] * dy[b] * sx;
        gz += dz[c] * wy[b] * sx;
      }
    }
    if (grad) *grad = Eigen::Vector3d(gx, gy, gz) / h;
    if (outside2 > 0) d += std::sqrt(outside2) * h;
    return d;
  }
};

using RowMatX3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

// The signed distance of bvh's mesh at origin + (i,j,k) h, written to out
// (nx*ny*nz values, index i + nx*(j + ny*k): the layout SdfGridView reads).
void sample_signed_distance_grid(const MeshBVH &bvh, const Eigen::Vector3d &origin, double h, int nx, int ny,
                                 int nz, double *out);

// SdfGridView::eval at many points: P (k,3) [mm] -> d (k,) [mm], grad (k,3).
void eval_signed_distance_grid(const SdfGridView &g, const Eigen::Ref<const RowMatX3d> &P, Eigen::VectorXd &d,
                               RowMatX3d &grad);

}  // namespace geometry
