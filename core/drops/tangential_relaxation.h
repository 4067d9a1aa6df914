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
#pragma once
#include "drops/drop_mesh.h"

namespace drops {

// lambda in (0, 1]: fraction of the way to the one-ring centroid per call.
void tangential_relaxation(DropMesh &mesh, double lambda);

}  // namespace drops
