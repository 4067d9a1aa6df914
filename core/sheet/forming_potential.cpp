// The total potential Π of one load step (sheet/forming_potential.h).
#include "sheet/forming_potential.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "sheet/bending_hinges.h"

namespace sheet {

namespace {

inline Eigen::Vector3d vtx(const std::vector<double> &x, int i) {
  return Eigen::Vector3d(x[3 * i], x[3 * i + 1], x[3 * i + 2]);
}

inline Mat22 Bmat(const Problem &P, int t) {
  Mat22 B;
  B << P.B[4 * t], P.B[4 * t + 1], P.B[4 * t + 2], P.B[4 * t + 3];
  return B;
}

// IPC's C1 mollifier of |u| (Li et al. 2020): f0 and its derivatives.
inline void friction_f(double s, double eps, double *f0, double *f1_over_s, double *f2) {
  if (s >= eps) {
    *f0 = s;
    *f1_over_s = 1.0 / s;
    *f2 = 0.0;
  } else {
    *f0 = -s * s * s / (3 * eps * eps) + s * s / eps + eps / 3;
    *f1_over_s = -s / (eps * eps) + 2.0 / eps;
    *f2 = -2.0 * s / (eps * eps) + 2.0 / eps;
  }
}



// Add per-element gradients (elements of K vertices, K*3 entries each) into
// the global gradient, and per-element Hessians (column-major (3K)^2) into the
// CSR values through the element's precomputed slots (K*K*3 per element).
template <int K>
void scatter_gradient(const int *elem_vertices, int n_elem, const std::vector<double> &eg, std::vector<double> &g) {
  for (int e = 0; e < n_elem; ++e)
    for (int a = 0; a < K; ++a) {
      int v = elem_vertices[K * e + a];
      for (int r = 0; r < 3; ++r) g[3 * v + r] += eg[(size_t)e * 3 * K + 3 * a + r];
    }
}

template <int K>
void scatter_hessian(int n_elem, const std::vector<double> &eh, const std::vector<int> &slots, double *val) {
  constexpr int D = 3 * K;
  for (int e = 0; e < n_elem; ++e) {
    const double *he = &eh[(size_t)e * D * D];
    for (int a = 0; a < K; ++a)
      for (int b = 0; b < K; ++b) {
        const int *sl = &slots[(size_t)e * K * K * 3 + (a * K + b) * 3];
        if (sl[0] < 0) continue;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) val[sl[r] + c] += he[(3 * b + c) * D + (3 * a + r)];
      }
  }
}

// Signed volume (1/6) sum p.(q x r) of the closed prism between a triangle at
// the solve's start (a, from x_start) and now (b0, b1, b2), without the
// constant bottom; gradient w.r.t. b in g (9). The side wall of edge i->j is
// split along the diagonal from b of the larger vertex index to a of the
// smaller, so the walls of the two triangles sharing an edge cancel exactly.
inline double triple(const Eigen::Vector3d &p, const Eigen::Vector3d &q, const Eigen::Vector3d &r) {
  return p.dot(q.cross(r));
}

double swept_prism_volume(const double *x_start, const int *f, const Eigen::Vector3d &b0, const Eigen::Vector3d &b1,
                          const Eigen::Vector3d &b2, Vec9 *g) {
  const Eigen::Vector3d *b[3] = {&b0, &b1, &b2};
  Eigen::Vector3d a[3];
  for (int k = 0; k < 3; ++k) a[k] = Eigen::Vector3d(x_start[3 * f[k]], x_start[3 * f[k] + 1], x_start[3 * f[k] + 2]);
  double v = triple(b0, b1, b2);
  if (g) {
    g->segment<3>(0) = b1.cross(b2);
    g->segment<3>(3) = b2.cross(b0);
    g->segment<3>(6) = b0.cross(b1);
  }
  for (int k = 0; k < 3; ++k) {
    const int i = k, j = (k + 1) % 3;
    const Eigen::Vector3d &bi = *b[i], &bj = *b[j], &ai = a[i], &aj = a[j];
    if (f[i] < f[j]) {  // wall (b_j, b_i, a_i, a_j) as (b_j, b_i, a_i) + (b_j, a_i, a_j)
      v += triple(bj, bi, ai) + triple(bj, ai, aj);
      if (g) {
        g->segment<3>(3 * j) += bi.cross(ai) + ai.cross(aj);
        g->segment<3>(3 * i) += ai.cross(bj);
      }
    } else {            // as (b_i, a_i, a_j) + (b_i, a_j, b_j)
      v += triple(bi, ai, aj) + triple(bi, aj, bj);
      if (g) {
        g->segment<3>(3 * i) += ai.cross(aj) + aj.cross(bj);
        g->segment<3>(3 * j) += bi.cross(aj);
      }
    }
  }
  if (g) *g /= 6.0;
  return v / 6.0;
}

// Membrane (eq 4.1-4.2) and pressure (eq 4.10) of every triangle: the
// energies, and each triangle's gradient (9) and Hessian (81) into elem_g,
// elem_h when asked for.
void triangle_terms(const Problem &P, const std::vector<double> &x, bool want_g, bool want_h,
                    std::vector<double> &elem_g, std::vector<double> &elem_h, double *membrane, double *pressure) {
  if (want_g) elem_g.resize((size_t)P.m * 9);
  if (want_h) elem_h.resize((size_t)P.m * 81);
  double e_mem = 0.0, e_p = 0.0;
#pragma omp parallel for reduction(+ : e_mem, e_p) schedule(static)
  for (int t = 0; t < P.m; ++t) {
    const int *f = P.faces + 3 * t;
    Eigen::Vector3d x0 = vtx(x, f[0]), x1 = vtx(x, f[1]), x2 = vtx(x, f[2]);
    Vec9 ge;
    Mat9 he;
    e_mem += element_energy_grad_hess(x0, x1, x2, Bmat(P, t), P.area0[t], P.mat, want_g ? &ge : nullptr,
                                      want_h ? &he : nullptr);
    const double w_p = P.pressure_weight ? P.pressure_weight[t] : 1.0;
    if (P.s.pressure != 0.0 && w_p != 0.0) {
      const double pw = P.s.pressure * w_p;
      Vec9 gp;
      e_p += pw * swept_prism_volume(P.x0, f, x0, x1, x2, want_g ? &gp : nullptr);
      if (want_g) ge += pw * gp;
    }
    if (want_g) { Eigen::Map<Vec9> dst(&elem_g[(size_t)t * 9]); dst = ge; }
    if (want_h) { Eigen::Map<Mat9> dst(&elem_h[(size_t)t * 81]); dst = he; }
  }
  *membrane = e_mem;
  *pressure = e_p;
}

// Bending of the hinges (sheet/bending_hinges.h), added into g and A's values.
double hinge_terms(const Problem &P, const std::vector<double> &x, std::vector<double> *g, Assembly *A) {
  const bool want_g = g != nullptr, want_h = A != nullptr;
  double e_b = 0.0;
  std::vector<double> hg(want_g ? (size_t)P.nh * 12 : 0), hh(want_h ? (size_t)P.nh * 144 : 0);
#pragma omp parallel for reduction(+ : e_b) schedule(static)
  for (int h = 0; h < P.nh; ++h) {
    const int *q = P.hinges + 4 * h;
    Vec12 g12;
    Mat12 h12;
    e_b += hinge_energy_grad_hess(vtx(x, q[0]), vtx(x, q[1]), vtx(x, q[2]), vtx(x, q[3]), P.hinge_k[h],
                                  want_g ? &g12 : nullptr, want_h ? &h12 : nullptr);
    if (want_g) { Eigen::Map<Vec12> dst(&hg[(size_t)h * 12]); dst = g12; }
    if (want_h) { Eigen::Map<Mat12> dst(&hh[(size_t)h * 144]); dst = h12; }
  }
  if (want_g) scatter_gradient<4>(P.hinges, P.nh, hg, *g);
  if (want_h) scatter_hessian<4>(P.nh, hh, A->hinge_slot, A->H.valuePtr());
  return e_b;
}

// Mold contact of vertex v at xv (eq 4.8), and the bed as a second plane:
// adds to the energy e_c, gradient gv and Hessian hv.
void contact_penalty(const Problem &P, int v, const Eigen::Vector3d &xv, double &e_c, int &ncontact,
                     Eigen::Vector3d &gv, Eigen::Matrix3d &hv) {
  Eigen::Vector3d gd;
  double d = P.sdf.eval(xv, &gd);
  double pen = P.s.contact_offset - d;
  double kM = P.s.contact_stiffness * P.vertex_area[v];
  if (pen > 0) {
    e_c += 0.5 * kM * pen * pen;
    gv += -kM * pen * gd;
    hv += kM * gd * gd.transpose();
    ++ncontact;
  }
  // the bed is a separate penalty, not min(mold, bed) in one field: the
  // sum stays C1 in the crease where the mold meets the bed
  double pen_b = P.s.contact_offset - (xv[2] - P.s.bed_z);
  if (P.s.bed_contact && pen_b > 0) {
    e_c += 0.5 * kM * pen_b * pen_b;
    gv[2] += -kM * pen_b;
    hv(2, 2) += kM;
    ++ncontact;
  }
  // the chamber's side walls: planes like the bed, so a strip pressed flat on
  // the bed between mold and clamp, compressed in its plane, cannot buckle out
  // under the clamp frame (seen on real molds: a vertex on the bed 6 mm outside)
  if (P.s.frame_half > 0.0)
    for (int axis = 0; axis < 2; ++axis) {
      const double pen_w = P.s.contact_offset - (P.s.frame_half - std::abs(xv[axis]));
      if (pen_w <= 0) continue;
      const double sgn = xv[axis] > 0 ? 1.0 : -1.0;
      e_c += 0.5 * kM * pen_w * pen_w;
      gv[axis] += kM * pen_w * sgn;
      hv(axis, axis) += kM;
      ++ncontact;
    }
}

// Coulomb friction of vertex v (eq 4.9) as the smoothed slip potential.
void friction_potential(const Problem &P, int v, const Eigen::Vector3d &xv, double &e_f, Eigen::Vector3d &gv,
                        Eigen::Matrix3d &hv) {
  Eigen::Vector3d nrm(P.fric_normal[3 * v], P.fric_normal[3 * v + 1], P.fric_normal[3 * v + 2]);
  Eigen::Vector3d anc(P.fric_anchor[3 * v], P.fric_anchor[3 * v + 1], P.fric_anchor[3 * v + 2]);
  Eigen::Matrix3d Pt = Eigen::Matrix3d::Identity() - nrm * nrm.transpose();
  Eigen::Vector3d u = Pt * (xv - anc);
  double s = u.norm(), f0, f1s, f2;
  friction_f(s, P.s.friction_eps, &f0, &f1s, &f2);
  double ml = P.s.friction_mu * P.fric_lambda[v];
  e_f += ml * f0;
  gv += ml * f1s * u;
  if (s > 1e-14) {
    Eigen::Vector3d uh = u / s;
    hv += ml * Pt * (f2 * uh * uh.transpose() + f1s * (Eigen::Matrix3d::Identity() - uh * uh.transpose())) * Pt;
  } else {
    hv += ml * f1s * Pt;
  }
}

// The per-vertex terms (contact, friction) of the free vertices.
void vertex_terms(const Problem &P, const std::vector<double> &x, std::vector<double> *g, Assembly *A,
                  EvalOut &out) {
  double e_c = 0.0, e_f = 0.0;
  int ncontact = 0;
  const bool contact_on = P.s.contact_stiffness > 0.0 && !P.sdf.empty();
  const bool friction_on = P.s.friction_mu > 0.0 && P.fric_lambda != nullptr;
  if (contact_on || friction_on) {
    for (int v = 0; v < P.n; ++v) {
      if (P.fixed[v]) continue;
      Eigen::Vector3d xv = vtx(x, v);
      Eigen::Vector3d gv = Eigen::Vector3d::Zero();
      Eigen::Matrix3d hv = Eigen::Matrix3d::Zero();
      if (contact_on) contact_penalty(P, v, xv, e_c, ncontact, gv, hv);
      if (friction_on && P.fric_lambda[v] > 0.0) friction_potential(P, v, xv, e_f, gv, hv);
      if (g)
        for (int r = 0; r < 3; ++r) (*g)[3 * v + r] += gv[r];
      if (A) {
        int k = A->free_id[v];
        double *val = A->H.valuePtr();
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) val[A->diag_slot[3 * k + r] + c] += hv(r, c);
      }
    }
  }
  out.contact = e_c;
  out.friction = e_f;
  out.contacts = ncontact;
}

}  // namespace

