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
#pragma once
#include <cstdint>

#include "geometry/closest_point_bvh.h"

namespace film {

// Pixel status codes, shared with sim/hydrographics (FLOATING, LANDED, ...).
constexpr uint8_t kFloating = 0, kLanded = 1, kLost = 3, kNeedsParticle = 4;

// The tracked lattice: (ny,nx) nodes, node (j,i) started at film
// (x0 + i sx, y0 + j sy) [mm]; status (ny,nx) int32 (0 floating, 1 landed,
// 3 lost), point (ny,nx,3) [mm] landing points, face (ny,nx) and bary
// (ny,nx,3) where on the object's mesh they landed.
struct Lattice {
  const int32_t *status;
  const double *point;
  const int32_t *face;
  const double *bary;
  int nx, ny;
  double x0, y0, sx, sy;
};

// rows x cols pixels, row-major: status (uint8), point (3 per pixel [mm],
// NaN unless landed), face (-1) and bary (3 per pixel).
struct PixelMap {
  uint8_t *status;
  double *point;
  int32_t *face;
  double *bary;
};

// φ at the pixel centres (ox + (c+0.5) pixel, oy + (r+0.5) pixel) [mm]:
// landed where the pixel's lattice triangle landed in one piece (corners at
// most max_edge [mm] apart), kNeedsParticle where it is torn or mixed.
void lattice_to_pixels(const geometry::MeshBVH &bvh, const Lattice &lat, double ox, double oy, double pixel,
                       int rows, int cols, double max_edge, const PixelMap &out);

// Bilinear UV-texture lookup at k surface points (face (k,), bary (k,3)) with
// per face-corner UVs corner_uv (m,3,2) (v = 1 at image row 0) in texture
// (H,W,3) uint8, repeated outside [0,1] -> out (k,3) uint8; face -1 is white.
void texture_colours(const int32_t *face, const double *bary, int64_t k, const double *corner_uv, int64_t m,
                     const uint8_t *texture, int64_t H, int64_t W, uint8_t *out);

}  // namespace film
