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
// by Newton's method with per-triangle Hessians projected to positive
// semi-definite (so every Newton direction descends) and a backtracking line
// search on Φ. Units: mm, s, N (Y in N/mm² = MPa, h in mm, energy in N·mm; the
// mass term is converted from kg·mm²/s² = 1e-3 N·mm).
#include "film/viscous_sheet.h"

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

namespace film {

namespace {

using SpMat = Eigen::SparseMatrix<double>;
using Mat2 = Eigen::Matrix2d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

struct Membrane {
  double Y, nu;  // N/mm², -

  // Second Piola-Kirchhoff stress S (per unit thickness) of Green strain E.
  Mat2 stress(const Mat2 &E) const {
    const double c = Y / (1.0 - nu * nu);
    return c * ((1.0 - nu) * E + nu * E.trace() * Mat2::Identity());
  }
  // W_m / h (eq 3.4 without the thickness)
  double density(const Mat2 &E) const {
    const double c = Y / (2.0 * (1.0 - nu * nu));
    return c * ((1.0 - nu) * (E * E).trace() + nu * E.trace() * E.trace());
  }
};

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

double total_energy(const std::vector<Element> &els, const Membrane &mat, const double *X,
                    const Eigen::VectorXd &d, const Eigen::VectorXd &mass_w, const Eigen::VectorXd &target) {
  double E = 0.0;
  for (const Element &e : els) {
    const Mat2 F = deformation(e, X, d);
    const Mat2 G = 0.5 * (F.transpose() * F - Mat2::Identity());
    E += e.area * e.h * mat.density(G);
  }
  E += 0.5 * (mass_w.array() * (d - target).array().square()).sum();
  return E;
}

}  // namespace

ViscousStep viscous_sheet_step(const double *X, int n, const int32_t *F, int m_, const double *h, const double *U0,
                               const int32_t *fixed, int nb_, const double *ub, double dt, double Y, double nu,
                               double rho_kg_m3, double tol, int max_iter) {
  if (!(dt > 0) || !std::isfinite(dt)) throw std::invalid_argument("viscous_sheet_step: dt must be > 0");
  if (!(Y > 0) || !(nu >= 0 && nu < 1) || !(rho_kg_m3 >= 0))
    throw std::invalid_argument("viscous_sheet_step: need Y > 0, 0 <= nu < 1, rho >= 0");
  ViscousStep out;
  RowMatXd &U = out.U;
  int &iters = out.iterations;
  double &g_rel = out.relative_gradient;
  bool &converged = out.converged;
  U = RowMatXd::Zero(n, 2);
  iters = 0;
  g_rel = 0.0;
  converged = false;
  {
    const Membrane mat{Y, nu};
    const double *Xp = X;
    std::vector<Element> els;
    els.reserve(m_);
    Eigen::VectorXd mass_w = Eigen::VectorXd::Zero(2 * n);  // m_i/dt² in N/mm per DOF
    std::vector<char> used(n, 0);
    const double rho = rho_kg_m3 * 1e-9;                     // kg/mm³
    for (int f = 0; f < m_; ++f) {
      Element e;
      for (int k = 0; k < 3; ++k) {
        e.v[k] = F[3 * f + k];
        if (e.v[k] < 0 || e.v[k] >= n) throw std::invalid_argument("viscous_sheet_step: face index out of range");
        used[e.v[k]] = 1;
      }
      Mat2 Dm;
      for (int k = 0; k < 2; ++k) {
        Dm(0, k) = Xp[2 * e.v[k + 1]] - Xp[2 * e.v[0]];
        Dm(1, k) = Xp[2 * e.v[k + 1] + 1] - Xp[2 * e.v[0] + 1];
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
    // DOF numbering: fixed vertices (and unused ones) are eliminated
    std::vector<int> fix(n, -1);
    for (int i = 0; i < nb_; ++i) {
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
    std::vector<Eigen::Matrix<double, 4, 6>> Bs(els.size());
    for (size_t t = 0; t < els.size(); ++t) Bs[t] = dF_dx(els[t].DmInv);
    double g0 = -1.0;
    double E_cur = total_energy(els, mat, Xp, d, mass_w, target);
    Eigen::SimplicialLDLT<SpMat> ldlt;
    bool analysed = false;
    for (iters = 0; iters < max_iter && nfree > 0; ++iters) {
      Eigen::VectorXd g = Eigen::VectorXd::Zero(nfree);
      std::vector<Eigen::Triplet<double>> trip;
      trip.reserve(36 * els.size() + nfree);
      for (size_t t = 0; t < els.size(); ++t) {
        const Element &e = els[t];
        const Mat2 F = deformation(e, Xp, d);
        const Mat2 G = 0.5 * (F.transpose() * F - Mat2::Identity());
        const Mat2 S = mat.stress(G);
        const Mat2 P = F * S;  // first Piola-Kirchhoff per unit thickness
        const double w = e.area * e.h;
        Eigen::Vector4d vp;
        vp << P(0, 0), P(1, 0), P(0, 1), P(1, 1);
        const Vec6 ge = w * Bs[t].transpose() * vp;
        // dP/dF: columns are dP for the 4 basis directions of dF
        Eigen::Matrix4d dPdF;
        for (int b = 0; b < 4; ++b) {
          Mat2 dF = Mat2::Zero();
          dF(b % 2, b / 2) = 1.0;
          const Mat2 dG = 0.5 * (dF.transpose() * F + F.transpose() * dF);
          const Mat2 dP = dF * S + F * mat.stress(dG);
          dPdF.col(b) << dP(0, 0), dP(1, 0), dP(0, 1), dP(1, 1);
        }
        Mat6 He = w * Bs[t].transpose() * (0.5 * (dPdF + dPdF.transpose())) * Bs[t];
        // project onto the PSD cone: StVK is indefinite under compression
        Eigen::SelfAdjointEigenSolver<Mat6> es(He);
        Vec6 lam = es.eigenvalues().cwiseMax(0.0);
        He = es.eigenvectors() * lam.asDiagonal() * es.eigenvectors().transpose();
        int gi[6];
        for (int k = 0; k < 3; ++k) {
          gi[2 * k] = dof[2 * e.v[k]];
          gi[2 * k + 1] = dof[2 * e.v[k] + 1];
        }
        for (int a = 0; a < 6; ++a) {
          if (gi[a] < 0) continue;
          g[gi[a]] += ge[a];
          for (int b = 0; b < 6; ++b)
            if (gi[b] >= 0) trip.emplace_back(gi[a], gi[b], He(a, b));
        }
      }
      for (int i = 0; i < 2 * n; ++i)
        if (dof[i] >= 0) {
          g[dof[i]] += mass_w[i] * (d[i] - target[i]);
          trip.emplace_back(dof[i], dof[i], mass_w[i]);
        }
      const double gn = g.norm();
      if (g0 < 0) g0 = gn > 0 ? gn : 1.0;
      g_rel = gn / g0;
      if (gn <= tol * g0 || gn == 0.0) {
        converged = true;
        break;
      }
      SpMat H(nfree, nfree);
      H.setFromTriplets(trip.begin(), trip.end());
      if (!analysed) {
        ldlt.analyzePattern(H);
        analysed = true;
      }
      ldlt.factorize(H);
      if (ldlt.info() != Eigen::Success)
        throw std::runtime_error("viscous_sheet_step: factorisation failed (a film piece without any boundary?)");
      const Eigen::VectorXd step = ldlt.solve(-g);
      // backtracking line search on Φ (Armijo)
      double alpha = 1.0;
      const double slope = g.dot(step);
      Eigen::VectorXd trial = d;
      double E_new = E_cur;
      for (int ls = 0; ls < 30; ++ls) {
        trial = d;
        for (int i = 0; i < 2 * n; ++i)
          if (dof[i] >= 0) trial[i] += alpha * step[dof[i]];
        E_new = total_energy(els, mat, Xp, trial, mass_w, target);
        if (E_new <= E_cur + 1e-4 * alpha * slope || std::abs(E_new - E_cur) <= 1e-14 * std::abs(E_cur)) break;
        alpha *= 0.5;
      }
      d = trial;
      E_cur = E_new;
      // the update is below 1e-6 of the step's displacement: the rest is
      // far below anything the film mesh resolves (with strongly varying
      // thickness and PSD-projected compressed triangles Newton converges
      // only linearly at the end)
      if (alpha * step.cwiseAbs().maxCoeff() <= 1e-6 * d.cwiseAbs().maxCoeff()) {
        converged = true;
        ++iters;
        break;
      }
    }
    if (nfree == 0) converged = true;
    for (int v = 0; v < n; ++v)
      for (int c = 0; c < 2; ++c) U(v, c) = d[2 * v + c] / dt;
  }
  return out;
}

}  // namespace film
