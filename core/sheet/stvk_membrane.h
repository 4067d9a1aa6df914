// St. Venant-Kirchhoff membrane energy: the one elastic energy of the core,
// used by the thermoforming sheet (thesis eq 4.1-4.2) and by the film's
// viscous sheet (eq 3.4, Stokes-Rayleigh analogy: the strain of one step).
//
//     G = (FᵀF - I) / 2                        Green strain (2x2)
//     Ψ(G) = k/2 [(1-ν) G:G + ν tr(G)²]        energy per rest area
//     S = ∂Ψ/∂G = k [(1-ν) G + ν tr(G) I]      second Piola-Kirchhoff stress
//     P = F S                                  first Piola-Kirchhoff stress
//
// F is the (R x 2) deformation gradient of a flat rest triangle, R = 3 for
// the sheet deformed into space, R = 2 for the film in the water plane.
// k = Y h / (1 - ν²): with the thickness h in k, Ψ is per rest area and S a
// stress resultant [N/mm] (the sheet); with h = 1, per unit thickness [MPa]
// (the film multiplies each element by its own h).
//
// Two positive semi-definite Hessians in vec(F) (column-major, 2R entries),
// because StVK is indefinite under compression; which one a caller uses
// changes its Newton iterates, so each keeps its own:
//   stvk_tangent               the exact dP/dF (symmetrised), for a caller
//                              that projects the element Hessian itself
//                              (the film: onto the PSD cone)
//   stvk_tension_field_hessian the material term plus the geometric term
//                              with S clamped to its tensile part (the sheet:
//                              a membrane has no stiffness in compression)
#pragma once
#include <Eigen/Dense>

namespace sheet {

using Mat22 = Eigen::Matrix2d;

struct Material {
  double ks = 1.0;  // k = Y h / (1 - nu^2): N/mm with the thickness in it, MPa per unit thickness
  double nu = 0.5;
};

template <int R>
inline Mat22 green_strain(const Eigen::Matrix<double, R, 2> &F) {
  return 0.5 * (F.transpose() * F - Mat22::Identity());
}

inline double stvk_energy_density(const Mat22 &G, const Material &mat) {
  const double tr = G.trace();
  return 0.5 * mat.ks * ((1.0 - mat.nu) * G.squaredNorm() + mat.nu * tr * tr);
}

inline Mat22 stvk_stress(const Mat22 &G, const Material &mat) {
  return mat.ks * ((1.0 - mat.nu) * G + mat.nu * G.trace() * Mat22::Identity());
}

// d vec(P) / d vec(F) at F with stress S = stvk_stress(G(F)), symmetrised.
template <int R>
inline Eigen::Matrix<double, 2 * R, 2 * R> stvk_tangent(const Eigen::Matrix<double, R, 2> &F, const Mat22 &S,
                                                        const Material &mat) {
  using MatR2 = Eigen::Matrix<double, R, 2>;
  Eigen::Matrix<double, 2 * R, 2 * R> T;
  for (int b = 0; b < 2 * R; ++b) {  // column b: dP for the basis direction b of dF
    MatR2 dF = MatR2::Zero();
    dF(b % R, b / R) = 1.0;
    const Mat22 dG = 0.5 * (dF.transpose() * F + F.transpose() * dF);
    const MatR2 dP = dF * S + F * stvk_stress(dG, mat);
    T.col(b) = Eigen::Map<const Eigen::Matrix<double, 2 * R, 1>>(dP.data());
  }
  return 0.5 * (T + T.transpose());
}

// The sheet's PSD Hessian of Ψ in f = vec(F): the material term (PSD for
// nu < 1) plus the geometric term with S replaced by its tensile part.
template <int R>
inline Eigen::Matrix<double, 2 * R, 2 * R> stvk_tension_field_hessian(const Eigen::Matrix<double, R, 2> &F,
                                                                      const Mat22 &S, const Material &mat) {
  using VecF = Eigen::Matrix<double, 2 * R, 1>;
  using VecR = Eigen::Matrix<double, R, 1>;
  using MatRR = Eigen::Matrix<double, R, R>;
  Eigen::Matrix<double, 2 * R, 2 * R> H = Eigen::Matrix<double, 2 * R, 2 * R>::Zero();
  VecF g11, g22, g12;  // dG11/df, dG22/df, dG12/df
  g11 << F.col(0), VecR::Zero();
  g22 << VecR::Zero(), F.col(1);
  g12 << 0.5 * F.col(1), 0.5 * F.col(0);
  const double k = mat.ks, nu = mat.nu;
  H += k * (g11 * g11.transpose() + g22 * g22.transpose());
  H += k * nu * (g11 * g22.transpose() + g22 * g11.transpose());
  H += 2.0 * k * (1.0 - nu) * (g12 * g12.transpose());  // d2Psi/dG12^2, Psi holds 2*G12^2
  Eigen::SelfAdjointEigenSolver<Mat22> es(S);
  const Eigen::Vector2d lam = es.eigenvalues().cwiseMax(0.0);
  const Mat22 Sp = es.eigenvectors() * lam.asDiagonal() * es.eigenvectors().transpose();
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) H.template block<R, R>(R * i, R * j) += Sp(i, j) * MatRR::Identity();
  return H;
}

}  // namespace sheet
