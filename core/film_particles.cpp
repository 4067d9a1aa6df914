// Pixel particles of the texture tracking (thesis §3.3.6, Algorithm 1 steps
// 8-9): one particle per printer pixel of the film, moved each time step with
// the film velocity interpolated (P1) from the vertices of the triangle that
// contains it. A particle no triangle of the current film mesh Ω contains has
// reached the contact line Γs during the step: the caller finds where it
// landed on the object (it knows the object; this file knows only 2D meshes).
//
// Point location: a uniform grid over the mesh's bounding box, each cell
// listing the triangles whose bounding box overlaps it (rebuilt every step,
// because Ω is re-triangulated every step). Particles come in pixel order, so
// neighbouring threads' queries hit the same cells.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "bindings.h"
#include "ndarray_args.h"

namespace {

// A point on a shared edge has a barycentric coordinate of ~1e-16 of either
// sign; accepting down to -kBaryTol lets one of the two triangles claim it.
constexpr double kBaryTol = 1e-10;

template <class T>
nb::capsule owner_of(T *p) {
  return nb::capsule(p, [](void *q) noexcept { delete[] static_cast<T *>(q); });
}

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

}  // namespace

void bind_film_particles(nb::module_ &m) {
  using fabsim_args::array_arg;
  using MutVec2 = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
  using MutStatus = nb::ndarray<uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

  m.def(
      "locate_points_2d",
      [](nb::handle V2_, nb::handle F_, nb::handle P_) {
        const auto V2 = array_arg<double>(V2_, "V2", {-1, 2});
        const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
        const auto P = array_arg<double>(P_, "P", {-1, 2});
        const int64_t k = (int64_t)P.shape(0);
        int32_t *tri = new int32_t[(size_t)std::max<int64_t>(k, 1)];
        double *bary = new double[(size_t)std::max<int64_t>(3 * k, 1)];
        {
          const TriangleGrid grid(V2.data(), (int)V2.shape(0), F.data(), (int)F.shape(0));
          nb::gil_scoped_release release;
          const double *p = P.data();
#pragma omp parallel for schedule(static)
          for (int64_t i = 0; i < k; ++i) {
            tri[i] = grid.locate(p[2 * i], p[2 * i + 1], bary + 3 * i);
            if (tri[i] < 0) bary[3 * i] = bary[3 * i + 1] = bary[3 * i + 2] = 0.0;
          }
        }
        return std::make_tuple(nb::ndarray<nb::numpy, int32_t, nb::ndim<1>>(tri, {(size_t)k}, owner_of(tri)),
                               nb::ndarray<nb::numpy, double, nb::ndim<2>>(bary, {(size_t)k, 3}, owner_of(bary)));
      },
      nb::arg("V2"), nb::arg("F"), nb::arg("P"),
      "Triangle and barycentrics of points in a 2D mesh.\n"
      "V2 (n,2) float64 [mm], F (m,3) int32, P (k,2) [mm]. Returns (tri (k,) int32,\n"
      "-1 outside the mesh; bary (k,3), 0 where tri is -1).");

  m.def(
      "advect_film_particles",
      [](nb::handle V2_, nb::handle F_, nb::handle U_, MutVec2 P, MutVec2 P_prev, MutStatus status, double dt) {
        const auto V2 = array_arg<double>(V2_, "V2", {-1, 2});
        const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
        const auto U = array_arg<double>(U_, "U", {-1, 2});
        const int n = (int)V2.shape(0);
        if ((int)U.shape(0) != n) throw std::invalid_argument("advect_film_particles: U must be (n,2) like V2");
        const int64_t k = (int64_t)P.shape(0);
        if (P.shape(1) != 2 || P_prev.shape(0) != (size_t)k || P_prev.shape(1) != 2 || status.shape(0) != (size_t)k)
          throw std::invalid_argument("advect_film_particles: P, P_prev (k,2) and status (k,) must match");
        if (!(dt >= 0) || !std::isfinite(dt)) throw std::invalid_argument("advect_film_particles: dt must be >= 0");
        std::vector<int64_t> left;
        {
          const TriangleGrid grid(V2.data(), n, F.data(), (int)F.shape(0));
          nb::gil_scoped_release release;
          double *p = P.data(), *pp = P_prev.data();
          uint8_t *st = status.data();
          const double *u = U.data();
          const int32_t *Fp = F.data();
#pragma omp parallel
          {
            std::vector<int64_t> mine;
#pragma omp for schedule(static) nowait
            for (int64_t i = 0; i < k; ++i) {
              if (st[i] != 0) continue;
              double b[3];
              const int f = grid.locate(p[2 * i], p[2 * i + 1], b);
              if (f < 0) {  // left Ω since the last step: reached Γs
                st[i] = 2;
                mine.push_back(i);
                continue;
              }
              const int32_t *c = Fp + 3 * f;
              const double vx = b[0] * u[2 * c[0]] + b[1] * u[2 * c[1]] + b[2] * u[2 * c[2]];
              const double vy = b[0] * u[2 * c[0] + 1] + b[1] * u[2 * c[1] + 1] + b[2] * u[2 * c[2] + 1];
              pp[2 * i] = p[2 * i];
              pp[2 * i + 1] = p[2 * i + 1];
              p[2 * i] += dt * vx;  // explicit Euler over the step (Algorithm 1, step 9)
              p[2 * i + 1] += dt * vy;
            }
#pragma omp critical
            left.insert(left.end(), mine.begin(), mine.end());
          }
        }
        std::sort(left.begin(), left.end());
        int64_t *out = new int64_t[std::max<size_t>(left.size(), 1)];
        std::copy(left.begin(), left.end(), out);
        return nb::ndarray<nb::numpy, int64_t, nb::ndim<1>>(out, {left.size()}, owner_of(out));
      },
      nb::arg("V2"), nb::arg("F"), nb::arg("U"), nb::arg("P").noconvert(), nb::arg("P_prev").noconvert(),
      nb::arg("status").noconvert(), nb::arg("dt"),
      "One step of the pixel particles (§3.3.6), in place.\n"
      "V2 (n,2) [mm], F (m,3) int32: the film mesh of this step; U (n,2) [mm/s] its\n"
      "velocity; P, P_prev (k,2) float64 C-contiguous [mm]; status (k,) uint8: 0\n"
      "floating, anything else is skipped; dt [s].\n"
      "Each floating particle inside the mesh: P_prev = P, P += dt * u(P). Each one\n"
      "outside it gets status 2 and is not moved (P_prev, P keep the last step's\n"
      "start and end). Returns the sorted indices (int64) of those that left Ω.");
}
