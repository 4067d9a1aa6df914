// Contact line and contact-angle boundary force (thesis §2.3.3, eq 2.8), with the
// contact line pinned inside the hysteresis band (the drop at rest on a tilted plate).
#include <algorithm>
#include <cmath>
#include <vector>

#include "drops/contact_angle.h"

namespace drops {

using Eigen::Vector3d;

namespace {

// Contact points (attached vertices of a face with a free corner) and their
// liquid normals: the area-weighted normals of their incident liquid faces
// (faces touching the air: at least one corner not on a solid).
void liquid_normals(const DropMesh &mesh, std::vector<char> &contact, RowMatX3d &nL) {
  const int n = mesh.n_vertices();
  nL = RowMatX3d::Zero(n, 3);
  contact.assign(n, 0);
  const RowMatX3d FN = face_normals_x2(mesh.V, mesh.F);  // |FN| = 2 area: area weighting for free
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    const int a = mesh.F(f, 0), b = mesh.F(f, 1), c = mesh.F(f, 2);
    const int n_att = mesh.attached[a] + mesh.attached[b] + mesh.attached[c];
    if (n_att == 0 || n_att == 3) continue;
    // An attached corner of a mixed face has a free neighbour: a contact point.
    for (int k = 0; k < 3; ++k) {
      const int i = mesh.F(f, k);
      if (!mesh.attached[i]) continue;
      contact[i] = 1;
      nL.row(i) += FN.row(f);
    }
  }
}

// Tangential velocity of a vertex relative to its solid (the part eq 2.1 keeps).
Vector3d tangential(const DropMesh &mesh, int i) {
  const Vector3d ns = mesh.solid_normal.row(i);
  const Vector3d w = Vector3d(mesh.vel.row(i)) - Vector3d(mesh.solid_velocity.row(i));
  return Vector3d(w - w.dot(ns) * ns);
}

// Sets the tangential relative velocity of attached vertex i to u_t and moves x
// by the change (v_new - v_old) dt, the rule eq 2.2 uses for a velocity change
// after the position update: u_t = 0 undoes this step's slide along the solid.
void set_tangential(DropMesh &mesh, int i, const Vector3d &u_t, double dt) {
  const Vector3d dv = u_t - tangential(mesh, i);
  mesh.vel.row(i) += dv;
  mesh.V.row(i) += dv * dt;
}

// The wetted patch inside a pinned contact line stays with it: when every contact
// point of a drop is inside the band, its other attached vertices are pinned too.
// Left to gravity, the patch slid under the pinned line and folded against its
// front. A drop whose line moves anywhere keeps its patch's own velocities (as
// without hysteresis): giving the patch the line's mean velocity instead folded
// fast-sliding drops (rain-on-glass) where the front outran the back.
void pin_wetted_patches(DropMesh &mesh, const ContactAngles &out, const std::vector<char> &contact,
                        const std::vector<char> &sliding, double theta_r, double theta_a, double dt) {
  const int n = mesh.n_vertices(), k = mesh.n_drops;
  std::vector<char> line(k, 0), moving(k, 0);  // drop has contact points / one outside the band
  for (size_t q = 0; q < out.vertex.size(); ++q) {
    const int d = mesh.drop_of_vertex[out.vertex[q]];
    if (d < 0 || d >= k) continue;
    line[d] = 1;
    if (out.theta[q] < theta_r || out.theta[q] > theta_a || sliding[out.vertex[q]]) moving[d] = 1;
  }
  for (int i = 0; i < n; ++i) {
    const int d = mesh.drop_of_vertex[i];
    if (!mesh.attached[i] || contact[i] || d < 0 || d >= k || !line[d] || moving[d]) continue;
    set_tangential(mesh, i, Vector3d::Zero(), dt);
  }
}

}  // namespace

ContactAngles contact_angle(DropMesh &mesh, double theta_r, double theta_a, double alpha, double dt, bool apply,
                            double pin_speed) {
  const int n = mesh.n_vertices();
  ContactAngles out;
  std::vector<char> sliding(n, 0);  // inside the band but faster than pin_speed
  RowMatX3d nL;
  std::vector<char> contact;
  liquid_normals(mesh, contact, nL);
  const bool hysteresis = theta_r < theta_a;
  for (int i = 0; i < n; ++i) {
    if (!contact[i]) continue;
    const Vector3d ns = mesh.solid_normal.row(i);
    Vector3d nl = nL.row(i);
    const double l = nl.norm();
    if (!(l > 0)) continue;
    nl /= l;
    const double theta = std::acos(std::clamp(ns.dot(nl), -1.0, 1.0));
    out.vertex.push_back(i);
    out.theta.push_back(theta);
    if (!apply) continue;
    // eq 2.8: no force inside the hysteresis band [θr, θa].
    double mag = 0;
    if (theta < theta_r) mag = alpha * (theta - theta_r);
    else if (theta > theta_a) mag = alpha * (theta - theta_a);
    if (mag == 0) {
      // Inside the band the contact line stays put (§2.3.3: "stable within the whole
      // hysteresis region", the drop at rest on the tilted glass of Fig 2.17). No
      // force is not enough for that: gravity reaches the contact point through its
      // velocity (§2.3.1 moves every vertex, eq 2.1 keeps the tangential part), and
      // with nothing against it the whole drop slid down the slope undeformed, its
      // angles never leaving the band. So the point is pinned: no velocity along
      // the solid, relative to it, and no slide this step.
      //
      // The pin holds a line at rest: a contact point already sliding faster than
      // pin_speed (a drop running down the glass) is not stopped by it. Stopping it
      // would undo a slide of |v_t| dt in one step (0.3 mm, two edges, at 300 mm/s)
      // while the free surface above moved on, and fold the mesh at the line.
      if (hysteresis) {
        if (tangential(mesh, i).norm() <= pin_speed) {
          set_tangential(mesh, i, Vector3d::Zero(), dt);
        } else {
          sliding[i] = 1;
          ++out.sliding;
        }
      }
      continue;
    }
    const Vector3d np = nl - nl.dot(ns) * ns;  // liquid normal projected on the solid
    const double lp = np.norm();
    // At θ = 0 or 180° the projection vanishes and has no direction: no force.
    if (!(lp > 1e-9)) continue;
    const Vector3d f = mag * np / lp;
    mesh.vel.row(i) += f * dt;
    mesh.V.row(i) += f * dt * dt;
  }
  if (apply && hysteresis && mesh.n_drops > 0) pin_wetted_patches(mesh, out, contact, sliding, theta_r, theta_a, dt);
  return out;
}

}  // namespace drops
