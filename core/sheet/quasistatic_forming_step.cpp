// Quasi-static equilibrium of the thermoforming sheet for one load step
// (sheet/quasistatic_forming_step.h, thesis §4.3.2).
#include "sheet/quasistatic_forming_step.h"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "sheet/sheet_self_contact.h"
#include "solvers/block_jacobi.h"
#include "solvers/newton_line_search.h"
#include "solvers/preconditioned_cg.h"

namespace sheet {

namespace {

// The linear solve of one Newton step, H dx = rhs on the free DOFs. A small
// Tikhonov shift keeps the factorisation defined where the sheet has no
// stiffness at all (flat, unstressed regions); it is raised on failure.
class StepSolver {
 public:
  StepSolver(const Problem &P, NewtonInfo &info) : P_(P), info_(info) {}
  // The Hessian's pattern changed (self-contact pairs come and go): LDLᵀ analyses it again.
  void pattern_changed() { ldlt_analysed_ = false; }

  // The mean of H's diagonal (the shift's and the fallback's scale).
  static double diagonal_mean(const SpMatR &H) {
    const int n = int(H.rows());
    double diag_mean = 0.0;
    for (int k = 0; k < n; ++k) diag_mean += H.coeff(k, k);
    return diag_mean / n;
  }

  // false: every shift failed. gn, gn0: the residual now and at the start
  // (the inexact Newton tolerance of the CG solvers).
  // damping: the Levenberg term mu (relative to diag_mean) the caller keeps.
  bool solve(const SpMatR &H, const Eigen::VectorXd &rhs, double diag_mean, double gn, double gn0,
             Eigen::VectorXd &dx, double damping = 0.0) {
    const int n = int(H.rows());
    double shift = std::max(0.0, std::max(1e-10, damping) * diag_mean);
    for (int attempt = 0; attempt < 6; ++attempt) {
      SpMatR Hs = H;
      for (int k = 0; k < n; ++k) Hs.coeffRef(k, k) += shift;
      if (solve_shifted(Hs, rhs, gn, gn0, dx)) return true;
      shift = std::max(shift * 100.0, 1e-6 * diag_mean);
      ++info_.regularisations;
    }
    return false;
  }

 private:
  bool solve_shifted(const SpMatR &Hs, const Eigen::VectorXd &rhs, double gn, double gn0, Eigen::VectorXd &dx) {
    if (P_.s.linear_solver == "ldlt") {
      SpMatC Hc = Hs;  // symmetric: same values, column-major storage for the factorisation
      if (!ldlt_analysed_) {
        ldlt_.analyzePattern(Hc);
        ldlt_analysed_ = true;
      }
      ldlt_.factorize(Hc);
      if (ldlt_.info() != Eigen::Success || !(ldlt_.vectorD().array() > 0).all()) return false;
      dx = ldlt_.solve(rhs);
      return dx.allFinite();
    }
    // inexact Newton: the CG tolerance follows the residual's decrease
    const double eta = std::min(P_.s.cg_tolerance, std::max(1e-8, std::sqrt(gn / std::max(gn0, 1e-300))));
    const solvers::PcgOptions opt = solvers::PcgOptions::eigen_compatible(eta, P_.s.cg_max_iterations);
    dx.setZero(rhs.size());
    solvers::PcgResult r;
    if (P_.s.linear_solver == "cg_ic") {
      SpMatC Hc = Hs;
      Eigen::IncompleteCholesky<double, Eigen::Lower, Eigen::AMDOrdering<int>> ic;
      ic.compute(Hc);
      if (ic.info() != Eigen::Success) return false;
      r = solvers::preconditioned_cg<1>(
          [&](const Eigen::VectorXd &p, Eigen::VectorXd &q) { q.noalias() = Hc.transpose() * p; },
          [&](const Eigen::VectorXd &res, Eigen::VectorXd &z) { z = ic.solve(res); }, rhs, dx, opt);
    } else {
      const solvers::BlockJacobi3 bj(Hs);
      r = solvers::preconditioned_cg<1>([&](const Eigen::VectorXd &p, Eigen::VectorXd &q) { q.noalias() = Hs * p; },
                                        [&](const Eigen::VectorXd &res, Eigen::VectorXd &z) { z = bj.solve(res); },
                                        rhs, dx, opt);
    }
    info_.linear_iterations += r.iterations;
    return dx.allFinite();
  }

  const Problem &P_;
  NewtonInfo &info_;
  Eigen::SimplicialLDLT<SpMatC, Eigen::Lower, Eigen::AMDOrdering<int>> ldlt_;
  bool ldlt_analysed_ = false;
};

// Pi of one load step as the problem of solvers::newton_backtracking: the
// state is all 3n coordinates, the step lives on the free vertices.
class LoadStep {
 public:
  // x: the first iterate (the self-contact candidates are found around it)
  LoadStep(const Problem &P, NewtonInfo &info, const std::vector<double> &x) : P_(P), info_(info), solver_(P, info) {
    build_pattern(P, A_);
    nf_ = int(A_.free_vtx.size());
    sc_.begin(P.n, P.m, P.faces, P.fixed, x.data(), P.s.self_contact_dhat, P.s.self_contact_kappa);
  }
  const SelfContactTerm &self_contact() const { return sc_; }
  int free_vertices() const { return nf_; }

