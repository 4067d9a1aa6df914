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
#include "film/pixel_particles.h"

#include <algorithm>

namespace film {

void locate_points_2d(const geometry::TriangleGrid &grid, const double *P, int64_t k, int32_t *tri, double *bary) {
  const double *p = P;
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < k; ++i) {
    tri[i] = grid.locate(p[2 * i], p[2 * i + 1], bary + 3 * i);
    if (tri[i] < 0) bary[3 * i] = bary[3 * i + 1] = bary[3 * i + 2] = 0.0;
  }
}

std::vector<int64_t> advect_particles(const geometry::TriangleGrid &grid, const int32_t *F, const double *U,
                                      double *P, double *P_prev, uint8_t *status, int64_t k, double dt) {
  std::vector<int64_t> left;
  double *p = P, *pp = P_prev;
  uint8_t *st = status;
  const double *u = U;
  const int32_t *Fp = F;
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
  std::sort(left.begin(), left.end());
  return left;
}

}  // namespace film
