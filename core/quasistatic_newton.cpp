// Quasi-static equilibrium of the thermoforming sheet for one load step
// (thesis §4.3.2): Newton's method on the total potential
//
//   Pi(x) = sum_t A0 Psi(Fe)                         membrane, eq 4.1-4.2
//         + sum_v 1/2 k_r M_v (h0/2 - d(x_v))^2_+    mold contact, eq 4.8
//         + sum_v mu lambda_v f0(|u_t,v|)            Coulomb friction, eq 4.9
//         + p sum_t w_t V_t(x; x_start)                 air pressure, eq 4.10
//
// with a backtracking (Armijo) line search, each linear solve by conjugate
// gradients or a sparse LDL^T factorisation (both kept: the faster one is
// chosen by measurement, see benchmarks/). Fp is frozen within the step; the
// plastic update runs after it (sheet_membrane.cpp).
//
// Friction: eq 4.9 caps the tangential force at mu |f_r| and cancels it below
// the cap (stick). Written as a potential with the normal force lambda and the
// normal lagged at the step start and the tangential slip u_t measured from the
// step start, smoothed below a slip of eps (IPC's f0 mollifier), it becomes part
// of the same minimisation: below eps the force is -f_t (stick), above it has
// magnitude mu lambda (slide).
//
// Pressure: f = -p A n per triangle, split over its 3 vertices (eq 4.10). With
// V_t the signed volume of the prism a triangle sweeps from its position at the
// solve's start (closed by its three side walls, each split along a canonical
// diagonal so the walls of a shared edge cancel), f is the gradient of
// p sum_t w_t V_t: over a patch of loaded triangles only the walls on the
// patch's rim remain, so a per-triangle load weight w_t (0 or 1) keeps the
// pressure a potential the line search can use. With every w_t = 1 the sum is
// the volume under the sheet (its clamped rim does not move) up to a constant.
// w_t = 0 marks a triangle inside a fold (sheet_forming.py): the sheet has no
// self-contact (thesis §4.7), and a folded-over layer, sandwiched between two
// layers of sheet, carries no air pressure.
#include "bindings.h"
#include "sdf_grid.h"
#include "sheet_membrane.h"
#include "sheet_bending.h"
#include "ndarray_args.h"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <string>
#include <vector>

using namespace membrane;

