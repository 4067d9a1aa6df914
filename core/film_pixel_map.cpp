// The map φ from every printer pixel of the film to the object's surface
// (thesis §3.3.6), from a Lagrangian lattice of tracked film particles that is
// coarser than the pixels.
//
// The thesis moves one particle per pixel (A4 at 300 dpi: 8.7 million
// particles, every time step). φ is smooth wherever the film lands in one
// piece, so fabsim tracks a lattice of particles (spacing ~0.5 mm) through the
// simulation and interpolates their landing points to the pixels here:
// each lattice cell is split into two triangles; a pixel centre in a triangle
// whose three corners landed close together (3D corner distance ≤ max_edge)
// gets the barycentric blend of the corners' landing points, projected back
// onto the surface (closest point; exact without projection when the three
// corners landed on the same face). Pixels whose triangle is mixed (some
// corners landed, some not) or torn (corners far apart: a seam where film from
// opposite sides meets, or very strong stretch) are flagged; the caller moves
// one particle per flagged pixel through the recorded flow (the thesis'
// method), so the result equals per-pixel tracking there.
//
// film_texture_colours: bilinear UV-texture lookup for many surface points
// (the pattern's colours), the same convention as sim/mold_io.sample_bilinear.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <tuple>

#include <Eigen/Core>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include "bindings.h"
#include "mesh_bvh.h"
#include "ndarray_args.h"

namespace {

// Pixel status codes, shared with sim/hydrographics.py (FLOATING, LANDED, ...)
constexpr uint8_t kFloating = 0, kLanded = 1, kLost = 3, kNeedsParticle = 4;

template <class T>
nb::capsule owner_of(T *p) {
  return nb::capsule(p, [](void *q) noexcept { delete[] static_cast<T *>(q); });
}

}  // namespace

