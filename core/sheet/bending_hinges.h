// Discrete bending of the sheet on its interior edges (hinges), flat at rest:
//   E = 1/2 k_e theta_e^2,  k_e = D 3|e|^2 / (A1 + A2),  D = Y h^3 / (12 (1 - nu^2))
// (discrete shells, Grinspun et al. 2003; rest quantities from the flat sheet).
//
// The thesis neglects bending (Fig 4.5), and so does fabsim by default. With
// `--bending` the sheet's physical D is added: the yielded membrane carries
// almost no tension, and without any bending stiffness hoop compression at the
// foot of a mold can fold the mesh at the element scale; the air pressure then
// pushes the flipped triangles outwards and the sheet runs away (seen on the
// truncated cone at 2 mm^2). Measured caveat: with bending on, the hemisphere's
// pattern did not converge from 2 to 1 mm^2 within the default hold steps (the
// attached fraction fell from 0.99 to 0.90), so it is not the default.
//
// Hinge (a, b | c, d): edge a-b, c opposite in triangle (a, b, c), d opposite
// in triangle (b, a, d). Gradient of the dihedral angle after Bridson et al.
// 2003; the Hessian is the Gauss-Newton k_e grad grad^T (PSD).
#pragma once
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <cmath>

namespace sheet {

using Vec12 = Eigen::Matrix<double, 12, 1>;
using Mat12 = Eigen::Matrix<double, 12, 12>;

// Signed dihedral angle (0 when flat) and its gradient w.r.t. (xa, xb, xc, xd).
inline double dihedral_angle(const Eigen::Vector3d &xa, const Eigen::Vector3d &xb, const Eigen::Vector3d &xc,
                             const Eigen::Vector3d &xd, Vec12 *grad) {
  Eigen::Vector3d e = xb - xa;
  Eigen::Vector3d n1 = (xb - xa).cross(xc - xa);  // triangle (a, b, c)
  Eigen::Vector3d n2 = (xa - xb).cross(xd - xb);  // triangle (b, a, d)
  double el = e.norm(), l1 = n1.squaredNorm(), l2 = n2.squaredNorm();
  if (el < 1e-14 || l1 < 1e-28 || l2 < 1e-28) {
    if (grad) grad->setZero();
    return 0.0;
  }
  Eigen::Vector3d m1 = n1 / std::sqrt(l1), m2 = n2 / std::sqrt(l2), eh = e / el;
  double theta = std::atan2(m1.cross(m2).dot(eh), m1.dot(m2));
  if (grad) {
    // Bridson et al.: opposite vertices move along their triangle's normal
    Eigen::Vector3d gc = -el * n1 / l1;
    Eigen::Vector3d gd = -el * n2 / l2;
    Eigen::Vector3d ga = -((xc - xb).dot(eh)) * n1 / l1 - ((xd - xb).dot(eh)) * n2 / l2;
    Eigen::Vector3d gb = ((xc - xa).dot(eh)) * n1 / l1 + ((xd - xa).dot(eh)) * n2 / l2;
    grad->segment<3>(0) = ga;
    grad->segment<3>(3) = gb;
    grad->segment<3>(6) = gc;
    grad->segment<3>(9) = gd;
  }
  return theta;
}

inline double hinge_energy_grad_hess(const Eigen::Vector3d &xa, const Eigen::Vector3d &xb,
                                     const Eigen::Vector3d &xc, const Eigen::Vector3d &xd, double k,
                                     Vec12 *grad, Mat12 *hess) {
  Vec12 g;
  double th = dihedral_angle(xa, xb, xc, xd, (grad || hess) ? &g : nullptr);
  if (grad) *grad = k * th * g;
  if (hess) *hess = k * g * g.transpose();
  return 0.5 * k * th * th;
}

}  // namespace sheet
