// Block-Jacobi preconditioner with 3x3 blocks, one per vertex (x, y, z of a
// vertex of the thermoforming sheet, §4.3.2): M = blockdiag(A_kk), applied as
// z_k = A_kk^-1 r_k (Cholesky of each block; a block that is not positive
// definite falls back to its inverse diagonal).
//
// Input: A (3n,3n) symmetric, any Eigen matrix with coeff(). Its interface is
// the one Eigen's iterative solvers expect of a preconditioner (compute,
// solve, info), so it also works there.
#pragma once
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/StdVector>

namespace solvers {

// Why blocks: the contact and pressure terms couple a vertex's x, y, z
// strongly, which plain diagonal scaling ignores.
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

}  // namespace solvers
