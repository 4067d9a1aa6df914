// Newton's method with a backtracking (Armijo) line search, for minimising a
// smooth energy E(x) whose Hessian the caller makes positive (semi-)definite:
//
//     solve H dx = -g                    (the caller's linear solver)
//     α = α0, α0/2, α0/4, ... until      E(x + α dx) <= E(x) + c α gᵀdx
//     x <- x + α dx, until the caller's residual test passes
//
// The one Newton of the core: the thermoforming sheet's quasi-static load
// step (§4.3.2) and the film's implicit viscous step (§3.3.3, eq 3.3-3.5).
//
// The problem is a small interface (a class with these members; State is the
// caller's vector of unknowns, dx lives on the free degrees of freedom):
//   double evaluate(const State &x, bool hessian)  energy at x; keeps the
//                                                   gradient (and the Hessian)
//   double residual() const                        convergence measure of the
//                                                   last evaluate (e.g. |g|)
//   void on_iterate(int it)                        after a finite evaluation
//   bool converged(double r, double r0) const      r0: the first iteration's
//   bool direction(Eigen::VectorXd &dx)            Newton direction (any
//                                                   fallback included); false:
//                                                   the linear solve failed
//   double slope(const Eigen::VectorXd &dx) const  gᵀdx
//   double initial_step(const Eigen::VectorXd &dx) const   α0 (1, or a cap)
//   void step(const State &x, double a, const Eigen::VectorXd &dx, State &out) const
//   double energy(const State &x)                  energy alone (line search)
//   double trial_residual(const State &x)          residual at a trial point
//                                                   (only with
//                                                   residual_fallback_rtol >= 0)
//   bool step_converged(double a, const Eigen::VectorXd &dx, const State &x)
//                                                   after an update: stop? (the
//                                                   problem may adapt itself,
//                                                   e.g. its damping)
//
// The two callers differ in their line-search rules; NewtonOptions keeps each
// one's (see there). Timings are measured per phase.
#pragma once
#include <chrono>
#include <cmath>
#include <vector>

#include <Eigen/Core>

