// Local repair where the drop mesh folded (a triangle turned over against its
// neighbours): the thesis' remedy for a local drop in mesh quality is to raise
// the viscosity η there (§2.3.1, §2.4), i.e. to smooth the velocity locally;
// here the corners of each folded triangle also move to their one-ring
// centroid, so the fold itself is undone in the same step.
//
// A triangle is folded when its unit normal points against the sum of the
// unit normals of its edge neighbours, not compared across the contact line
// (the same test as drops/mesh_health.cpp). Free corners move in 3D; attached corners move in the
// solid's tangent plane (they stay on the solid). Velocities of the moved
// vertices become their one-ring mean (the local η → ∞ limit of eq 2.3).
// Topology is untouched, so the edge adjacency is built once per call.
//
// A near-fold is repaired the same way: two free-surface faces across an edge
// whose dihedral (angle between their unit normals; 0 flat, 180° back to back)
// exceeds `crease_deg`. The curvature flow folds a fresh merge seam to
// 177-179° there; the triangles inverted only some steps later, when the
// plain test above first saw them.
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "drops/fold_repair.h"

namespace drops {

using Eigen::Vector3d;

RowMatX3i fold_neighbours(const DropMesh &mesh) {
  RowMatX3i nbr = mesh.topology().face_nbr;
  auto patch = [&](int f) { return mesh.attached[mesh.F(f, 0)] && mesh.attached[mesh.F(f, 1)] && mesh.attached[mesh.F(f, 2)]; };
  for (Eigen::Index f = 0; f < nbr.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (nbr(f, k) >= 0 && patch(int(f)) != patch(nbr(f, k))) nbr(f, k) = -1;
  return nbr;
}

bool face_folded(const RowMatX3d &N, const RowMatX3i &nbr, int f) {
  if (N.row(f).squaredNorm() == 0) return false;
  Vector3d s = Vector3d::Zero();
  for (int k = 0; k < 3; ++k)
    if (nbr(f, k) >= 0) s += Vector3d(N.row(nbr(f, k)));
  return Vector3d(N.row(f)).dot(s) < 0;
}

static void unit_face_normals(const DropMesh &mesh, RowMatX3d &N) {
  N = face_normals_x2(mesh.V, mesh.F);
  for (Eigen::Index f = 0; f < N.rows(); ++f) {
    const double l = N.row(f).norm();
    N.row(f) = l > 0 ? Vector3d(N.row(f) / l) : Vector3d::Zero();
  }
}

std::vector<int> folded_faces(const DropMesh &mesh) {
  const RowMatX3i nbr = fold_neighbours(mesh);
  RowMatX3d N;
  unit_face_normals(mesh, N);
  std::vector<int> out;
  for (int f = 0; f < mesh.n_faces(); ++f)
    if (face_folded(N, nbr, f)) out.push_back(f);
  return out;
}

namespace {

// What one pass found: the folded triangles' corners (front) and, with the
// creases, every vertex to move (move, flagged in corner).
struct FoldPass {
  std::vector<int> move, front;
  std::vector<char> corner;
  int folded = 0, creased = 0;
  bool patch_fold = false;  // a contact-patch triangle (all corners attached) folded
};

void collect_folds(const DropMesh &mesh, const RowMatX3d &N, const RowMatX3i &nbr, FoldPass &fp) {
  fp.corner.assign(mesh.n_vertices(), 0);
  for (int f = 0; f < mesh.n_faces(); ++f) {
    if (face_folded(N, nbr, f)) {
      ++fp.folded;
      const int a = mesh.F(f, 0), b = mesh.F(f, 1), c = mesh.F(f, 2);
      if (mesh.attached[a] && mesh.attached[b] && mesh.attached[c]) fp.patch_fold = true;
      for (int k = 0; k < 3; ++k) {
        fp.move.push_back(mesh.F(f, k));
        fp.corner[mesh.F(f, k)] = 1;
      }
    }
  }
  fp.front = fp.move;  // the folded triangles' corners (creases are added below)
}

// near-folds: free-surface edges whose dihedral exceeds crease_deg (each edge once).
// Faces at the contact line are left out of the crease test: at θ → 180° (lotus) the
// free surface there meets the solid folded back, a real crease of the contact angle.
void collect_creases(const DropMesh &mesh, const RowMatX3d &N, const RowMatX3i &nbr, double crease_cos,
                     FoldPass &fp) {
  auto touches = [&](int f) { return mesh.attached[mesh.F(f, 0)] || mesh.attached[mesh.F(f, 1)] || mesh.attached[mesh.F(f, 2)]; };
  for (int f = 0; f < mesh.n_faces(); ++f) {
    if (touches(f) || N.row(f).squaredNorm() == 0) continue;
    for (int k = 0; k < 3; ++k) {
      const int g = nbr(f, k);
      if (g <= f || touches(g) || N.row(g).squaredNorm() == 0) continue;
      if (Vector3d(N.row(f)).dot(Vector3d(N.row(g))) >= crease_cos) continue;
      ++fp.creased;
      for (int h : {f, g})
        for (int j = 0; j < 3; ++j) {
          fp.move.push_back(mesh.F(h, j));
          fp.corner[mesh.F(h, j)] = 1;
        }
    }
  }
}

// The region grown by `level` rings of free vertices around the folded corners.
void grow_region(const DropMesh &mesh, const OneRing &ring, int level, FoldPass &fp) {
  for (int r = 0; r < level; ++r) {
    std::vector<int> next;
    for (int i : fp.front)
      for (int q = ring.off[i]; q < ring.off[i + 1]; ++q) {
        const int j = ring.nbr[q];
        if (fp.corner[j] || mesh.attached[j]) continue;
        fp.corner[j] = 1;
        next.push_back(j);
        fp.move.push_back(j);
      }
    fp.front.swap(next);
  }
}

// A contact patch turned over in the solid's plane: one Jacobi sweep of
// planar Laplacian smoothing over the attached vertices (neighbours on
// the solid only), with the contact line fixed except where it is itself
// a corner of a folded triangle (Tutte: the patch untangles inside its line).
void smooth_patch(DropMesh &mesh, const OneRing &ring, const std::vector<char> &corner) {
  RowMatX3d out = mesh.V;
  for (int i = 0; i < mesh.n_vertices(); ++i) {
    if (!mesh.attached[i]) continue;
    bool contact = false;
    Vector3d c = Vector3d::Zero();
    int deg = 0;
    for (int q = ring.off[i]; q < ring.off[i + 1]; ++q) {
      const int j = ring.nbr[q];
      if (!mesh.attached[j]) {
        contact = true;
        continue;
      }
      c += Vector3d(mesh.V.row(j));
      ++deg;
    }
    if (deg == 0 || (contact && !corner[i])) continue;
    Vector3d d = c / deg - Vector3d(mesh.V.row(i));
    const Vector3d ns = mesh.solid_normal.row(i);
    d -= d.dot(ns) * ns;
    out.row(i) += d;
  }
  mesh.V = out;
}

// The vertices to move go to their one-ring centroid and take the one-ring
// mean velocity (attached ones within the solid plane).
void move_to_centroids(DropMesh &mesh, const OneRing &ring, const std::vector<int> &move, bool patch_fold) {
  for (int i : move) {
    if (patch_fold && mesh.attached[i]) continue;  // done by the patch sweep
    const int deg = ring.off[i + 1] - ring.off[i];
    if (deg == 0) continue;
    Vector3d c = Vector3d::Zero(), u = Vector3d::Zero();
    for (int q = ring.off[i]; q < ring.off[i + 1]; ++q) {
      c += Vector3d(mesh.V.row(ring.nbr[q]));
      u += Vector3d(mesh.vel.row(ring.nbr[q]));
    }
    c /= deg;
    u /= deg;
    Vector3d d = c - Vector3d(mesh.V.row(i));
    // A point contact (attached, no attached neighbour) at a fold is the spike the
    // curvature flow releases (mean_curvature_flow): it moves in 3D and is detached.
    if (mesh.attached[i]) {
      bool alone = true;
      for (int q = ring.off[i]; q < ring.off[i + 1]; ++q)
        if (mesh.attached[ring.nbr[q]]) alone = false;
      if (alone) mesh.attached[i] = 0;
    }
    if (mesh.attached[i]) {
      const Vector3d ns = mesh.solid_normal.row(i);
      d -= d.dot(ns) * ns;
      u -= (u - Vector3d(mesh.solid_velocity.row(i))).dot(ns) * ns;
    }
    mesh.V.row(i) += d;
    mesh.vel.row(i) = u;
  }
}

int repair_folds_passes(DropMesh &mesh, int passes, int *remaining, double crease_deg, int *creases, int grow_rings) {
  if (mesh.n_faces() == 0) return 0;
  const RowMatX3i nbr = fold_neighbours(mesh);
  int first = -1;
  const OneRing &ring = mesh.topology().ring;  // topology is untouched here
  RowMatX3d N(mesh.n_faces(), 3);
  if (remaining) *remaining = 0;
  if (creases) *creases = 0;
  const bool test_creases = crease_deg < 180.0;
  const double crease_cos = std::cos(crease_deg * M_PI / 180.0);
  for (int pass = 0; pass <= passes; ++pass) {  // the last pass only counts what is left
    unit_face_normals(mesh, N);
    FoldPass fp;
    collect_folds(mesh, N, nbr, fp);
    if (test_creases) collect_creases(mesh, N, nbr, crease_cos, fp);
    if (first < 0) {
      first = fp.folded;
      if (creases) *creases = fp.creased;
    }
    if (fp.move.empty()) break;
    if (pass == passes) {
      if (remaining) *remaining = fp.folded;
      break;
    }
    // grown region (repair_folds): rings 1 .. grow_rings over the passes
    const int level = grow_rings > 0 ? std::min(grow_rings, 1 + pass * grow_rings / (passes + 1)) : 0;
    if (level > 0 && fp.folded > 0) grow_region(mesh, ring, level, fp);
    std::sort(fp.move.begin(), fp.move.end());
    fp.move.erase(std::unique(fp.move.begin(), fp.move.end()), fp.move.end());
    if (fp.patch_fold) smooth_patch(mesh, ring, fp.corner);
    move_to_centroids(mesh, ring, fp.move, fp.patch_fold);
  }
  return std::max(first, 0);
}

}  // namespace

// A fold that outlasts the corner moves is a crumpled patch (a fresh merge seam:
// corners whose one-rings face every way), which moving the folded triangles'
// corners alone cannot untangle: the repair runs again with the region grown by
// one ring of free vertices per third of the passes (grow_rings at most). Smoothing
// a wider region can also push a thin sheet through itself, so the grown repair is
// kept only when it leaves fewer folded triangles than the plain one.
int repair_folds(DropMesh &mesh, int passes, int *remaining, double crease_deg, int *creases, int grow_rings,
                 int *grown) {
  int left = 0;
  const int found = repair_folds_passes(mesh, passes, &left, crease_deg, creases, 0);
  if (grown) *grown = 0;
  if (left > 0 && grow_rings > 0) {
    const RowMatX3d V = mesh.V, vel = mesh.vel;
    const std::vector<char> attached = mesh.attached;
    int left2 = 0;
    repair_folds_passes(mesh, passes, &left2, crease_deg, nullptr, grow_rings);
    if (left2 < left) {
      left = left2;
      if (grown) *grown = 1;
    } else {
      mesh.V = V;
      mesh.vel = vel;
      mesh.attached = attached;
    }
  }
  if (remaining) *remaining = left;
  return found;
}

}  // namespace drops
