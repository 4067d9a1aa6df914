// Quasi-static equilibrium of the thermoforming sheet for one load step
// (thesis §4.3.2): see sheet/quasistatic_forming_step.h.
#include "sheet/quasistatic_forming_step.h"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>

#include <chrono>
#include <string>
#include <vector>

#include "sheet/bending_hinges.h"

namespace sheet {

namespace {

using SpMatR = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;
using SpMatC = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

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

// 3x3 block-Jacobi preconditioner for Eigen's CG: one block per vertex. The
// contact and pressure terms couple a vertex's x, y, z strongly, which plain
// diagonal scaling ignores.
class BlockJacobi3 {
 public:
  typedef double Scalar;
  typedef Eigen::Matrix<double, Eigen::Dynamic, 1> Vector;
  BlockJacobi3() = default;
  template <typename MatType>
  explicit BlockJacobi3(const MatType &A) { compute(A); }
  template <typename MatType>
  BlockJacobi3 &analyzePattern(const MatType &) { return *this; }
  template <typename MatType>
  BlockJacobi3 &factorize(const MatType &A) { return compute(A); }
  template <typename MatType>
  BlockJacobi3 &compute(const MatType &A) {
    const Eigen::Index nb = A.rows() / 3;
    inv_.resize(nb);
    for (Eigen::Index k = 0; k < nb; ++k) {
      Eigen::Matrix3d B;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) B(r, c) = A.coeff(3 * k + r, 3 * k + c);
      Eigen::LLT<Eigen::Matrix3d> llt(B);
      if (llt.info() == Eigen::Success) inv_[k] = llt.solve(Eigen::Matrix3d::Identity());
      else inv_[k] = B.diagonal().cwiseMax(1e-300).cwiseInverse().asDiagonal();
    }
    ok_ = true;
    return *this;
  }
  template <typename Rhs>
  Vector solve(const Rhs &b) const {
    Vector x(b.size());
    for (size_t k = 0; k < inv_.size(); ++k) x.segment<3>(3 * k) = inv_[k] * b.template segment<3>(3 * k);
    return x;
  }
  Eigen::ComputationInfo info() const { return ok_ ? Eigen::Success : Eigen::NumericalIssue; }
  Eigen::Index rows() const { return 3 * (Eigen::Index)inv_.size(); }
  Eigen::Index cols() const { return rows(); }

