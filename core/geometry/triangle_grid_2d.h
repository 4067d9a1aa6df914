// Point location in a 2D triangle mesh (the film mesh Ω of thesis §3.3.6):
// a uniform grid over the mesh's bounding box, each cell listing the
// triangles whose bounding box overlaps it. Built once per mesh (Ω is
// re-triangulated every step), queried by many points; queries are const and
// thread-safe.
//
// Inputs: V2 (n,2) [mm] vertex positions, F (m,3) vertex indices (both kept
// by pointer: they must outlive the grid). locate(x, y) -> the triangle
// containing (x, y) (-1: none) and its barycentric coordinates; a point on a
// shared edge goes to the triangle of smaller index.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace geometry {

// A point on a shared edge has a barycentric coordinate of ~1e-16 of either
// sign; accepting down to -kBaryTol lets one of the two triangles claim it.
constexpr double kBaryTol = 1e-10;

class TriangleGrid {
public:
  TriangleGrid(const double *V2, int n, const int32_t *F, int m) : V2_(V2), F_(F) {
    for (int64_t i = 0; i < 3 * (int64_t)m; ++i)
      if (F[i] < 0 || F[i] >= n)
        throw std::invalid_argument("film particles: face " + std::to_string(i / 3) +
                                    " has a vertex index out of range");
    if (m == 0) return;
    lo_[0] = lo_[1] = std::numeric_limits<double>::infinity();
    double hi[2] = {-lo_[0], -lo_[1]};
    std::vector<double> areas(m);
    for (int f = 0; f < m; ++f) {
      const double *a = V2 + 2 * F[3 * f], *b = V2 + 2 * F[3 * f + 1], *c = V2 + 2 * F[3 * f + 2];
      areas[f] = 0.5 * std::abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]));
      for (const double *p : {a, b, c})
        for (int k = 0; k < 2; ++k) {
          lo_[k] = std::min(lo_[k], p[k]);
          hi[k] = std::max(hi[k], p[k]);
        }
    }
    // Cells the size of the small triangles: the film mesh is graded from
    // 1 mm edges at the contact line (where the particles that matter are) to
    // 1 cm² far away, and a cell sized by the mean triangle held dozens of
    // the small ones. Twice the 20th-percentile area; big triangles just span
    // many cells. Capped so a degenerate input cannot ask for an enormous grid.
    const double w = std::max(hi[0] - lo_[0], 1e-9), h = std::max(hi[1] - lo_[1], 1e-9);
    std::nth_element(areas.begin(), areas.begin() + m / 5, areas.end());
    double cell = std::sqrt(std::max(2.0 * areas[m / 5], 1e-18));
    cell = std::max({cell, w / 2048.0, h / 2048.0, std::sqrt(w * h / 4e6)});
    inv_cell_ = 1.0 / cell;
    nx_ = std::max(1, (int)std::ceil(w * inv_cell_));
    ny_ = std::max(1, (int)std::ceil(h * inv_cell_));
    std::vector<int> c0(m), c1(m), r0(m), r1(m);
    start_.assign((size_t)nx_ * ny_ + 1, 0);
    for (int f = 0; f < m; ++f) {
      double bl[2] = {lo_[0] + w + 1, lo_[1] + h + 1}, bh[2] = {lo_[0] - 1, lo_[1] - 1};
      for (int k = 0; k < 3; ++k) {
        const double *p = V2 + 2 * F[3 * f + k];
        for (int a = 0; a < 2; ++a) {
          bl[a] = std::min(bl[a], p[a]);
          bh[a] = std::max(bh[a], p[a]);
        }
      }
      c0[f] = cell_x(bl[0]); c1[f] = cell_x(bh[0]);
      r0[f] = cell_y(bl[1]); r1[f] = cell_y(bh[1]);
      for (int r = r0[f]; r <= r1[f]; ++r)
        for (int c = c0[f]; c <= c1[f]; ++c) ++start_[(size_t)r * nx_ + c + 1];
    }
    for (size_t i = 0; i + 1 < start_.size(); ++i) start_[i + 1] += start_[i];
    tris_.resize(start_.back());
    std::vector<int64_t> fill(start_.begin(), start_.end() - 1);
    for (int f = 0; f < m; ++f)  // increasing f: deterministic first claimant
      for (int r = r0[f]; r <= r1[f]; ++r)
        for (int c = c0[f]; c <= c1[f]; ++c) tris_[fill[(size_t)r * nx_ + c]++] = f;
  }

  // Triangle containing (x, y) and its barycentric coordinates, or -1.
  int locate(double x, double y, double bary[3]) const {
    if (tris_.empty()) return -1;
    const double fx = (x - lo_[0]) * inv_cell_, fy = (y - lo_[1]) * inv_cell_;
    if (!(fx >= 0 && fy >= 0 && fx <= nx_ && fy <= ny_)) return -1;
    const int c = std::min((int)fx, nx_ - 1), r = std::min((int)fy, ny_ - 1);
    const size_t cell = (size_t)r * nx_ + c;
    for (int64_t s = start_[cell]; s < start_[cell + 1]; ++s) {
      const int f = tris_[s];
      const double *p[3] = {V2_ + 2 * F_[3 * f], V2_ + 2 * F_[3 * f + 1], V2_ + 2 * F_[3 * f + 2]};
      double e[3];
      for (int k = 0; k < 3; ++k) {  // edge function of the edge opposite corner k
        const double *u = p[(k + 1) % 3], *v = p[(k + 2) % 3];
        e[k] = (v[0] - u[0]) * (y - u[1]) - (v[1] - u[1]) * (x - u[0]);
      }
      const double sum = e[0] + e[1] + e[2];
      if (sum == 0.0) continue;
      const double l0 = e[0] / sum, l1 = e[1] / sum, l2 = e[2] / sum;
      if (l0 >= -kBaryTol && l1 >= -kBaryTol && l2 >= -kBaryTol) {
        bary[0] = l0; bary[1] = l1; bary[2] = l2;
        return f;
      }
    }
    return -1;
  }

  const int32_t *faces() const { return F_; }

private:
  int cell_x(double x) const { return std::clamp((int)std::floor((x - lo_[0]) * inv_cell_), 0, nx_ - 1); }
  int cell_y(double y) const { return std::clamp((int)std::floor((y - lo_[1]) * inv_cell_), 0, ny_ - 1); }

  const double *V2_;
  const int32_t *F_;
  double lo_[2] = {0, 0};
  double inv_cell_ = 1.0;
  int nx_ = 1, ny_ = 1;
  std::vector<int64_t> start_;
  std::vector<int> tris_;
};

}  // namespace geometry