namespace solvers {

struct NewtonOptions {
  int max_iterations = 50;
  // Evaluate once more after the last step and test the residual (sheet);
  // else stop right after the last step (film).
  bool final_residual_check = true;
  // Stop when the energy or the residual is not finite (sheet); the film goes on.
  bool stop_on_non_finite = true;
  int max_backtracks = 40;      // sheet 40, film 30
  double armijo = 1e-4;         // c of the sufficient-decrease test (both)
  // A trial must have a finite energy to be accepted (sheet); the film's test
  // had no such clause (it differs only once the energy is infinite).
  bool require_finite_trial = true;
  // Also accept a trial whose energy equals the current one to this relative
  // tolerance, |E_t - E| <= tol |E| (film: 1e-14, the energy no longer resolves
  // the step); < 0: off (sheet).
  double flat_energy_rtol = -1;
  // When no trial is accepted, take the last (smallest) one and go on (film);
  // else stop with NewtonStop::line_search_failed, x unchanged (sheet).
  bool keep_failed_trial = false;
  // An accepted step with |E_t - E| <= tol (|E| + 1) at α < stall_alpha α0 stops
  // as NewtonStop::stalled (sheet: 1e-14, 1e-3: round-off of a sum of large
  // terms, no further progress possible); < 0: off (film).
  double stall_energy_rtol = -1;
  double stall_alpha = 1e-3;
  // Near equilibrium the energy change of a Newton step, ~ gᵀH⁻¹g, falls below
  // the round-off of the energy itself (a sum of large pressure and contact
  // terms), and the Armijo test accepts or rejects by noise. A trial whose
  // energy differs from E by no more than this relative tolerance, |E_t - E| <=
  // tol (|E| + 1), is then judged by the residual instead: accepted if
  // r(x_t) <= (1 - armijo α) r(x) (sheet: 1e-12, ~5000 ulps); < 0: off (film).
  double residual_fallback_rtol = -1;
};

enum class NewtonStop {
  converged,            // the residual test passed
  step_converged,       // the problem's step test passed after an update
  iteration_limit,
  non_finite,           // energy or residual not finite
  linear_solve_failed,
  line_search_failed,   // no trial accepted (x unchanged)
  stalled,              // accepted, but the energy no longer resolves the step
};

struct NewtonReport {
  NewtonStop stop = NewtonStop::iteration_limit;
  int iterations = 0;          // index of the last finite evaluation (+1 after a step_converged update)
  int backtracks = 0;          // halvings of α over all line searches
  int residual_judged = 0;     // trials the energy could not resolve, judged by their residual
  double residual_initial = 0;
  double residual = 0;         // of the last evaluation (also when not finite)
  double energy = 0;           // of the last finite evaluation
  std::vector<double> residuals;
  double time_evaluate = 0, time_direction = 0, time_line_search = 0;  // s
};

template <class Problem, class State>
NewtonReport newton_backtracking(Problem &p, State &x, const NewtonOptions &o) {
  using clock = std::chrono::steady_clock;
  auto secs = [](clock::time_point a, clock::time_point b) { return std::chrono::duration<double>(b - a).count(); };
  NewtonReport rep;
  if (o.max_iterations < 0) return rep;
  State x_trial;
  Eigen::VectorXd dx;
  for (int it = 0;; ++it) {
    const bool last = it == o.max_iterations;
    if (last && !o.final_residual_check) {
      rep.iterations = it;
      return rep;
    }
    const auto t0 = clock::now();
    const double E = p.evaluate(x, !last);
    const auto t1 = clock::now();
    rep.time_evaluate += secs(t0, t1);
    const double r = p.residual();
    rep.residual = r;
    if (o.stop_on_non_finite && (!std::isfinite(r) || !std::isfinite(E))) {
      rep.stop = NewtonStop::non_finite;
      return rep;
    }
    if (it == 0) rep.residual_initial = r;
    rep.residuals.push_back(r);
    rep.energy = E;
    rep.iterations = it;
    p.on_iterate(it);
    if (p.converged(r, rep.residual_initial)) {
      rep.stop = NewtonStop::converged;
      return rep;
    }
    if (last) return rep;
    const bool solved = p.direction(dx);
    const auto t2 = clock::now();
    rep.time_direction += secs(t1, t2);
    if (!solved) {
      rep.stop = NewtonStop::linear_solve_failed;
      return rep;
    }
    const double slope = p.slope(dx);
    const double alpha0 = p.initial_step(dx);
    double alpha = alpha0;
    bool accepted = false, stalled = false;
    for (int ls = 0; ls < o.max_backtracks; ++ls) {
      p.step(x, alpha, dx, x_trial);
      const double Et = p.energy(x_trial);
      const bool armijo = Et <= E + o.armijo * alpha * slope;
      const bool flat = o.flat_energy_rtol >= 0 && std::abs(Et - E) <= o.flat_energy_rtol * std::abs(E);
      const bool unresolved = o.residual_fallback_rtol >= 0 && std::isfinite(Et) &&
                              std::abs(Et - E) <= o.residual_fallback_rtol * (std::abs(E) + 1.0);
      if (unresolved) {
        // the energy cannot tell this trial from x: its residual decides
        const double rt = p.trial_residual(x_trial);
        ++rep.residual_judged;
        if (std::isfinite(rt) && rt <= (1.0 - o.armijo * alpha) * r) {
          accepted = true;
          break;
        }
      } else if ((!o.require_finite_trial || std::isfinite(Et)) && (armijo || flat)) {
        accepted = true;
        // a step the problem capped (motion bound, collision) is short by design, not a stall:
        // only a step the backtracking itself cut below stall_alpha of its start counts
        stalled = o.stall_energy_rtol >= 0 && std::abs(Et - E) <= o.stall_energy_rtol * (std::abs(E) + 1.0) &&
                  alpha < o.stall_alpha * alpha0;
        break;
      }
      alpha *= 0.5;
      ++rep.backtracks;
    }
    rep.time_line_search += secs(t2, clock::now());
    if (stalled || (!accepted && !o.keep_failed_trial)) {
      if (accepted) std::swap(x, x_trial);
      rep.stop = accepted ? NewtonStop::stalled : NewtonStop::line_search_failed;
      return rep;
    }
    std::swap(x, x_trial);
    if (p.step_converged(alpha, dx, x)) {
      rep.iterations = it + 1;
      rep.stop = NewtonStop::step_converged;
      return rep;
    }
  }
}

}  // namespace solvers
