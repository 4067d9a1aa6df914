// Can a mold trap air under the sheet at all? (thesis §4.4; issue 9: no pocket
// tracking on a mold that cannot trap air.)
//
// The sheet comes down from above onto a mold standing on a perforated bed, so
// the air it can seal lies in depressions of the mold's top surface as seen
// from above: places where water poured on the mold would stay. Two kernels:
//
// mold_height_map: the top surface z_top(x, y) = max z of the mold over each
//   cell centre (triangles rasterised in xy), the bed height where no triangle
//   covers the cell.
// fill_depressions: priority-flood (Barnes, Lehman & Mulla 2014): the lowest
//   level each cell can drain to through its neighbours towards the grid's
//   border; filled - height is the depth of standing water.
#include <algorithm>
#include <cmath>
#include <queue>
#include <vector>

#include <nanobind/ndarray.h>

#include "bindings.h"
#include "ndarray_args.h"

namespace {

using fabsim_args::array_arg;
using Grid = nb::ndarray<nb::numpy, double, nb::ndim<2>>;

Grid make_grid(std::vector<double> &&v, size_t ny, size_t nx) {
  auto *p = new std::vector<double>(std::move(v));
  nb::capsule owner(p, [](void *q) noexcept { delete static_cast<std::vector<double> *>(q); });
  return Grid(p->data(), {ny, nx}, owner);
}

std::vector<double> height_map(const double *V, const int32_t *F, size_t m, double x0, double y0, double h,
                               int nx, int ny, double bed_z) {
  std::vector<double> H((size_t)nx * ny, bed_z);
  for (size_t t = 0; t < m; ++t) {
    const double *a = V + 3 * F[3 * t], *b = V + 3 * F[3 * t + 1], *c = V + 3 * F[3 * t + 2];
    const double det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
    if (std::abs(det) < 1e-14) continue;  // vertical: its edges are covered by its neighbours
    const double xmin = std::min({a[0], b[0], c[0]}), xmax = std::max({a[0], b[0], c[0]});
    const double ymin = std::min({a[1], b[1], c[1]}), ymax = std::max({a[1], b[1], c[1]});
    const int i0 = std::max(0, (int)std::ceil((xmin - x0) / h - 0.5)), i1 = std::min(nx - 1, (int)std::floor((xmax - x0) / h - 0.5));
    const int j0 = std::max(0, (int)std::ceil((ymin - y0) / h - 0.5)), j1 = std::min(ny - 1, (int)std::floor((ymax - y0) / h - 0.5));
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        const double px = x0 + (i + 0.5) * h, py = y0 + (j + 0.5) * h;
        const double l1 = ((px - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (py - a[1])) / det;
        const double l2 = ((b[0] - a[0]) * (py - a[1]) - (px - a[0]) * (b[1] - a[1])) / det;
        const double l0 = 1.0 - l1 - l2;
        if (l0 < -1e-12 || l1 < -1e-12 || l2 < -1e-12) continue;
        const double z = l0 * a[2] + l1 * b[2] + l2 * c[2];
        double &cell = H[(size_t)j * nx + i];
        if (z > cell) cell = z;
      }
  }
  return H;
}

std::vector<double> priority_flood(const double *H, int nx, int ny) {
  std::vector<double> W(H, H + (size_t)nx * ny);
  std::vector<char> seen((size_t)nx * ny, 0);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i)
      if (i == 0 || j == 0 || i == nx - 1 || j == ny - 1) {
        const int k = j * nx + i;
        seen[k] = 1;
        open.push({W[k], k});
      }
  const int di[8] = {1, -1, 0, 0, 1, 1, -1, -1}, dj[8] = {0, 0, 1, -1, 1, -1, 1, -1};
  while (!open.empty()) {
    const auto [level, k] = open.top();
    open.pop();
    const int i = k % nx, j = k / nx;
    for (int d = 0; d < 8; ++d) {
      const int ii = i + di[d], jj = j + dj[d];
      if (ii < 0 || jj < 0 || ii >= nx || jj >= ny) continue;
      const int q = jj * nx + ii;
      if (seen[q]) continue;
      seen[q] = 1;
      W[q] = std::max(W[q], level);
      open.push({W[q], q});
    }
  }
  return W;
}

}  // namespace

void bind_mold_depressions(nb::module_ &m) {
  m.def(
      "mold_height_map",
      [](nb::handle V_, nb::handle F_, double x0, double y0, double h, int nx, int ny, double bed_z) {
        const auto V = array_arg<double>(V_, "V", {-1, 3});
        const auto F = array_arg<int32_t>(F_, "F", {-1, 3});
        if (!(h > 0) || nx <= 0 || ny <= 0) throw std::invalid_argument("mold_height_map: need h > 0, nx, ny > 0");
        std::vector<double> H;
        {
          nb::gil_scoped_release release;
          H = height_map(V.data(), F.data(), F.shape(0), x0, y0, h, nx, ny, bed_z);
        }
        return make_grid(std::move(H), ny, nx);
      },
      nb::arg("V"), nb::arg("F"), nb::arg("x0"), nb::arg("y0"), nb::arg("h"), nb::arg("nx"), nb::arg("ny"),
      nb::arg("bed_z"),
      "Top surface of a mesh seen from above: (ny, nx) max z over the cell centres\n"
      "(x0 + (i+0.5) h, y0 + (j+0.5) h), mm; bed_z where no triangle covers a cell.");
  m.def(
      "fill_depressions",
      [](nb::handle H_) {
        const auto H = array_arg<double>(H_, "height", {-1, -1});
        const int ny = (int)H.shape(0), nx = (int)H.shape(1);
        std::vector<double> W;
        {
          nb::gil_scoped_release release;
          W = priority_flood(H.data(), nx, ny);
        }
        return make_grid(std::move(W), ny, nx);
      },
      nb::arg("height"),
      "Priority-flood depression filling: (ny, nx) the lowest level each cell drains to\n"
      "towards the grid's border through its 8 neighbours (filled - height = standing water).");
}
