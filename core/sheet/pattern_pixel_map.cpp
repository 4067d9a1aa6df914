// Per-pixel kernels of the printed pattern (sheet/pattern_pixel_map.h, §4.3.3).
#include "sheet/pattern_pixel_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace sheet {

namespace {

// Barycentric slack: a pixel centre on a shared edge has a barycentric
// coordinate of ~1e-16 whose sign depends on which triangle computed it;
// accepting down to -kBaryTol guarantees at least one triangle claims it
// (the first claimant wins, see below). 1e-12 of a triangle's height is far
// below a pixel, so no pixel outside the mesh is claimed in practice.
constexpr double kBaryTol = 1e-12;

}  // namespace

// tri: height*width (row-major, row r = centre y origin[1]+(r+0.5)*pixel);
// bary: height*width*3. Deterministic and race-free: one thread owns a whole
// pixel row, and each row visits its triangles in increasing index, keeping
// the first that contains the centre (so a centre on a shared edge or vertex
// goes to the smallest triangle index, whatever the thread count).
void locate_pixels(const double *V2, int n, const int32_t *F, int m, double ox, double oy,
                        double pixel, int width, int height, int32_t *tri, double *bary) {
  // Rows each triangle may touch (centres within its y-range, widened by a
  // hair so centres on a horizontal edge or vertex are not lost to rounding).
  std::vector<int> row_lo(m, 0), row_hi(m, -1);
  std::vector<int64_t> count(height + 1, 0);
  for (int f = 0; f < m; ++f) {
    const double *a = V2 + 2 * F[3 * f], *b = V2 + 2 * F[3 * f + 1], *c = V2 + 2 * F[3 * f + 2];
    const double area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if (!(std::abs(area2) > 0) || !std::isfinite(area2)) continue;  // degenerate: covers no area
    const double ymin = std::min({a[1], b[1], c[1]}), ymax = std::max({a[1], b[1], c[1]});
    const double slack = 1e-9;  // in pixels
    const double lo = std::ceil((ymin - oy) / pixel - 0.5 - slack);
    const double hi = std::floor((ymax - oy) / pixel - 0.5 + slack);
    // Clamp before the int conversion: far-off vertices must not overflow it.
    const int r0 = int(std::clamp(lo, 0.0, double(height))), r1 = int(std::clamp(hi, -1.0, double(height - 1)));
    if (r0 > r1) continue;
    row_lo[f] = r0;
    row_hi[f] = r1;
    for (int r = r0; r <= r1; ++r) ++count[r + 1];
  }
  for (int r = 0; r < height; ++r) count[r + 1] += count[r];
  std::vector<int32_t> bucket(count[height]);
  {
    std::vector<int64_t> fill(count.begin(), count.end() - 1);
    for (int f = 0; f < m; ++f)  // increasing f: each bucket is sorted
      for (int r = row_lo[f]; r <= row_hi[f]; ++r) bucket[fill[r]++] = f;
  }

#pragma omp parallel for schedule(dynamic, 4)
  for (int r = 0; r < height; ++r) {
    int32_t *trow = tri + (int64_t)r * width;
    double *brow = bary + (int64_t)r * width * 3;
    std::fill(trow, trow + width, -1);
    std::fill(brow, brow + 3 * (int64_t)width, 0.0);
    const double py = oy + (r + 0.5) * pixel;
    for (int64_t s = count[r]; s < count[r + 1]; ++s) {
      const int f = bucket[s];
      const double *x[3] = {V2 + 2 * F[3 * f], V2 + 2 * F[3 * f + 1], V2 + 2 * F[3 * f + 2]};
      const double xmin = std::min({x[0][0], x[1][0], x[2][0]});
      const double xmax = std::max({x[0][0], x[1][0], x[2][0]});
      const double slack = 1e-9;
      const int c0 = int(std::clamp(std::ceil((xmin - ox) / pixel - 0.5 - slack), 0.0, double(width)));
      const int c1 = int(std::clamp(std::floor((xmax - ox) / pixel - 0.5 + slack), -1.0, double(width - 1)));
      for (int c = c0; c <= c1; ++c) {
        if (trow[c] >= 0) continue;
        const double px = ox + (c + 0.5) * pixel;
        // Edge function of the edge opposite each corner: symmetric in the
        // corners, so a shared edge gets (nearly) the same value from both
        // of its triangles.
        double e[3];
        for (int k = 0; k < 3; ++k) {
          const double *u = x[(k + 1) % 3], *v = x[(k + 2) % 3];
          e[k] = (v[0] - u[0]) * (py - u[1]) - (v[1] - u[1]) * (px - u[0]);
        }
        const double sum = e[0] + e[1] + e[2];  // twice the signed area
        const double l0 = e[0] / sum, l1 = e[1] / sum, l2 = e[2] / sum;
        if (l0 >= -kBaryTol && l1 >= -kBaryTol && l2 >= -kBaryTol) {
          trow[c] = f;
          brow[3 * c] = l0;
          brow[3 * c + 1] = l1;
          brow[3 * c + 2] = l2;
        }
      }
    }
  }
}

void interpolate_on_triangles(const double *X, int64_t d, const int32_t *F, const int32_t *T, const double *B,
                              int64_t k, double *out) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < k; ++i) {
    double *o = out + i * d;
    const int f = T[i];
    if (f < 0) {
      std::fill(o, o + d, nan);
      continue;
    }
    const double *x0 = X + F[3 * f] * d, *x1 = X + F[3 * f + 1] * d, *x2 = X + F[3 * f + 2] * d;
    const double b0 = B[3 * i], b1 = B[3 * i + 1], b2 = B[3 * i + 2];
    for (int64_t j = 0; j < d; ++j) o[j] = b0 * x0[j] + b1 * x1[j] + b2 * x2[j];
  }
}

}  // namespace sheet
