// Elastoplastic membrane element of the thermoforming sheet (thesis §4.3.1).
//
// One flat rest triangle (2D coordinates, mm) deformed into 3D. Deformation
// gradient F = Ds Dm^-1 (3x2), multiplicative plasticity F = Fe Fp with Fe 3x2
// and Fp 2x2 (eq 4.3). Green strain G = (Fe^T Fe - I)/2 (eq 4.1), membrane
// stress resultant S = k_s [(1-nu) G + nu tr(G) I], k_s = Y h0 / (1 - nu^2)
// (eq 4.2), units N/mm. Energy per element A0 * Psi(G) with
// Psi = k_s/2 [(1-nu) G:G + nu tr(G)^2], so S = dPsi/dG (St. Venant-Kirchhoff,
// sheet/stvk_membrane.h, the energy the film's viscous sheet uses too).
// Bending is neglected as in the thesis (Fig 4.5).
#pragma once
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "sheet/stvk_membrane.h"

namespace sheet {

using Mat32 = Eigen::Matrix<double, 3, 2>;
using Vec9 = Eigen::Matrix<double, 9, 1>;
using Mat9 = Eigen::Matrix<double, 9, 9>;

// Ds = [x1 - x0, x2 - x0]
inline Mat32 edge_matrix(const Eigen::Vector3d &x0, const Eigen::Vector3d &x1, const Eigen::Vector3d &x2) {
  Mat32 Ds;
  Ds.col(0) = x1 - x0;
  Ds.col(1) = x2 - x0;
  return Ds;
}

// eq 4.1 + 4.2: stress resultant S (N/mm) of an elastic deformation gradient Fe.
inline Mat22 stress_resultant(const Mat32 &Fe, const Material &mat) { return stvk_stress(green_strain<3>(Fe), mat); }

// eq 4.4: in-plane von Mises stress of a symmetric 2x2 stress.
inline double von_mises(const Mat22 &S) {
  double tr = S.trace();
  double v = tr * tr - 3.0 * S.determinant();
  return std::sqrt(std::max(v, 0.0));
}

// Energy, gradient and a positive semi-definite Hessian of one element with
// respect to its 9 vertex coordinates. B = Dm^-1 Fp^-1 maps edge vectors to Fe
// (Fe = Ds B). The Hessian keeps the material term (PSD for nu < 1) and the
// geometric term with the stress clamped to its tensile part, which is the
// usual projection that keeps Newton's direction a descent direction when
// parts of the sheet are in compression (a membrane has no stiffness there).
inline double element_energy_grad_hess(const Eigen::Vector3d &x0, const Eigen::Vector3d &x1,
                                       const Eigen::Vector3d &x2, const Mat22 &B, double A0,
                                       const Material &mat, Vec9 *grad, Mat9 *hess) {
  Mat32 Fe = edge_matrix(x0, x1, x2) * B;
  const Mat22 G = green_strain<3>(Fe);
  const double psi = stvk_energy_density(G, mat);
  if (!grad && !hess) return A0 * psi;
  const Mat22 S = stvk_stress(G, mat);
  // c(a, j) = dFe(:,j)/dx_a (times I3)
  double c[3][2];
  for (int j = 0; j < 2; ++j) {
    c[1][j] = B(0, j);
    c[2][j] = B(1, j);
    c[0][j] = -(B(0, j) + B(1, j));
  }
  if (grad) {
    Mat32 P = Fe * S;  // first Piola-Kirchhoff resultant
    for (int a = 0; a < 3; ++a)
      grad->segment<3>(3 * a) = A0 * (P.col(0) * c[a][0] + P.col(1) * c[a][1]);
  }
  if (hess) {
    // Hessian in f = [Fe(:,0); Fe(:,1)] (6 entries), mapped to the 9 vertex coordinates by D
    const Eigen::Matrix<double, 6, 6> H6 = stvk_tension_field_hessian<3>(Fe, S, mat);
    Eigen::Matrix<double, 6, 9> D = Eigen::Matrix<double, 6, 9>::Zero();
    for (int j = 0; j < 2; ++j)
      for (int a = 0; a < 3; ++a) D.block<3, 3>(3 * j, 3 * a) = c[a][j] * Eigen::Matrix3d::Identity();
    *hess = A0 * D.transpose() * H6 * D;
  }
  return A0 * psi;
}

// Linear hardening, eq 4.5: sigma_y = sigma_0 + K ||Fp^T Fp - I||_F (resultants, N/mm).
inline double yield_resultant(const Mat22 &Fp, double s0, double khard) {
  return s0 + khard * (Fp.transpose() * Fp - Mat22::Identity()).norm();
}

struct PlasticResult {
  Mat22 Fp;
  double gamma = 0.0;       // 0: no flow this step
  double sigma_v = 0.0;     // after the update
  double sigma_y = 0.0;     // after the update
  bool yielded = false;
};

// Plastic update of §4.3.1.2 for a fixed total deformation F (3x2): if the
// von Mises stress exceeds the current yield stress, grow Fp along the
// principal directions of Fe = U S V^T,
//     Fp <- V S^gamma V^T Fp,   Fe <- U S^(1-gamma) V^T,
// with gamma in [0,1] found by bisection so that sigma_v = sigma_y.
//
// Why not eq 4.6 literally: eq 4.6 normalises S by det(S)^(-1/2), which makes
// the update isochoric; under equibiaxial stretch (S = l I) it would then do
// nothing and sigma_v could never be brought back to sigma_y. The thesis' own
// argument ("gamma can reduce sigma_v to 0", det Fp = 1 dropped because the
// thickness absorbs volume) needs the unnormalised form used here: at
// gamma = 1, Fe is a rotation, sigma_v = 0 < sigma_y, so a root in [0,1] exists.
inline PlasticResult plastic_update(const Mat32 &F, const Mat22 &Fp, const Material &mat, double s0,
                                    double khard, int bisection_iters = 50) {
  PlasticResult r;
  r.Fp = Fp;
  Mat32 Fe = F * Fp.inverse();
  Mat22 S0 = stress_resultant(Fe, mat);
  r.sigma_v = von_mises(S0);
  r.sigma_y = yield_resultant(Fp, s0, khard);
  if (!(r.sigma_v > r.sigma_y)) return r;
  // SVD via the eigen decomposition of Fe^T Fe = V diag(l^2) V^T
  Eigen::SelfAdjointEigenSolver<Mat22> es(Fe.transpose() * Fe);
  Eigen::Vector2d l = es.eigenvalues().cwiseMax(1e-300).cwiseSqrt();
  Mat22 V = es.eigenvectors();
  Eigen::Vector3d u0 = Fe * V.col(0) / l[0], u1 = Fe * V.col(1) / l[1];
  auto state = [&](double g, Mat22 *Fp_out, double *sv, double *sy) {
    Eigen::Vector2d lg(std::pow(l[0], g), std::pow(l[1], g));
    Mat22 Fp_new = V * lg.asDiagonal() * V.transpose() * Fp;
    Mat32 Fe_new;
    Fe_new.col(0) = u0 * std::pow(l[0], 1.0 - g);
    Fe_new.col(1) = u1 * std::pow(l[1], 1.0 - g);
    Fe_new = Fe_new * V.transpose();
    *sv = von_mises(stress_resultant(Fe_new, mat));
    *sy = yield_resultant(Fp_new, s0, khard);
    if (Fp_out) *Fp_out = Fp_new;
  };
  double lo = 0.0, hi = 1.0, sv, sy;
  for (int it = 0; it < bisection_iters; ++it) {
    double mid = 0.5 * (lo + hi);
    state(mid, nullptr, &sv, &sy);
    if (sv > sy) lo = mid; else hi = mid;
  }
  // the upper end is on the admissible side (sigma_v <= sigma_y)
  r.gamma = hi;
  state(hi, &r.Fp, &r.sigma_v, &r.sigma_y);
  r.yielded = true;
  return r;
}

// ---- every triangle of a sheet at once (OpenMP) ----
// x (n,3) [mm] positions, faces (m,3), Dm_inv (m,2,2) inverse rest edge
// matrices, Fp (m,2,2) plastic deformation; all row-major.

// S (m,2,2) [N/mm] of eq 4.2 with Fe = F Fp^-1, von Mises sv (m,) of eq 4.4.
void membrane_stresses(const double *x, const int *faces, long m, const double *Dm_inv, const double *Fp,
                       const Material &mat, double *S, double *sv);

// The plastic update of every triangle (eq 4.4-4.7): Fp_new (m,2,2), gamma,
// sigma_v, sigma_y (m,) and yielded (m,).
void plastic_updates(const double *x, const int *faces, long m, const double *Dm_inv, const double *Fp,
                     const Material &mat, double s0, double khard, double *Fp_new, double *gamma, double *sv,
                     double *sy, bool *yielded);

}  // namespace sheet