void build_pattern(const Problem &P, Assembly &A) {
  A.free_id.assign(P.n, -1);
  A.free_vtx.clear();
  for (int i = 0; i < P.n; ++i)
    if (!P.fixed[i]) { A.free_id[i] = (int)A.free_vtx.size(); A.free_vtx.push_back(i); }
  const int nf = (int)A.free_vtx.size();
  std::vector<Eigen::Triplet<double, int>> trip;
  trip.reserve((size_t)P.m * 81 + nf * 9);
  for (int k = 0; k < nf; ++k)
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) trip.emplace_back(3 * k + r, 3 * k + c, 0.0);
  for (int t = 0; t < P.m; ++t)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        int fa = A.free_id[P.faces[3 * t + a]], fb = A.free_id[P.faces[3 * t + b]];
        if (fa < 0 || fb < 0) continue;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) trip.emplace_back(3 * fa + r, 3 * fb + c, 0.0);
      }
  for (int h = 0; h < P.nh; ++h)  // the two opposite vertices of a hinge share no triangle
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < 4; ++b) {
        int fa = A.free_id[P.hinges[4 * h + a]], fb = A.free_id[P.hinges[4 * h + b]];
        if (fa < 0 || fb < 0) continue;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) trip.emplace_back(3 * fa + r, 3 * fb + c, 0.0);
      }
  A.H.resize(3 * nf, 3 * nf);
  A.H.setFromTriplets(trip.begin(), trip.end());
  A.H.makeCompressed();
  const int *outer = A.H.outerIndexPtr();
  const int *inner = A.H.innerIndexPtr();
  auto slot = [&](int row, int col) {
    const int *b = inner + outer[row], *e = inner + outer[row + 1];
    const int *p = std::lower_bound(b, e, col);
    return (int)(p - inner);
  };
  A.face_slot.assign((size_t)P.m * 27, -1);
  for (int t = 0; t < P.m; ++t)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        int fa = A.free_id[P.faces[3 * t + a]], fb = A.free_id[P.faces[3 * t + b]];
        if (fa < 0 || fb < 0) continue;
        for (int r = 0; r < 3; ++r) A.face_slot[(size_t)t * 27 + (a * 3 + b) * 3 + r] = slot(3 * fa + r, 3 * fb);
      }
  A.hinge_slot.assign((size_t)P.nh * 48, -1);
  for (int h = 0; h < P.nh; ++h)
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < 4; ++b) {
        int fa = A.free_id[P.hinges[4 * h + a]], fb = A.free_id[P.hinges[4 * h + b]];
        if (fa < 0 || fb < 0) continue;
        for (int r = 0; r < 3; ++r) A.hinge_slot[(size_t)h * 48 + (a * 4 + b) * 3 + r] = slot(3 * fa + r, 3 * fb);
      }
  A.diag_slot.resize((size_t)nf * 3);
  for (int k = 0; k < nf; ++k)
    for (int r = 0; r < 3; ++r) A.diag_slot[3 * k + r] = slot(3 * k + r, 3 * k);
}

