// Per-pixel work of the printed pattern (thesis §4.3.3): each pixel of the
// flat sheet is located in its triangle (barycentric coordinates), then the
// same barycentric point is taken on the formed sheet; the closest point on
// the mold (MeshBVH::closest_point) gives the texture colour.
//
// locate_pixels rasterises triangles into a pixel grid; interpolate_on_triangles
// evaluates per-vertex data (e.g. formed positions) at those points.
#pragma once
#include <cstdint>

namespace sheet {

// Pixel centres of a flat 2D mesh -> triangle and barycentrics.
// V2 (n,2) [mm], F (m,3); pixel (r, c) centred at (ox + (c+0.5) pixel,
// oy + (r+0.5) pixel). tri (height*width) gets the triangle (-1: none), bary
// (height*width*3) its barycentrics (0 where tri is -1). A centre on a shared
// edge or vertex goes to the smallest triangle index, whatever the threads.
void locate_pixels(const double *V2, int n, const int32_t *F, int m, double ox, double oy, double pixel,
                   int width, int height, int32_t *tri, double *bary);

// Per-vertex data X (n,d) at k barycentric points (tri (k,) face, bary (k,3))
// -> out (k,d); rows with tri < 0 are NaN.
void interpolate_on_triangles(const double *X, int64_t d, const int32_t *F, const int32_t *tri, const double *bary,
                              int64_t k, double *out);

}  // namespace sheet
