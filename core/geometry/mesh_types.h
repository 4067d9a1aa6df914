// The array types of the triangle-mesh kernels: (n,3) positions and (m,3)
// vertex indices, row-major as numpy hands them over.
#pragma once
#include <Eigen/Core>
#include <Eigen/Sparse>

namespace geometry {

using RowMatX3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using RowMatX3i = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;
using SpMat = Eigen::SparseMatrix<double>;

}  // namespace geometry
