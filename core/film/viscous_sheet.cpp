// Nonlinear viscous sheet of the floating film (thesis §3.3.3, after Batty et
// al. 2012, "Discrete viscous sheets"): one implicit Euler step of
//
//     ρ u̇ + f_int(x) = 0                                          (eq 3.3)
//     W_m = Y h / (2(1-ν²)) ((1-ν) tr(ε²) + ν tr(ε)²)              (eq 3.4)
//     f_int = ∇_x ∫_Ω W_m dS                                        (eq 3.5)
//
// with ε the Green strain ½(FᵀF - I) of the step's deformation. Stokes-Rayleigh
// analogy: the rest state of the membrane is the film at the start of the step
// (a viscous sheet keeps no elastic memory), so W_m measures the strain *rate*
// times dt and Y plays the role of a viscosity over dt. Dirichlet data: the
// film on Γs moves with eq 3.1's velocity, the taped frame Γv stays.
//
// The step minimises the incremental potential over the displacement d = x - X
// (X the step's start positions):
//     Φ(d) = Σ_T A_T W_m(F_T) + Σ_i m_i |d_i - dt u0_i|² / (2 dt²)
// by Newton's method (solvers/newton_line_search.h) with per-triangle
// Hessians projected to positive semi-definite (so every Newton direction
// descends) and a backtracking line search on Φ. W_m is the StVK membrane
// energy of sheet/stvk_membrane.h with k = Y/(1-ν²) per unit thickness. Units: mm, s, N (Y in N/mm² = MPa, h in mm, energy in N·mm; the
// mass term is converted from kg·mm²/s² = 1e-3 N·mm).
#include "film/viscous_sheet.h"

#include <cmath>
#include <limits>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "sheet/stvk_membrane.h"
#include "solvers/newton_line_search.h"

namespace film {

namespace {

using SpMat = Eigen::SparseMatrix<double>;
using Mat2 = Eigen::Matrix2d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

struct Element {
  int v[3];
  Mat2 DmInv;     // inverse of the rest edge matrix [X1-X0, X2-X0]
  double area;    // rest area [mm²]
  double h;       // thickness [mm]
};

// F of element e for displacement d (2n).
inline Mat2 deformation(const Element &e, const double *X, const Eigen::VectorXd &d) {
  Mat2 Ds;
  for (int k = 0; k < 2; ++k) {
    const int a = e.v[k + 1], o = e.v[0];
    Ds(0, k) = (X[2 * a] + d[2 * a]) - (X[2 * o] + d[2 * o]);
    Ds(1, k) = (X[2 * a + 1] + d[2 * a + 1]) - (X[2 * o + 1] + d[2 * o + 1]);
  }
  return Ds * e.DmInv;
}

// dF/dx as a 4x6 matrix (vec(F) column-major: F00, F10, F01, F11; x: x0,y0,x1,y1,x2,y2).
Eigen::Matrix<double, 4, 6> dF_dx(const Mat2 &DmInv) {
  Eigen::Matrix<double, 4, 6> B = Eigen::Matrix<double, 4, 6>::Zero();
  // F = [x1-x0, x2-x0] DmInv:  F(r, c) = Σ_k (x_{k+1} - x_0)_r DmInv(k, c)
  for (int c = 0; c < 2; ++c)
    for (int r = 0; r < 2; ++r) {
      const int row = 2 * c + r;
      for (int k = 0; k < 2; ++k) {
        B(row, 2 * (k + 1) + r) += DmInv(k, c);
        B(row, r) -= DmInv(k, c);
      }
    }
  return B;
}

// The film's triangles with their rest data; the lumped mass per DOF over
// dt² (mass_w, N/mm) and which vertices any triangle uses. Throws on a bad
// face index, a zero-area triangle or a non-positive thickness.
void set_up_elements(const double *X, int n, const int32_t *F, int m, const double *h, double dt, double rho_kg_m3,
                     std::vector<Element> &els, Eigen::VectorXd &mass_w, std::vector<char> &used) {
  els.reserve(m);
  mass_w = Eigen::VectorXd::Zero(2 * n);
  used.assign(n, 0);
  const double rho = rho_kg_m3 * 1e-9;  // kg/mm³
  for (int f = 0; f < m; ++f) {
    Element e;
    for (int k = 0; k < 3; ++k) {
      e.v[k] = F[3 * f + k];
      if (e.v[k] < 0 || e.v[k] >= n) throw std::invalid_argument("viscous_sheet_step: face index out of range");
      used[e.v[k]] = 1;
    }
    Mat2 Dm;
    for (int k = 0; k < 2; ++k) {
      Dm(0, k) = X[2 * e.v[k + 1]] - X[2 * e.v[0]];
      Dm(1, k) = X[2 * e.v[k + 1] + 1] - X[2 * e.v[0] + 1];
    }
    const double det = Dm.determinant();
    const double scale = Dm.cwiseAbs().sum();
    if (!(std::abs(det) > 1e-14 * scale * scale))
      throw std::invalid_argument("viscous_sheet_step: triangle " + std::to_string(f) + " has zero area");
    e.DmInv = Dm.inverse();
    e.area = 0.5 * std::abs(det);
    e.h = h[f];
    if (!(e.h > 0) || !std::isfinite(e.h))
      throw std::invalid_argument("viscous_sheet_step: thickness must be positive and finite");
    els.push_back(e);
    // lumped mass, kg·mm²/s² -> N·mm: 1e-3
    const double mv = 1e-3 * rho * e.h * e.area / 3.0 / (dt * dt);
    for (int k = 0; k < 3; ++k) {
      mass_w[2 * e.v[k]] += mv;
      mass_w[2 * e.v[k] + 1] += mv;
    }
  }
}

// Φ of one step as the problem of solvers::newton_backtracking: the state is
// the displacement d (2n), the step lives on the free DOFs (vertices neither
// fixed nor unused).
class ViscousStepProblem {
 public:
  ViscousStepProblem(const double *X, int n, const std::vector<Element> &els, const sheet::Material &mat,
                     const Eigen::VectorXd &mass_w, const Eigen::VectorXd &target, const std::vector<int> &dof,
                     int nfree)
      : X_(X), n_(n), els_(els), mat_(mat), mass_w_(mass_w), target_(target), dof_(dof), nfree_(nfree) {
    Bs_.resize(els.size());
    for (size_t t = 0; t < els.size(); ++t) Bs_[t] = dF_dx(els[t].DmInv);
  }

