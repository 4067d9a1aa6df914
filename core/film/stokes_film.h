// Stokes model of the floating film (thesis §3.3.2, eq 3.2): in 2D each
// velocity component solves Laplace's equation ∇²u = 0 on the film domain Ω,
// with Dirichlet data on both boundaries (eq 3.1: u = 0 on the taped frame Γv,
// the contact-line velocity on Γs). There is no divergence constraint: the
// film's thickness absorbs the area change (§3.3.4).
//
// Discretisation (§3.3.5): P1 finite elements on a triangle mesh. The
// stiffness matrix is the cotangent Laplacian, K_ij = Σ_T (e_i·e_j)/(4|T|),
// e_i the edge of T opposite corner i. Dirichlet vertices are eliminated:
// K_ff u_f = -K_fb u_b, one sparse LDLᵀ factorisation for all components.
#pragma once
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace film {

using RowMatXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using SpMat = Eigen::SparseMatrix<double>;

// P1 stiffness (n,n) of the 2D mesh V2 (n,2) [mm], F (m,3): positive
// semi-definite, dimensionless. Throws std::invalid_argument on a triangle
// with (numerically) zero area: its gradients do not exist.
SpMat p1_stiffness(const double *V2, int n, const int32_t *F, int m);

struct StokesSolution {
  RowMatXd U;            // (n,d) velocities, e.g. mm/s; 0 at vertices in no triangle
  double residual = 0;   // max|K_ff u_f - b| / max|b|
  int n_free = 0;        // vertices solved for
};

// ∇²u = 0 with u = values on the vertices `fixed` (k,), values (k,d), every
// column one component. Throws std::invalid_argument on an index out of range
// or a non-finite input, std::runtime_error when K_ff is singular (a film
// piece without any boundary value).
StokesSolution laplace_p1_dirichlet(const double *V2, int n, const int32_t *F, int nf, const int32_t *fixed, int k,
                                    const double *values, int d);

}  // namespace film