namespace {

using SpMatR = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;
using SpMatC = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

struct NewtonSettings {
  int max_iterations = 50;
  double rtol = 1e-6;          // on ||g||_inf relative to the first iteration's
  double atol = 1e-9;          // absolute floor on ||g||_inf, N
  double stall_rtol = 1e-3;    // a stalled line search counts as converged below this relative residual
  std::string linear_solver = "ldlt";  // "ldlt" | "cg" | "cg_ic"
  double cg_tolerance = 1e-1;  // loosest relative residual of an inexact Newton step (measured: 0.1 beats 0.01)
  int cg_max_iterations = 2000;
  double max_step = 0.0;       // cap on one iteration's vertex displacement (mm); 0: none
  // contact (eq 4.8)
  double contact_stiffness = 0.0;  // k_r, N/mm^3; 0 switches contact off
  double contact_offset = 0.5;     // h0/2, mm
  int sdf_order = 1;               // 1 trilinear (thesis), 3 Catmull-Rom tricubic (C1)
  bool bed_contact = false;        // the bed z = bed_z as a second, analytic contact plane
  double bed_z = 0.0;
  // friction (eq 4.9)
  double friction_mu = 0.0;
  double friction_eps = 1e-2;      // slip (mm) below which the contact sticks
  // pressure (eq 4.10)
  double pressure = 0.0;           // N/mm^2, positive pushes along -n
};

struct Problem {
  int n = 0, m = 0;
  const double *x0 = nullptr;
  const int *faces = nullptr;
  const double *B = nullptr;  // (m,2,2) row-major
  const double *area0 = nullptr;
  const bool *fixed = nullptr;
  Material mat;
  SdfGridView sdf;
  const double *vertex_area = nullptr;   // (n,) lumped one-ring area / 3 (M in eq 4.8)
  const double *fric_lambda = nullptr;   // (n,) lagged normal force magnitude
  const double *fric_normal = nullptr;   // (n,3) lagged unit normal
  const double *fric_anchor = nullptr;   // (n,3) position at the step start
  const double *pressure_weight = nullptr;  // (m,) w_t of the pressure load; null: all 1
  int nh = 0;                            // bending hinges (sheet_bending.h)
  const int *hinges = nullptr;           // (nh,4): edge a-b, opposite c and d
  const double *hinge_k = nullptr;       // (nh,) k_e, N mm
  NewtonSettings s;
};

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

struct EvalOut {
  double energy = 0.0;
  double membrane = 0.0, contact = 0.0, friction = 0.0, pressure = 0.0;
  int contacts = 0;
};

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
      bending::Vec12 g12;
      bending::Mat12 h12;
      e_b += bending::hinge_energy_grad_hess(vtx(x, q[0]), vtx(x, q[1]), vtx(x, q[2]), vtx(x, q[3]), P.hinge_k[h],
                                             want_g ? &g12 : nullptr, want_h ? &h12 : nullptr);
      if (want_g) { Eigen::Map<bending::Vec12> dst(&hg[(size_t)h * 12]); dst = g12; }
      if (want_h) { Eigen::Map<bending::Mat12> dst(&hh[(size_t)h * 144]); dst = h12; }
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

struct NewtonInfo {
  bool converged = false;
  int iterations = 0;
  int linear_iterations = 0;
  int line_search_backtracks = 0;
  int regularisations = 0;
  double grad_norm_initial = 0.0;
  double grad_norm = 0.0;
  double energy = 0.0;
  double energy_membrane = 0.0, energy_contact = 0.0, energy_friction = 0.0, energy_pressure = 0.0;
  int contacts = 0;
  double time_assemble = 0.0, time_solve = 0.0, time_line_search = 0.0;
  std::vector<double> residuals;
  std::string reason;
  int worst_vertex = -1;  // where the residual is largest (diagnostics)
};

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

template <typename T, int D>
using Arr = nb::ndarray<const T, nb::ndim<D>, nb::c_contig, nb::device::cpu>;

nb::dict info_dict(const NewtonInfo &in) {
  nb::dict d;
  d["converged"] = in.converged;
  d["iterations"] = in.iterations;
  d["linear_iterations"] = in.linear_iterations;
  d["line_search_backtracks"] = in.line_search_backtracks;
  d["regularisations"] = in.regularisations;
  d["grad_norm_initial"] = in.grad_norm_initial;
  d["grad_norm"] = in.grad_norm;
  d["energy"] = in.energy;
  d["energy_membrane"] = in.energy_membrane;
  d["energy_contact"] = in.energy_contact;
  d["energy_friction"] = in.energy_friction;
  d["energy_pressure"] = in.energy_pressure;
  d["contacts"] = in.contacts;
  d["time_assemble_s"] = in.time_assemble;
  d["time_solve_s"] = in.time_solve;
  d["time_line_search_s"] = in.time_line_search;
  d["residuals"] = in.residuals;
  d["reason"] = in.reason;
  d["worst_vertex"] = in.worst_vertex;
  return d;
}


// A (n,3) numpy array owning a copy of a flat 3n vector.
nb::ndarray<nb::numpy, double, nb::ndim<2>> numpy_n3(const std::vector<double> &v) {
  double *out = new double[v.size()];
  std::copy(v.begin(), v.end(), out);
  nb::capsule owner(out, [](void *p) noexcept { delete[] (double *)p; });
  return nb::ndarray<nb::numpy, double, nb::ndim<2>>(out, {v.size() / 3, 3}, owner);
}

Problem make_problem(const Arr<double, 2> &x, const Arr<int, 2> &faces, const Arr<double, 3> &B,
                     const Arr<double, 1> &area0, const Arr<bool, 1> &fixed, double ks, double nu,
                     const Arr<double, 1> &vertex_area, const Arr<double, 3> &sdf_values,
                     const Arr<double, 1> &sdf_origin, double sdf_h, const Arr<double, 1> &fric_lambda,
                     const Arr<double, 2> &fric_normal, const Arr<double, 2> &fric_anchor,
                     const Arr<int, 2> &hinges, const Arr<double, 1> &hinge_k,
                     const Arr<double, 1> &pressure_weight, const NewtonSettings &settings) {
  Problem P;
  P.n = (int)x.shape(0);
  P.m = (int)faces.shape(0);
  if (x.shape(1) != 3 || faces.shape(1) != 3 || B.shape(0) != (size_t)P.m || B.shape(1) != 2 || B.shape(2) != 2 ||
      area0.shape(0) != (size_t)P.m || fixed.shape(0) != (size_t)P.n || vertex_area.shape(0) != (size_t)P.n)
    throw std::invalid_argument("sheet_equilibrium: array shapes do not match (n,3) x, (m,3) faces");
  P.x0 = x.data();
  P.faces = faces.data();
  P.B = B.data();
  P.area0 = area0.data();
  P.fixed = fixed.data();
  P.mat.ks = ks;
  P.mat.nu = nu;
  P.vertex_area = vertex_area.data();
  if (sdf_values.size() > 0) {
    P.sdf.values = sdf_values.data();
    P.sdf.nz = (int)sdf_values.shape(0);
    P.sdf.ny = (int)sdf_values.shape(1);
    P.sdf.nx = (int)sdf_values.shape(2);
    P.sdf.origin = Eigen::Vector3d(sdf_origin.data()[0], sdf_origin.data()[1], sdf_origin.data()[2]);
    P.sdf.h = sdf_h;
  }
  if (fric_lambda.size() == (size_t)P.n && fric_normal.size() == (size_t)3 * P.n &&
      fric_anchor.size() == (size_t)3 * P.n) {
    P.fric_lambda = fric_lambda.data();
    P.fric_normal = fric_normal.data();
    P.fric_anchor = fric_anchor.data();
  }
  if (hinges.size() > 0) {
    if (hinges.shape(1) != 4 || hinge_k.shape(0) != hinges.shape(0))
      throw std::invalid_argument("sheet_equilibrium: hinges (k,4) and hinge_stiffness (k,)");
    P.nh = (int)hinges.shape(0);
    P.hinges = hinges.data();
    P.hinge_k = hinge_k.data();
  }
  if (pressure_weight.size() > 0) {
    if (pressure_weight.shape(0) != (size_t)P.m)
      throw std::invalid_argument("sheet_equilibrium: pressure_weight must be (m,) or empty");
    P.pressure_weight = pressure_weight.data();
  }
  P.s = settings;
  P.sdf.order = settings.sdf_order == 3 ? 3 : 1;
  return P;
}

}  // namespace

