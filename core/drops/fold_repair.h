// Where the drop mesh folded: the fold test (a triangle turned over against
// its edge neighbours) and the local repair (the thesis' local η, §2.3.1,
// §2.4), shared by the repair, the mesh check and the resampling trigger.
#pragma once
#include <vector>

#include "drops/drop_mesh.h"

namespace drops {

// The fold test of the repair (drops/fold_repair.cpp) and of the resampling trigger
// (drops/resample.cpp), the same as mesh_health's: face f's unit normal points against
// the sum of its edge neighbours' unit normals. fold_neighbours: the topology's face
// neighbours with pairs across the contact line (a patch face and a liquid face, a
// crease of the contact angle) cut to -1. N: (m,3) unit face normals, zero rows for
// degenerate faces (never folded).
RowMatX3i fold_neighbours(const DropMesh &mesh);
bool face_folded(const RowMatX3d &N, const RowMatX3i &nbr, int f);
std::vector<int> folded_faces(const DropMesh &mesh);


// Folded triangles (and, with crease_deg < 180, free-surface edges with a
// dihedral above crease_deg [degrees]) get their corners moved to the one-ring
// centroid (attached ones within the solid plane) and the one-ring mean
// velocity, up to `passes` times. Returns the folded triangles of the first
// pass; remaining: those left after the last; creases: the creased edges of
// the first pass; with grow_rings > 0 a fold that outlasts the corner moves is
// repaired again with the region grown by up to grow_rings rings of free
// vertices, kept (grown = 1) only when it leaves fewer folds.
int repair_folds(DropMesh &mesh, int passes, int *remaining, double crease_deg, int *creases, int grow_rings,
                 int *grown);

}  // namespace drops