  double evaluate(const Eigen::VectorXd &d, bool) {
    g_ = Eigen::VectorXd::Zero(nfree_);
    trip_.clear();
    trip_.reserve(36 * els_.size() + nfree_);
    for (size_t t = 0; t < els_.size(); ++t) add_element(t, d);
    for (int i = 0; i < 2 * n_; ++i)
      if (dof_[i] >= 0) {
        g_[dof_[i]] += mass_w_[i] * (d[i] - target_[i]);
        trip_.emplace_back(dof_[i], dof_[i], mass_w_[i]);
      }
    gn_ = g_.norm();
    return energy(d);
  }
  double residual() const { return gn_; }
  void on_iterate(int it) {
    if (it == 0) g0_ = gn_ > 0 ? gn_ : 1.0;
    g_rel_ = gn_ / g0_;
  }
  bool converged(double r, double) const { return r <= tol_ * g0_ || r == 0.0; }
  bool direction(Eigen::VectorXd &step) {
    SpMat H(nfree_, nfree_);
    H.setFromTriplets(trip_.begin(), trip_.end());
    if (!analysed_) {
      ldlt_.analyzePattern(H);
      analysed_ = true;
    }
    ldlt_.factorize(H);
    if (ldlt_.info() != Eigen::Success)
      throw std::runtime_error("viscous_sheet_step: factorisation failed (a film piece without any boundary?)");
    step = ldlt_.solve(-g_);
    return true;
  }
  double slope(const Eigen::VectorXd &step) const { return g_.dot(step); }
  double initial_step(const Eigen::VectorXd &) const { return 1.0; }
  void step(const Eigen::VectorXd &d, double alpha, const Eigen::VectorXd &step, Eigen::VectorXd &trial) const {
    trial = d;
    for (int i = 0; i < 2 * n_; ++i)
      if (dof_[i] >= 0) trial[i] += alpha * step[dof_[i]];
  }
  double energy(const Eigen::VectorXd &d) const {
    double E = 0.0;
    for (const Element &e : els_) {
      const Mat2 G = sheet::green_strain<2>(deformation(e, X_, d));
      E += e.area * e.h * sheet::stvk_energy_density(G, mat_);
    }
    E += 0.5 * (mass_w_.array() * (d - target_).array().square()).sum();
    return E;
  }
  // the film keeps the energy's Armijo test to the end (residual_fallback_rtol off)
  double trial_residual(const Eigen::VectorXd &) const { return std::numeric_limits<double>::quiet_NaN(); }
  // The update is below 1e-6 of the step's displacement: the rest is far
  // below anything the film mesh resolves (with strongly varying thickness
  // and PSD-projected compressed triangles Newton converges only linearly at
  // the end).
  bool step_converged(double alpha, const Eigen::VectorXd &step, const Eigen::VectorXd &d) const {
    return alpha * step.cwiseAbs().maxCoeff() <= 1e-6 * d.cwiseAbs().maxCoeff();
  }

  void set_tolerance(double tol) { tol_ = tol; }
  double relative_gradient() const { return g_rel_; }

