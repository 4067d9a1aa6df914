// The film's pixel map φ and the pattern's texture lookup (film/pixel_map.h, §3.3.6).
#include "film/pixel_map.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>

namespace film {

namespace {

using geometry::MeshBVH;

// The lattice triangle under pixel centre (x, y): the cell's lower-left
// triangle (a, b, d) or upper-right (e, d, b), its nodes n and weights w.
void lattice_triangle(const Lattice &lat, double x, double y, int n[3], double w[3]) {
  const double gy = (y - lat.y0) / lat.sy;
  const int j = std::clamp((int)std::floor(gy), 0, lat.ny - 2);
  const double fy = gy - j;
  const double gx = (x - lat.x0) / lat.sx;
  const int i = std::clamp((int)std::floor(gx), 0, lat.nx - 2);
  const double fx = gx - i;
  const int a = j * lat.nx + i, b = a + 1, d = a + lat.nx, e = d + 1;
  if (fx + fy <= 1.0) {
    n[0] = a; n[1] = b; n[2] = d;
    w[0] = 1.0 - fx - fy; w[1] = fx; w[2] = fy;
  } else {
    n[0] = e; n[1] = d; n[2] = b;
    w[0] = fx + fy - 1.0; w[1] = 1.0 - fx; w[2] = 1.0 - fy;
  }
}

// The triangle's three corners landed, and within max_edge of each other.
bool landed_in_one_piece(const Lattice &lat, const int n[3], double me2) {
  const double *P = lat.point;
  for (int t = 0; t < 3; ++t)
    if (lat.status[n[t]] != kLanded) return false;
  for (int s = 0; s < 3; ++s)
    for (int t = s + 1; t < 3; ++t) {
      double dd = 0;
      for (int u = 0; u < 3; ++u) {
        const double z = P[3 * n[s] + u] - P[3 * n[t] + u];
        dd += z * z;
      }
      if (!(dd <= me2)) return false;
    }
  return true;
}

// Pixel q from a landed lattice triangle; hint: the row's last face.
void land_pixel(const MeshBVH &bvh, const Lattice &lat, const int n[3], const double w[3], int64_t q, int &hint,
                const PixelMap &out) {
  const double *P = lat.point, *B = lat.bary;
  const int32_t *FC = lat.face;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int t = 0; t < 3; ++t)
    for (int u = 0; u < 3; ++u) p[u] += w[t] * P[3 * n[t] + u];
  const int f0 = FC[n[0]];
  if (f0 >= 0 && f0 < bvh.n_faces() && FC[n[1]] == f0 && FC[n[2]] == f0) {
    // one face: the blend of points on a plane stays on it
    out.face[q] = f0;
    for (int u = 0; u < 3; ++u) {
      out.bary[3 * q + u] = w[0] * B[3 * n[0] + u] + w[1] * B[3 * n[1] + u] + w[2] * B[3 * n[2] + u];
      out.point[3 * q + u] = p[u];
    }
    hint = f0;
  } else {
    const int wmax = (w[0] >= w[1] && w[0] >= w[2]) ? 0 : (w[1] >= w[2] ? 1 : 2);
    const MeshBVH::Hit h =
        bvh.closest_point(p, std::numeric_limits<double>::infinity(), hint >= 0 ? hint : FC[n[wmax]]);
    hint = h.face;
    out.face[q] = h.face;
    for (int u = 0; u < 3; ++u) {
      out.bary[3 * q + u] = h.bary[u];
      out.point[3 * q + u] = h.point[u];
    }
  }
  out.status[q] = kLanded;
}

}  // namespace

void lattice_to_pixels(const MeshBVH &bvh, const Lattice &lat, double ox, double oy, double pixel, int rows,
                       int cols, double max_edge, const PixelMap &out) {
  const double me2 = max_edge * max_edge;
  // One pixel row per iteration; the hint face follows the row, the queries
  // are coherent along it.
#pragma omp parallel for schedule(dynamic, 8)
  for (int r = 0; r < rows; ++r) {
    int hint = -1;
    const double y = oy + (r + 0.5) * pixel;
    for (int c = 0; c < cols; ++c) {
      const int64_t q = (int64_t)r * cols + c;
      const double x = ox + (c + 0.5) * pixel;
      int n[3];
      double w[3];
      lattice_triangle(lat, x, y, n, w);
      out.face[q] = -1;
      out.point[3 * q] = out.point[3 * q + 1] = out.point[3 * q + 2] = std::nan("");
      out.bary[3 * q] = out.bary[3 * q + 1] = out.bary[3 * q + 2] = 0.0;
      int n_float = 0, n_lost = 0;
      for (int t = 0; t < 3; ++t) {
        n_float += lat.status[n[t]] == kFloating;
        n_lost += lat.status[n[t]] == kLost;
      }
      if (n_float == 3) { out.status[q] = kFloating; continue; }
      if (n_lost == 3) { out.status[q] = kLost; continue; }
      if (!landed_in_one_piece(lat, n, me2)) { out.status[q] = kNeedsParticle; continue; }
      land_pixel(bvh, lat, n, w, q, hint, out);
    }
  }
}

void texture_colours(const int32_t *F, const double *Bc, int64_t k, const double *UV, int64_t m_, const uint8_t *T,
                     int64_t H, int64_t W, uint8_t *out) {
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < k; ++i) {
    const int f = F[i];
    if (f < 0 || f >= m_) { out[3 * i] = out[3 * i + 1] = out[3 * i + 2] = 255; continue; }
    double u = 0, v = 0;
    for (int c = 0; c < 3; ++c) {
      u += Bc[3 * i + c] * UV[6 * (int64_t)f + 2 * c];
      v += Bc[3 * i + c] * UV[6 * (int64_t)f + 2 * c + 1];
    }
    // sample_bilinear: pixel centres at ((x+0.5)/W, 1-(y+0.5)/H), wrap
    const double x = u * W - 0.5, y = (1.0 - v) * H - 0.5;
    const double xf = std::floor(x), yf = std::floor(y);
    const double fx = x - xf, fy = y - yf;
    auto wrap = [](int64_t a, int64_t n) { a %= n; return a < 0 ? a + n : a; };
    const int64_t xa = wrap((int64_t)xf, W), xb = wrap((int64_t)xf + 1, W);
    const int64_t ya = wrap((int64_t)yf, H), yb = wrap((int64_t)yf + 1, H);
    for (int ch = 0; ch < 3; ++ch) {
      const double top = T[(ya * W + xa) * 3 + ch] * (1 - fx) + T[(ya * W + xb) * 3 + ch] * fx;
      const double bot = T[(yb * W + xa) * 3 + ch] * (1 - fx) + T[(yb * W + xb) * 3 + ch] * fx;
      const double val = std::nearbyint(top * (1 - fy) + bot * fy);
      out[3 * i + ch] = (uint8_t)std::clamp(val, 0.0, 255.0);
    }
  }
}

}  // namespace film