// The arguments of sheet_equilibrium and sheet_energy (one problem, two uses).
#define SHEET_PROBLEM_ARGS                                                                                     \
  nb::arg("x"), nb::arg("faces"), nb::arg("B"), nb::arg("area0"), nb::arg("fixed"), nb::arg("ks"), nb::arg("nu"), \
      nb::arg("vertex_area"), nb::arg("sdf_values"), nb::arg("sdf_origin"), nb::arg("sdf_h"),                   \
      nb::arg("friction_lambda"), nb::arg("friction_normal"), nb::arg("friction_anchor"), nb::arg("hinges"),    \
      nb::arg("hinge_stiffness"), nb::arg("pressure_weight"), nb::arg("settings")

void bind_quasistatic(nb::module_ &m) {
  nb::class_<NewtonSettings>(m, "NewtonSettings", "Settings of one quasi-static Newton solve (units mm, N).")
      .def(nb::init<>())
      .def_rw("max_iterations", &NewtonSettings::max_iterations)
      .def_rw("rtol", &NewtonSettings::rtol)
      .def_rw("atol", &NewtonSettings::atol)
      .def_rw("stall_rtol", &NewtonSettings::stall_rtol)
      .def_rw("linear_solver", &NewtonSettings::linear_solver)
      .def_rw("cg_tolerance", &NewtonSettings::cg_tolerance)
      .def_rw("cg_max_iterations", &NewtonSettings::cg_max_iterations)
      .def_rw("max_step", &NewtonSettings::max_step)
      .def_rw("contact_stiffness", &NewtonSettings::contact_stiffness)
      .def_rw("contact_offset", &NewtonSettings::contact_offset)
      .def_rw("sdf_order", &NewtonSettings::sdf_order)
      .def_rw("bed_contact", &NewtonSettings::bed_contact)
      .def_rw("bed_z", &NewtonSettings::bed_z)
      .def_rw("friction_mu", &NewtonSettings::friction_mu)
      .def_rw("friction_eps", &NewtonSettings::friction_eps)
      .def_rw("pressure", &NewtonSettings::pressure);

  m.def(
      "sheet_equilibrium",
      [](Arr<double, 2> x, Arr<int, 2> faces, Arr<double, 3> B, Arr<double, 1> area0, Arr<bool, 1> fixed,
         double ks, double nu, Arr<double, 1> vertex_area, Arr<double, 3> sdf_values, Arr<double, 1> sdf_origin,
         double sdf_h, Arr<double, 1> fric_lambda, Arr<double, 2> fric_normal, Arr<double, 2> fric_anchor,
         Arr<int, 2> hinges, Arr<double, 1> hinge_k, Arr<double, 1> pressure_weight,
         const NewtonSettings &settings) {
        Problem P = make_problem(x, faces, B, area0, fixed, ks, nu, vertex_area, sdf_values, sdf_origin, sdf_h,
                                 fric_lambda, fric_normal, fric_anchor, hinges, hinge_k, pressure_weight, settings);
        std::vector<double> xs(x.data(), x.data() + 3 * (size_t)P.n);
        NewtonInfo info;
        {
          nb::gil_scoped_release release;
          info = newton(P, xs);
        }
        return nb::make_tuple(numpy_n3(xs), info_dict(info));
      },
      SHEET_PROBLEM_ARGS,
      "Quasi-static equilibrium of the sheet for one load step (thesis §4.3.2).\n\n"
      "x (n,3) mm start positions (fixed vertices stay where they are); faces (m,3) int32;\n"
      "B (m,2,2) = Dm^-1 Fp^-1 per triangle; area0 (m,) rest areas mm^2; fixed (n,) bool;\n"
      "ks = Y h0/(1-nu^2) N/mm; vertex_area (n,) the M of eq 4.8 (mm^2);\n"
      "sdf_values (nz,ny,nx) signed distance samples (empty: no contact), sdf_origin (3,), sdf_h mm;\n"
      "friction_lambda (n,), friction_normal (n,3), friction_anchor (n,3): the lagged normal force,\n"
      "contact normal and step-start position for eq 4.9 (empty arrays: no friction);\n"
      "hinges (k,4), hinge_stiffness (k,) bending (empty: none); pressure_weight (m,) the load\n"
      "weight w_t of each triangle's pressure, 0 or 1 (empty: all 1).\n"
      "Returns (x_new (n,3), info dict: converged, iterations, residuals, energy terms, timings).");

  m.def(
      "sheet_energy",
      [](Arr<double, 2> x, Arr<int, 2> faces, Arr<double, 3> B, Arr<double, 1> area0, Arr<bool, 1> fixed,
         double ks, double nu, Arr<double, 1> vertex_area, Arr<double, 3> sdf_values, Arr<double, 1> sdf_origin,
         double sdf_h, Arr<double, 1> fric_lambda, Arr<double, 2> fric_normal, Arr<double, 2> fric_anchor,
         Arr<int, 2> hinges, Arr<double, 1> hinge_k, Arr<double, 1> pressure_weight,
         const NewtonSettings &settings, Arr<double, 2> x_start) {
        Problem P = make_problem(x, faces, B, area0, fixed, ks, nu, vertex_area, sdf_values, sdf_origin, sdf_h,
                                 fric_lambda, fric_normal, fric_anchor, hinges, hinge_k, pressure_weight, settings);
        if (x_start.size() > 0) {
          if (x_start.shape(0) != (size_t)P.n || x_start.shape(1) != 3)
            throw std::invalid_argument("sheet_energy: x_start must be (n,3) or empty");
          P.x0 = x_start.data();
        }
        std::vector<double> xs(x.data(), x.data() + 3 * (size_t)P.n), g, eg, eh;
        EvalOut ev = evaluate(P, xs, &g, nullptr, eg, eh);
        return nb::make_tuple(ev.energy, numpy_n3(g));
      },
      SHEET_PROBLEM_ARGS, nb::arg("x_start"),
      "Total potential Pi(x) (N mm) and its gradient (n,3) over all vertices, same arguments as\n"
      "sheet_equilibrium plus x_start (n,3), the solve's start that the pressure's swept volume\n"
      "is measured from (empty: x itself): for tests and diagnostics.");

  m.def(
      "swept_volume",
      [](nb::handle faces_, nb::handle a_, nb::handle b_) {
        const auto F = fabsim_args::array_arg<int32_t>(faces_, "faces", {-1, 3});
        const auto A = fabsim_args::array_arg<double>(a_, "a", {-1, 3});
        const auto Bx = fabsim_args::array_arg<double>(b_, "b", {-1, 3});
        if (A.shape(0) != Bx.shape(0)) throw std::invalid_argument("swept_volume: a and b must both be (n,3)");
        const size_t m = F.shape(0), n = A.shape(0);
        for (size_t k = 0; k < 3 * m; ++k)
          if (F.data()[k] < 0 || (size_t)F.data()[k] >= n) throw std::invalid_argument("swept_volume: face index out of range");
        double v = 0.0;
        {
          nb::gil_scoped_release release;
          const double *b = Bx.data();
#pragma omp parallel for reduction(+ : v) schedule(static)
          for (long t = 0; t < (long)m; ++t) {
            const int *f = F.data() + 3 * t;
            const double *a = A.data();
            const Eigen::Vector3d a0(a[3 * f[0]], a[3 * f[0] + 1], a[3 * f[0] + 2]);
            const Eigen::Vector3d a1(a[3 * f[1]], a[3 * f[1] + 1], a[3 * f[1] + 2]);
            const Eigen::Vector3d a2(a[3 * f[2]], a[3 * f[2] + 1], a[3 * f[2] + 2]);
            const Eigen::Vector3d b0(b[3 * f[0]], b[3 * f[0] + 1], b[3 * f[0] + 2]);
            const Eigen::Vector3d b1(b[3 * f[1]], b[3 * f[1] + 1], b[3 * f[1] + 2]);
            const Eigen::Vector3d b2(b[3 * f[2]], b[3 * f[2] + 1], b[3 * f[2] + 2]);
            // the closed prism: top minus the bottom swept_prism_volume leaves out
            v += swept_prism_volume(A.data(), f, b0, b1, b2, nullptr) - triple(a0, a1, a2) / 6.0;
          }
        }
        return v;
      },
      nb::arg("faces"), nb::arg("a"), nb::arg("b"),
      "Signed volume swept by the triangles faces (m,3) int32 moving from positions a (n,3)\n"
      "to b (n,3), mm^3: the sum of each triangle's closed prism (the pressure potential's\n"
      "construction; shared side walls cancel). Negative when the triangles move against\n"
      "their normals.");
}