 private:
  // Gradient and PSD-projected Hessian of element t's membrane energy.
  void add_element(size_t t, const Eigen::VectorXd &d) {
    const Element &e = els_[t];
    const Mat2 F = deformation(e, X_, d);
    const Mat2 S = sheet::stvk_stress(sheet::green_strain<2>(F), mat_);
    const Mat2 P = F * S;  // first Piola-Kirchhoff per unit thickness
    const double w = e.area * e.h;
    Eigen::Vector4d vp;
    vp << P(0, 0), P(1, 0), P(0, 1), P(1, 1);
    const Vec6 ge = w * Bs_[t].transpose() * vp;
    const Eigen::Matrix4d dPdF = sheet::stvk_tangent<2>(F, S, mat_);
    Mat6 He = w * Bs_[t].transpose() * dPdF * Bs_[t];
    // project onto the PSD cone: StVK is indefinite under compression
    Eigen::SelfAdjointEigenSolver<Mat6> es(He);
    Vec6 lam = es.eigenvalues().cwiseMax(0.0);
    He = es.eigenvectors() * lam.asDiagonal() * es.eigenvectors().transpose();
    int gi[6];
    for (int k = 0; k < 3; ++k) {
      gi[2 * k] = dof_[2 * e.v[k]];
      gi[2 * k + 1] = dof_[2 * e.v[k] + 1];
    }
    for (int a = 0; a < 6; ++a) {
      if (gi[a] < 0) continue;
      g_[gi[a]] += ge[a];
      for (int b = 0; b < 6; ++b)
        if (gi[b] >= 0) trip_.emplace_back(gi[a], gi[b], He(a, b));
    }
  }

  const double *X_;
  int n_;
  const std::vector<Element> &els_;
  const sheet::Material mat_;
  const Eigen::VectorXd &mass_w_, &target_;
  const std::vector<int> &dof_;
  int nfree_;
  std::vector<Eigen::Matrix<double, 4, 6>> Bs_;
  Eigen::VectorXd g_;
  std::vector<Eigen::Triplet<double>> trip_;
  double gn_ = 0, g0_ = -1, g_rel_ = 0, tol_ = 0;
  Eigen::SimplicialLDLT<SpMat> ldlt_;
  bool analysed_ = false;
};

}  // namespace

ViscousStep viscous_sheet_step(const double *X, int n, const int32_t *F, int m, const double *h, const double *U0,
                               const int32_t *fixed, int k, const double *ub, double dt, double Y, double nu,
                               double rho_kg_m3, double tol, int max_iter) {
  if (!(dt > 0) || !std::isfinite(dt)) throw std::invalid_argument("viscous_sheet_step: dt must be > 0");
  if (!(Y > 0) || !(nu >= 0 && nu < 1) || !(rho_kg_m3 >= 0))
    throw std::invalid_argument("viscous_sheet_step: need Y > 0, 0 <= nu < 1, rho >= 0");
  std::vector<Element> els;
  Eigen::VectorXd mass_w;  // m_i/dt² in N/mm per DOF
  std::vector<char> used;
  set_up_elements(X, n, F, m, h, dt, rho_kg_m3, els, mass_w, used);
  // DOF numbering: fixed vertices (and unused ones) are eliminated
  std::vector<int> fix(n, -1);
  for (int i = 0; i < k; ++i) {
    const int v = fixed[i];
    if (v < 0 || v >= n) throw std::invalid_argument("viscous_sheet_step: fixed index out of range");
    fix[v] = i;
  }
  Eigen::VectorXd d = Eigen::VectorXd::Zero(2 * n), target(2 * n);
  for (int v = 0; v < n; ++v)
    for (int c = 0; c < 2; ++c) {
      target[2 * v + c] = dt * U0[2 * v + c];
      // interior starts at rest (F = I): the first Newton step is then the
      // linear viscous-sheet solve, a close guess for a small step
      d[2 * v + c] = fix[v] >= 0 ? dt * ub[2 * fix[v] + c] : 0.0;
    }
  std::vector<int> dof(2 * n, -1);
  int nfree = 0;
  for (int v = 0; v < n; ++v)
    if (fix[v] < 0 && used[v]) {
      dof[2 * v] = nfree++;
      dof[2 * v + 1] = nfree++;
    }
  ViscousStep out;
  if (nfree == 0) {
    out.converged = true;
  } else {
    const sheet::Material mat{Y / (1.0 - nu * nu), nu};  // StVK per unit thickness, MPa
    ViscousStepProblem problem(X, n, els, mat, mass_w, target, dof, nfree);
    problem.set_tolerance(tol);
    solvers::NewtonOptions opt;  // the film's rules
    opt.max_iterations = max_iter;
    opt.final_residual_check = false;
    opt.stop_on_non_finite = false;
    opt.max_backtracks = 30;
    opt.require_finite_trial = false;
    opt.flat_energy_rtol = 1e-14;
    opt.keep_failed_trial = true;
    const solvers::NewtonReport rep = solvers::newton_backtracking(problem, d, opt);
    out.iterations = rep.iterations;
    out.relative_gradient = problem.relative_gradient();
    out.converged = rep.stop == solvers::NewtonStop::converged || rep.stop == solvers::NewtonStop::step_converged;
  }
  out.U = RowMatXd::Zero(n, 2);
  for (int v = 0; v < n; ++v)
    for (int c = 0; c < 2; ++c) out.U(v, c) = d[2 * v + c] / dt;
  return out;
}

}  // namespace film
