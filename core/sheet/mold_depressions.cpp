// Depressions of a mold's top surface (sheet/mold_depressions.h, thesis §4.4).
#include "sheet/mold_depressions.h"

#include <algorithm>
#include <cmath>
#include <queue>
#include <utility>

namespace sheet {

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

}  // namespace sheet