void bind_film_pixel_map(nb::module_ &m) {
  using fabsim_args::array_arg;
  using U8Array = nb::ndarray<const uint8_t, nb::c_contig, nb::device::cpu>;

  m.def(
      "film_lattice_to_pixels",
      [](const MeshBVH &bvh, nb::handle node_status_, nb::handle node_point_, nb::handle node_face_,
         nb::handle node_bary_, double x0, double y0, double sx, double sy, double ox, double oy, double pixel,
         int rows, int cols, double max_edge) {
        const auto st = array_arg<int32_t>(node_status_, "node_status", {-1, -1});
        const int ny = (int)st.shape(0), nx = (int)st.shape(1);
        const auto pt = array_arg<double>(node_point_, "node_point", {ny, nx, 3});
        const auto fc = array_arg<int32_t>(node_face_, "node_face", {ny, nx});
        const auto bc = array_arg<double>(node_bary_, "node_bary", {ny, nx, 3});
        if (nx < 2 || ny < 2) throw std::invalid_argument("film_lattice_to_pixels: the lattice needs 2x2 nodes");
        if (!(sx > 0 && sy > 0 && pixel > 0 && rows > 0 && cols > 0 && max_edge > 0))
          throw std::invalid_argument("film_lattice_to_pixels: spacings, pixel size and max_edge must be > 0");
        const int64_t k = (int64_t)rows * cols;
        uint8_t *status = new uint8_t[k];
        double *point = new double[3 * k];
        int32_t *face = new int32_t[k];
        double *bary = new double[3 * k];
        const int nf = bvh.n_faces();
        {
          nb::gil_scoped_release release;
          const int32_t *S = st.data(), *FC = fc.data();
          const double *P = pt.data(), *B = bc.data();
          const double me2 = max_edge * max_edge;
          // One pixel row per iteration; the hint face follows the row, the
          // queries are coherent along it.
#pragma omp parallel for schedule(dynamic, 8)
          for (int r = 0; r < rows; ++r) {
            int hint = -1;
            const double y = oy + (r + 0.5) * pixel;
            const double gy = (y - y0) / sy;
            const int j = std::clamp((int)std::floor(gy), 0, ny - 2);
            const double fy = gy - j;
            for (int c = 0; c < cols; ++c) {
              const int64_t q = (int64_t)r * cols + c;
              const double x = ox + (c + 0.5) * pixel;
              const double gx = (x - x0) / sx;
              const int i = std::clamp((int)std::floor(gx), 0, nx - 2);
              const double fx = gx - i;
              // the cell's lower-left triangle (a, b, d) or upper-right (e, d, b)
              int n[3];
              double w[3];
              const int a = j * nx + i, b = a + 1, d = a + nx, e = d + 1;
              if (fx + fy <= 1.0) {
                n[0] = a; n[1] = b; n[2] = d;
                w[0] = 1.0 - fx - fy; w[1] = fx; w[2] = fy;
              } else {
                n[0] = e; n[1] = d; n[2] = b;
                w[0] = fx + fy - 1.0; w[1] = 1.0 - fx; w[2] = 1.0 - fy;
              }
              face[q] = -1;
              point[3 * q] = point[3 * q + 1] = point[3 * q + 2] = std::nan("");
              bary[3 * q] = bary[3 * q + 1] = bary[3 * q + 2] = 0.0;
              int n_float = 0, n_land = 0, n_lost = 0;
              for (int t = 0; t < 3; ++t) {
                n_float += S[n[t]] == kFloating;
                n_land += S[n[t]] == kLanded;
                n_lost += S[n[t]] == kLost;
              }
              if (n_float == 3) { status[q] = kFloating; continue; }
              if (n_lost == 3) { status[q] = kLost; continue; }
              bool ok = n_land == 3;
              for (int s = 0; ok && s < 3; ++s)
                for (int t = s + 1; t < 3; ++t) {
                  double dd = 0;
                  for (int u = 0; u < 3; ++u) {
                    const double z = P[3 * n[s] + u] - P[3 * n[t] + u];
                    dd += z * z;
                  }
                  if (!(dd <= me2)) { ok = false; break; }
                }
              if (!ok) { status[q] = kNeedsParticle; continue; }
              Eigen::Vector3d p = Eigen::Vector3d::Zero();
              for (int t = 0; t < 3; ++t)
                for (int u = 0; u < 3; ++u) p[u] += w[t] * P[3 * n[t] + u];
              const int f0 = FC[n[0]];
              if (f0 >= 0 && f0 < nf && FC[n[1]] == f0 && FC[n[2]] == f0) {
                // one face: the blend of points on a plane stays on it
                face[q] = f0;
                for (int u = 0; u < 3; ++u) {
                  bary[3 * q + u] = w[0] * B[3 * n[0] + u] + w[1] * B[3 * n[1] + u] + w[2] * B[3 * n[2] + u];
                  point[3 * q + u] = p[u];
                }
                hint = f0;
              } else {
                const int wmax = (w[0] >= w[1] && w[0] >= w[2]) ? 0 : (w[1] >= w[2] ? 1 : 2);
                const MeshBVH::Hit h = bvh.closest_point(p, std::numeric_limits<double>::infinity(),
                                                         hint >= 0 ? hint : FC[n[wmax]]);
                hint = h.face;
                face[q] = h.face;
                for (int u = 0; u < 3; ++u) {
                  bary[3 * q + u] = h.bary[u];
                  point[3 * q + u] = h.point[u];
                }
              }
              status[q] = kLanded;
            }
          }
        }
        const size_t R = (size_t)rows, C = (size_t)cols;
        return std::make_tuple(
            nb::ndarray<nb::numpy, uint8_t, nb::ndim<2>>(status, {R, C}, owner_of(status)),
            nb::ndarray<nb::numpy, double, nb::ndim<3>>(point, {R, C, 3}, owner_of(point)),
            nb::ndarray<nb::numpy, int32_t, nb::ndim<2>>(face, {R, C}, owner_of(face)),
            nb::ndarray<nb::numpy, double, nb::ndim<3>>(bary, {R, C, 3}, owner_of(bary)));
      },
      nb::arg("bvh"), nb::arg("node_status"), nb::arg("node_point"), nb::arg("node_face"), nb::arg("node_bary"),
      nb::arg("x0"), nb::arg("y0"), nb::arg("sx"), nb::arg("sy"), nb::arg("ox"), nb::arg("oy"), nb::arg("pixel"),
      nb::arg("rows"), nb::arg("cols"), nb::arg("max_edge"),
      "Pixel map φ from a tracked lattice (§3.3.6).\n"
      "bvh: the object's MeshBVH. Lattice (ny,nx): node (j,i) started at film\n"
      "(x0 + i*sx, y0 + j*sy) [mm]; node_status int32 (0 floating, 1 landed, 3 lost\n"
      "or off the film), node_point (ny,nx,3) [mm] landing points, node_face (ny,nx)\n"
      "int32, node_bary (ny,nx,3) their faces and barycentrics. Pixels: rows x cols,\n"
      "centre of (r,c) at (ox + (c+0.5)*pixel, oy + (r+0.5)*pixel) [mm]. max_edge [mm]:\n"
      "largest 3D distance between the landing points of an interpolated triangle.\n"
      "Returns (status (rows,cols) uint8: 0 floating, 1 landed, 3 lost, 4 needs its\n"
      "own particle; point (rows,cols,3) [mm, NaN unless landed]; face (rows,cols)\n"
      "int32 (-1); bary (rows,cols,3)).");

  m.def(
      "film_texture_colours",
      [](nb::handle face_, nb::handle bary_, nb::handle corner_uv_, U8Array tex) {
        const auto face = array_arg<int32_t>(face_, "face", {-1});
        const int64_t k = (int64_t)face.shape(0);
        const auto bary = array_arg<double>(bary_, "bary", {k, 3});
        const auto uv = array_arg<double>(corner_uv_, "corner_uv", {-1, 3, 2});
        if (tex.ndim() != 3 || tex.shape(2) != 3) throw std::invalid_argument("film_texture_colours: texture must be (H,W,3) uint8");
        const int64_t H = (int64_t)tex.shape(0), W = (int64_t)tex.shape(1), m_ = (int64_t)uv.shape(0);
        if (H < 1 || W < 1) throw std::invalid_argument("film_texture_colours: empty texture");
        uint8_t *out = new uint8_t[std::max<int64_t>(3 * k, 1)];
        {
          nb::gil_scoped_release release;
          const int32_t *F = face.data();
          const double *Bc = bary.data(), *UV = uv.data();
          const uint8_t *T = tex.data();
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
        return nb::ndarray<nb::numpy, uint8_t, nb::ndim<2>>(out, {(size_t)k, 3}, owner_of(out));
      },
      nb::arg("face"), nb::arg("bary"), nb::arg("corner_uv"), nb::arg("texture"),
      "Texture colours at surface points: face (k,) int32, bary (k,3), corner_uv (m,3,2)\n"
      "per face-corner UV (v = 1 at image row 0), texture (H,W,3) uint8, repeated\n"
      "outside [0,1]. Returns (k,3) uint8 (bilinear, rounded); face -1 gives white.");
}