  double evaluate(const std::vector<double> &x, bool hessian) {
    ev_ = sheet::evaluate(P_, x, &g_, hessian ? &A_ : nullptr, elem_g_, elem_h_);
    if (sc_.on()) {
      x_ = x;
      ev_.self_contact = sc_.add(x, &g_, hessian ? &A_.free_id : nullptr, 3 * nf_);
      ev_.energy += ev_.self_contact;
    }
    gn_ = free_inf_norm(g_, A_, &info_.worst_vertex);
    return ev_.energy;
  }
  double residual() const { return gn_; }
  void on_iterate(int it) {
    if (it == 0) {
      gn0_ = gn_;
      info_.energy_initial = ev_.energy;
    }
    info_.energy = ev_.energy;
    info_.energy_membrane = ev_.membrane;
    info_.energy_contact = ev_.contact;
    info_.energy_friction = ev_.friction;
    info_.energy_pressure = ev_.pressure;
    info_.energy_self_contact = ev_.self_contact;
    info_.contacts = ev_.contacts;
  }
  bool converged(double r, double r0) const { return r <= std::max(P_.s.atol, P_.s.rtol * r0); }
  bool direction(Eigen::VectorXd &dx) {
    rhs_.resize(3 * nf_);
    for (int k = 0; k < nf_; ++k)
      for (int r = 0; r < 3; ++r) rhs_[3 * k + r] = -g_[3 * A_.free_vtx[k] + r];
    const SpMatR *H = &A_.H;
    if (sc_.hessian()) {  // contact pairs couple vertices that share no triangle
      H_sum_ = A_.H + *sc_.hessian();
      H = &H_sum_;
    }
    if (sc_.hessian() || sc_had_h_) solver_.pattern_changed();
    sc_had_h_ = sc_.hessian() != nullptr;
    const double diag_mean = StepSolver::diagonal_mean(*H);
    if (!solver_.solve(*H, rhs_, diag_mean, gn_, gn0_, dx, damping_)) return false;
    if (!(slope(dx) < 0)) dx = rhs_ / std::max(diag_mean, 1e-300);  // not a descent direction: steepest descent
    clip_wild_vertices(dx);
    return true;
  }
  // A vertex with next to no stiffness (slack triangles, no contact) gets a
  // huge Newton move from the Tikhonov shift alone; scaling the whole step to
  // the motion bound would then freeze every other vertex (the line search
  // "stalls" at alpha ~ 1e-4 with a large residual, seen on real molds). Such
  // vertices are clipped to the bound one by one instead, as long as the
  // clipped direction still descends; else the global scaling of
  // initial_step() applies.
  void clip_wild_vertices(Eigen::VectorXd &dx) const {
    if (!(P_.s.max_step > 0)) return;
    Eigen::VectorXd clipped = dx;
    bool any = false;
    for (int k = 0; k < nf_; ++k) {
      const double len = dx.segment<3>(3 * k).norm();
      if (len > P_.s.max_step) {
        clipped.segment<3>(3 * k) *= P_.s.max_step / len;
        any = true;
      }
    }
    if (any && slope(clipped) < 0) dx = clipped;
  }
  double slope(const Eigen::VectorXd &dx) const { return -rhs_.dot(dx); }  // g . dx
  double initial_step(const Eigen::VectorXd &dx) {
    double a0 = 1.0;
    if (P_.s.max_step > 0) {
      double mx = 0.0;
      for (int k = 0; k < nf_; ++k) mx = std::max(mx, dx.segment<3>(3 * k).norm());
      a0 = mx > P_.s.max_step ? P_.s.max_step / mx : 1.0;
    }
    motion_capped_ = a0 < 1.0;
    if (!sc_.on()) return a0;
    dx_full_.assign(3 * (size_t)P_.n, 0.0);
    for (int k = 0; k < nf_; ++k)
      for (int r = 0; r < 3; ++r) dx_full_[3 * A_.free_vtx[k] + r] = dx[3 * k + r];
    last_cap_ = sc_.cap_step(x_, dx_full_, a0);  // continuous collision detection: no layer passes another
    return last_cap_;
  }
  void step(const std::vector<double> &x, double alpha, const Eigen::VectorXd &dx, std::vector<double> &out) const {
    out = x;
    for (int k = 0; k < nf_; ++k)
      for (int r = 0; r < 3; ++r) out[3 * A_.free_vtx[k] + r] += alpha * dx[3 * k + r];
  }
  // the residual at a trial point (the line search's judge where the energy no longer resolves a step);
  // the place of the largest residual stays the iterate's, which the report names
  double trial_residual(const std::vector<double> &x) {
    const int worst = info_.worst_vertex;
    evaluate(x, false);
    info_.worst_vertex = worst;
    return gn_;
  }
  double energy(const std::vector<double> &x) {
    const double e = sheet::evaluate(P_, x, nullptr, nullptr, elem_g_, elem_h_).energy;
    return sc_.on() ? e + sc_.add(x, nullptr, nullptr, 0) : e;
  }
  // Levenberg damping, adapted after every accepted step: a full Newton step
  // (alpha = 1) means the quadratic model held, and the damping decays to 0
  // (pure Newton, quadratic convergence); a step shortened by the motion bound
  // or the line search means it did not (a slack, wrinkled sheet whose
  // tension-field Hessian has flat directions), and the damping grows, which
  // shortens and turns the next direction towards steepest descent. The
  // equilibrium is unchanged: the term is centred on the current iterate.
  bool step_converged(double alpha, const Eigen::VectorXd &, const std::vector<double> &) {
    // a step only the collision check shortened says nothing about the model: it keeps the damping
    if (alpha >= 1.0 - 1e-12 || (!motion_capped_ && alpha >= last_cap_ * (1.0 - 1e-12)))
      damping_ = damping_ > kMinDamping ? 0.25 * damping_ : 0.0;
    else
      damping_ = std::min(kMaxDamping, std::max(kMinDamping, 4.0 * damping_));
    return false;
  }