 private:
  std::vector<Eigen::Matrix3d, Eigen::aligned_allocator<Eigen::Matrix3d>> inv_;
  bool ok_ = false;
};

struct Assembly {
  // free-vertex numbering and the CSR pattern of the free-DOF Hessian
  std::vector<int> free_id;   // vertex -> free index or -1
  std::vector<int> free_vtx;  // free index -> vertex
  SpMatR H;
  std::vector<int> face_slot; // (m, 3, 3, 3): value offset of row r of block (a,b), -1 if not free
  std::vector<int> diag_slot; // (nf, 3): offset of the diagonal block's row r, column 0
  std::vector<int> hinge_slot; // (nh, 4, 4, 3) like face_slot, for bending hinges
};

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

// Total potential at x; with g != nullptr also its gradient over all vertices
// (3n), with hess also fills A.H's values (free DOFs only).
EvalOut evaluate(const Problem &P, const std::vector<double> &x, std::vector<double> *g, Assembly *A,
                 std::vector<double> &elem_g, std::vector<double> &elem_h) {
  EvalOut out;
  const bool want_g = g != nullptr, want_h = A != nullptr;
  if (want_g) {
    elem_g.resize((size_t)P.m * 9);
  }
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
  out.membrane = e_mem;
  out.pressure = e_p;
  if (want_g) {
    g->assign((size_t)3 * P.n, 0.0);
    scatter_gradient<3>(P.faces, P.m, elem_g, *g);
  }
  if (want_h) {
    double *val = A->H.valuePtr();
    std::fill(val, val + A->H.nonZeros(), 0.0);
    scatter_hessian<3>(P.m, elem_h, A->face_slot, val);
  }
  // bending hinges
  double e_b = 0.0;
  if (P.nh > 0) {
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
  }
  out.membrane += e_b;
  // per-vertex terms: contact and friction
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
      if (contact_on) {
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
      }
      if (friction_on && P.fric_lambda[v] > 0.0) {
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
      if (want_g)
        for (int r = 0; r < 3; ++r) (*g)[3 * v + r] += gv[r];
      if (want_h) {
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
  out.energy = e_mem + e_b + e_p + e_c + e_f;
  return out;
}

double free_inf_norm(const std::vector<double> &g, const Assembly &A, int *worst = nullptr) {
  double m = 0.0;
  for (int v : A.free_vtx)
    for (int r = 0; r < 3; ++r)
      if (std::abs(g[3 * v + r]) > m) {
        m = std::abs(g[3 * v + r]);
        if (worst) *worst = v;
      }
  return m;
}

NewtonInfo newton(const Problem &P, std::vector<double> &x) {
  using clock = std::chrono::steady_clock;
  auto secs = [](clock::time_point a, clock::time_point b) { return std::chrono::duration<double>(b - a).count(); };
  NewtonInfo info;
  Assembly A;
  build_pattern(P, A);
  const int nf = (int)A.free_vtx.size();
  if (nf == 0) {
    info.converged = true;
    info.reason = "no free vertices";
    return info;
  }
  std::vector<double> g, g_trial, elem_g, elem_h, x_trial;
  Eigen::SimplicialLDLT<SpMatC, Eigen::Lower, Eigen::AMDOrdering<int>> ldlt;
  bool ldlt_analysed = false;
  Eigen::VectorXd rhs(3 * nf), dx(3 * nf);
  double reg = 0.0;
  for (int it = 0; it <= P.s.max_iterations; ++it) {
    auto t0 = clock::now();
    const bool last = it == P.s.max_iterations;
    EvalOut ev = evaluate(P, x, &g, last ? nullptr : &A, elem_g, elem_h);
    auto t1 = clock::now();
    info.time_assemble += secs(t0, t1);
    double gn = free_inf_norm(g, A, &info.worst_vertex);
    if (!std::isfinite(gn) || !std::isfinite(ev.energy)) {
      info.reason = "non-finite energy or force";
      info.grad_norm = gn;
      return info;
    }
    if (it == 0) info.grad_norm_initial = gn;
    info.residuals.push_back(gn);
    info.grad_norm = gn;
    info.energy = ev.energy;
    info.energy_membrane = ev.membrane;
    info.energy_contact = ev.contact;
    info.energy_friction = ev.friction;
    info.energy_pressure = ev.pressure;
    info.contacts = ev.contacts;
    info.iterations = it;
    double target = std::max(P.s.atol, P.s.rtol * info.grad_norm_initial);
    if (gn <= target) {
      info.converged = true;
      info.reason = "residual below tolerance";
      return info;
    }
    if (last) break;
    for (int k = 0; k < nf; ++k)
      for (int r = 0; r < 3; ++r) rhs[3 * k + r] = -g[3 * A.free_vtx[k] + r];
    // a small Tikhonov shift keeps the factorisation defined where the sheet
    // has no stiffness at all (flat, unstressed regions); raised on failure
    double diag_mean = 0.0;
    for (int k = 0; k < 3 * nf; ++k) diag_mean += A.H.coeff(k, k);
    diag_mean /= 3 * nf;
    double shift = std::max(reg, 1e-10 * diag_mean);
    bool solved = false;
    for (int attempt = 0; attempt < 6 && !solved; ++attempt) {
      SpMatR Hs = A.H;
      for (int k = 0; k < 3 * nf; ++k) Hs.coeffRef(k, k) += shift;
      if (P.s.linear_solver == "ldlt") {
        SpMatC Hc = Hs;  // symmetric: same values, column-major storage for the factorisation
        if (!ldlt_analysed) { ldlt.analyzePattern(Hc); ldlt_analysed = true; }
        ldlt.factorize(Hc);
        if (ldlt.info() == Eigen::Success && (ldlt.vectorD().array() > 0).all()) {
          dx = ldlt.solve(rhs);
          solved = dx.allFinite();
        }
      } else {
        double eta = std::min(P.s.cg_tolerance, std::max(1e-8, std::sqrt(gn / std::max(info.grad_norm_initial, 1e-300))));
        if (P.s.linear_solver == "cg_ic") {
          SpMatC Hc = Hs;
          Eigen::ConjugateGradient<SpMatC, Eigen::Lower | Eigen::Upper, Eigen::IncompleteCholesky<double, Eigen::Lower, Eigen::AMDOrdering<int>>> cg;
          cg.setTolerance(eta);
          cg.setMaxIterations(P.s.cg_max_iterations);
          cg.compute(Hc);
          if (cg.info() == Eigen::Success) {
            dx = cg.solve(rhs);
            info.linear_iterations += (int)cg.iterations();
            solved = dx.allFinite() && cg.info() != Eigen::NumericalIssue;
          }
        } else {
          Eigen::ConjugateGradient<SpMatR, Eigen::Lower | Eigen::Upper, BlockJacobi3> cg;
          cg.setTolerance(eta);
          cg.setMaxIterations(P.s.cg_max_iterations);
          cg.compute(Hs);
          dx = cg.solve(rhs);
          info.linear_iterations += (int)cg.iterations();
          solved = dx.allFinite() && cg.info() != Eigen::NumericalIssue;
        }
      }
      if (!solved) {
        shift = std::max(shift * 100.0, 1e-6 * diag_mean);
        ++info.regularisations;
      }
    }
    auto t2 = clock::now();
    info.time_solve += secs(t1, t2);
    if (!solved) {
      info.reason = "linear solve failed";
      return info;
    }
    reg = 0.0;
    double slope = -rhs.dot(dx);  // g . dx
    if (!(slope < 0)) {           // not a descent direction: fall back to steepest descent
      dx = rhs / std::max(diag_mean, 1e-300);
      slope = -rhs.dot(dx);
    }
    double alpha = 1.0;
    if (P.s.max_step > 0) {
      double mx = 0.0;
      for (int k = 0; k < nf; ++k) mx = std::max(mx, dx.segment<3>(3 * k).norm());
      if (mx > P.s.max_step) alpha = P.s.max_step / mx;
    }
    bool accepted = false, stalled = false;
    for (int ls = 0; ls < 40; ++ls) {
      x_trial = x;
      for (int k = 0; k < nf; ++k)
        for (int r = 0; r < 3; ++r) x_trial[3 * A.free_vtx[k] + r] += alpha * dx[3 * k + r];
      EvalOut et = evaluate(P, x_trial, nullptr, nullptr, elem_g, elem_h);
      if (std::isfinite(et.energy) && et.energy <= ev.energy + 1e-4 * alpha * slope) {
        accepted = true;
        // the energy no longer resolves the step (round-off of a sum of large
        // terms): further iterations cannot make progress
        stalled = std::abs(et.energy - ev.energy) <= 1e-14 * (std::abs(ev.energy) + 1.0) && alpha < 1e-3;
        break;
      }
      alpha *= 0.5;
      ++info.line_search_backtracks;
    }
    info.time_line_search += secs(t2, clock::now());
    if (!accepted || stalled) {
      // the energy cannot decrease any further at machine precision: this is
      // convergence if the residual already fell by 10^3, else a stall
      if (accepted) x.swap(x_trial);
      info.converged = gn <= std::max(P.s.stall_rtol * info.grad_norm_initial, 10.0 * P.s.atol);
      info.reason = info.converged ? "converged to round-off" : "line search stalled";
      return info;
    }
    x.swap(x_trial);
  }
  info.reason = "iteration limit";
  return info;
}

}  // namespace

EvalOut forming_potential(const Problem &P, const std::vector<double> &x, std::vector<double> *g) {
  std::vector<double> eg, eh;
  return evaluate(P, x, g, nullptr, eg, eh);
}

NewtonInfo solve_load_step(const Problem &P, std::vector<double> &x) { return newton(P, x); }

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
