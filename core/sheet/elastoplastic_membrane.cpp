// The membrane element over a whole sheet (sheet/elastoplastic_membrane.h).
#include "sheet/elastoplastic_membrane.h"

namespace sheet {

namespace {

inline Mat22 mat22(const double *p) {
  Mat22 M;
  M << p[0], p[1], p[2], p[3];
  return M;
}

inline void store22(double *p, const Mat22 &M) {
  p[0] = M(0, 0); p[1] = M(0, 1); p[2] = M(1, 0); p[3] = M(1, 1);
}

inline Mat32 total_F(const double *x, const int *f, const Mat22 &Dm_inv) {
  Eigen::Vector3d x0(x + 3 * f[0]), x1(x + 3 * f[1]), x2(x + 3 * f[2]);
  return edge_matrix(x0, x1, x2) * Dm_inv;
}

}  // namespace

void membrane_stresses(const double *x, const int *faces, long m, const double *Dm_inv, const double *Fp,
                       const Material &mat, double *S, double *sv) {
#pragma omp parallel for schedule(static)
  for (long t = 0; t < m; ++t) {
    Mat32 F = total_F(x, faces + 3 * t, mat22(Dm_inv + 4 * t));
    Mat22 St = stress_resultant(F * mat22(Fp + 4 * t).inverse(), mat);
    store22(S + 4 * t, St);
    sv[t] = von_mises(St);
  }
}

void plastic_updates(const double *x, const int *faces, long m, const double *Dm_inv, const double *Fp,
                     const Material &mat, double s0, double khard, double *Fp_new, double *gamma, double *sv,
                     double *sy, bool *yielded) {
#pragma omp parallel for schedule(dynamic, 256)
  for (long t = 0; t < m; ++t) {
    Mat32 F = total_F(x, faces + 3 * t, mat22(Dm_inv + 4 * t));
    PlasticResult pr = plastic_update(F, mat22(Fp + 4 * t), mat, s0, khard);
    store22(Fp_new + 4 * t, pr.Fp);
    gamma[t] = pr.gamma;
    sv[t] = pr.sigma_v;
    sy[t] = pr.sigma_y;
    yielded[t] = pr.yielded;
  }
}

}  // namespace sheet