 private:

  const Problem &P_;
  NewtonInfo &info_;
  StepSolver solver_;
  Assembly A_;
  int nf_ = 0;
  EvalOut ev_;
  double gn_ = 0.0, gn0_ = 0.0;
  double damping_ = 0.0;  // Levenberg mu, relative to the Hessian's mean diagonal
  bool motion_capped_ = false;  // the last direction was shortened by the motion bound
  double last_cap_ = 1.0;       // the last step's start alpha after the collision check
  static constexpr double kMinDamping = 1e-6, kMaxDamping = 1e2;
  std::vector<double> g_, elem_g_, elem_h_;
  Eigen::VectorXd rhs_;
  SelfContactTerm sc_;
  bool sc_had_h_ = false;
  SpMatR H_sum_;
  std::vector<double> x_, dx_full_;
};

NewtonInfo newton(const Problem &P, std::vector<double> &x) {
  NewtonInfo info;
  LoadStep step(P, info, x);
  if (step.free_vertices() == 0) {
    info.converged = true;
    info.reason = "no free vertices";
    return info;
  }
  solvers::NewtonOptions opt;  // the sheet's rules (defaults): 40 halvings, stop on round-off or failure
  opt.max_iterations = P.s.max_iterations;
  opt.stall_energy_rtol = 1e-14;
  opt.stall_alpha = 1e-3;
  opt.residual_fallback_rtol = P.s.residual_fallback_rtol;
  const solvers::NewtonReport rep = solvers::newton_backtracking(step, x, opt);
  info.self_contact_max_active = step.self_contact().max_active;
  info.self_contact_min_distance = step.self_contact().min_distance;
  info.self_contact_capped_steps = step.self_contact().capped_steps;
  info.self_contact_searches = step.self_contact().rebuilds + (step.self_contact().on() ? 1 : 0);
  info.time_self_contact_search = step.self_contact().time_search;
  info.time_self_contact_ccd = step.self_contact().time_ccd;
  info.time_self_contact_barrier = step.self_contact().time_barrier;
  info.iterations = rep.iterations;
  info.line_search_backtracks = rep.backtracks;
  info.line_search_residual_judged = rep.residual_judged;
  info.grad_norm_initial = rep.residual_initial;
  info.grad_norm = rep.residual;
  info.residuals = rep.residuals;
  info.time_assemble = rep.time_evaluate;
  info.time_solve = rep.time_direction;
  info.time_line_search = rep.time_line_search;
  switch (rep.stop) {
    case solvers::NewtonStop::converged:
      info.converged = true;
      info.reason = "residual below tolerance";
      break;
    case solvers::NewtonStop::non_finite: info.reason = "non-finite energy or force"; break;
    case solvers::NewtonStop::linear_solve_failed: info.reason = "linear solve failed"; break;
    case solvers::NewtonStop::stalled:
    case solvers::NewtonStop::line_search_failed:
      // the energy cannot decrease any further at machine precision: this is
      // convergence if the residual already fell by 10^3, else a stall
      info.converged = rep.residual <= std::max(P.s.stall_rtol * rep.residual_initial, 10.0 * P.s.atol);
      info.reason = info.converged ? "converged to round-off" : "line search stalled";
      break;
    default: info.reason = "iteration limit";
  }
  return info;
}

}  // namespace

NewtonInfo solve_load_step(const Problem &P, std::vector<double> &x) { return newton(P, x); }

}  // namespace sheet