EvalOut evaluate(const Problem &P, const std::vector<double> &x, std::vector<double> *g, Assembly *A,
                 std::vector<double> &elem_g, std::vector<double> &elem_h) {
  EvalOut out;
  double e_mem = 0.0, e_p = 0.0;
  triangle_terms(P, x, g != nullptr, A != nullptr, elem_g, elem_h, &e_mem, &e_p);
  out.membrane = e_mem;
  out.pressure = e_p;
  if (g) {
    g->assign((size_t)3 * P.n, 0.0);
    scatter_gradient<3>(P.faces, P.m, elem_g, *g);
  }
  if (A) {
    double *val = A->H.valuePtr();
    std::fill(val, val + A->H.nonZeros(), 0.0);
    scatter_hessian<3>(P.m, elem_h, A->face_slot, val);
  }
  const double e_b = P.nh > 0 ? hinge_terms(P, x, g, A) : 0.0;
  out.membrane += e_b;
  vertex_terms(P, x, g, A, out);
  out.energy = e_mem + e_b + e_p + out.contact + out.friction;
  return out;
}

double free_inf_norm(const std::vector<double> &g, const Assembly &A, int *worst) {
  double m = 0.0;
  for (int v : A.free_vtx)
    for (int r = 0; r < 3; ++r)
      if (std::abs(g[3 * v + r]) > m) {
        m = std::abs(g[3 * v + r]);
        if (worst) *worst = v;
      }
  return m;
}

