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
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace sheet {

// mold_height_map: V (n,3) [mm], F (m,3); cells nx * ny of size h [mm] with
// cell (i, j) centred at (x0 + (i+0.5) h, y0 + (j+0.5) h). Returns (ny*nx)
// row-major the largest z of the mesh over each cell centre, bed_z where no
// triangle covers it.
std::vector<double> height_map(const double *V, const int32_t *F, size_t m, double x0, double y0, double h,
                               int nx, int ny, double bed_z);

// fill_depressions: H (ny*nx) row-major heights -> the lowest level each cell
// drains to through its 8 neighbours towards the grid's border.
std::vector<double> priority_flood(const double *H, int nx, int ny);

}  // namespace sheet
