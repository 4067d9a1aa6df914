// Tangential relaxation of the drop mesh: vertices slide towards the centroid
// of their one-ring without changing the shape.
//
// Not an operator of the thesis: it stands in for the remeshing of §2.4.1
// (collapse/split/flip) until that exists, so that triangles keep their shape
// when the contact line moves a long way (a sessile drop spreading from 90° to
// 60° moves it by a quarter of the base radius). Free vertices move in their
// tangent plane (the motion's normal part is removed, so the surface does not
// shrink to first order; the global volume correction takes the rest);
// attached vertices inside the contact patch move in the solid's plane;
// contact points (attached with a free neighbour) stay: the contact line is
// the contact-angle operator's to move (§2.3.3). Velocities are unchanged:
// this is a re-sampling of the surface, not a motion of the liquid.
#include <algorithm>
#include <cmath>
#include <vector>

#include "drops/tangential_relaxation.h"

namespace drops {

using Eigen::Vector3d;

// lambda in (0, 1]: fraction of the way to the one-ring centroid per call.
void tangential_relaxation(DropMesh &mesh, double lambda) {
  const int n = mesh.n_vertices();
  const OneRing &ring = mesh.topology().ring;
  const RowMatX3d N = vertex_normals(mesh.V, mesh.F);
  std::vector<char> contact(n, 0);
  for (int i = 0; i < n; ++i) {
    if (!mesh.attached[i]) continue;
    for (int q = ring.off[i]; q < ring.off[i + 1]; ++q)
      if (!mesh.attached[ring.nbr[q]]) contact[i] = 1;
  }
  RowMatX3d out = mesh.V;
  for (int i = 0; i < n; ++i) {
    const int deg = ring.off[i + 1] - ring.off[i];
    if (deg == 0 || contact[i]) continue;
    Vector3d c = Vector3d::Zero();
    for (int q = ring.off[i]; q < ring.off[i + 1]; ++q) c += Vector3d(mesh.V.row(ring.nbr[q]));
    c /= deg;
    Vector3d d = lambda * (c - Vector3d(mesh.V.row(i)));
    const Vector3d nrm = mesh.attached[i] ? Vector3d(mesh.solid_normal.row(i)) : Vector3d(N.row(i));
    d -= d.dot(nrm) * nrm;
    out.row(i) += d;
  }
  mesh.V = out;
}

}  // namespace drops