EvalOut forming_potential(const Problem &P, const std::vector<double> &x, std::vector<double> *g) {
  std::vector<double> eg, eh;
  return evaluate(P, x, g, nullptr, eg, eh);
}

double swept_volume(const int *faces, long m, const double *a, const double *b) {
  double v = 0.0;
#pragma omp parallel for reduction(+ : v) schedule(static)
  for (long t = 0; t < m; ++t) {
    const int *f = faces + 3 * t;
    const Eigen::Vector3d a0(a[3 * f[0]], a[3 * f[0] + 1], a[3 * f[0] + 2]);
    const Eigen::Vector3d a1(a[3 * f[1]], a[3 * f[1] + 1], a[3 * f[1] + 2]);
    const Eigen::Vector3d a2(a[3 * f[2]], a[3 * f[2] + 1], a[3 * f[2] + 2]);
    const Eigen::Vector3d b0(b[3 * f[0]], b[3 * f[0] + 1], b[3 * f[0] + 2]);
    const Eigen::Vector3d b1(b[3 * f[1]], b[3 * f[1] + 1], b[3 * f[1] + 2]);
    const Eigen::Vector3d b2(b[3 * f[2]], b[3 * f[2] + 1], b[3 * f[2] + 2]);
    // the closed prism: top minus the bottom swept_prism_volume leaves out
    v += swept_prism_volume(a, f, b0, b1, b2, nullptr) - triple(a0, a1, a2) / 6.0;
  }
  return v;
}

}  // namespace sheet
