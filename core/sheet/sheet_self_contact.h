// Self-contact of the thermoforming sheet: a log barrier on the unsigned
// distances between non-incident primitives of the sheet, in the spirit of
// Incremental Potential Contact (Li et al. 2020). The thesis leaves self-contact
// out (§4.7); on molds with legs, bellies and thin parts the sheet then passes
// through itself, where a real sheet folds onto itself and forms a web.
//
//   Π_sc(x) = Σ_pairs b(d_k(x)),   b(d) = -κ (d - d̂)² ln(d / d̂)  for 0 < d < d̂, else 0
//
// Pairs are point-triangle (a vertex and a triangle not containing it) and
// edge-edge (two edges sharing no vertex); d_k is their unsigned distance.
// With the closest-point parameters (barycentrics, segment parameters) w held
// at their optimum, d = |Σ w_i x_i| and ∇_{x_i} d = w_i n (n the unit vector
// between the closest points) is exact (envelope theorem). The Hessian kept is
// the Gauss-Newton part b''(d) (w wᵀ) ⊗ (n nᵀ), PSD since b'' > 0 below d̂; the
// dropped part b'(d) ∇²d is negative semi-definite (b' < 0, ∇²d ⪰ 0).
// An edge-edge pair's barrier is scaled by a mollifier of the edges' angle,
// m(sin²θ), 0 for parallel edges and 1 beyond ~1.8° (IPC §4.3): the distance of
// nearly parallel edges is not smooth, and layers pressed flat onto each other
// in a web have many of them; their point-triangle pairs hold such layers apart.
//
// Intersection-free steps: starting from d > 0, every Newton step is capped by
// additive continuous collision detection (conservative advancement, Li et al.
// 2021): along x + t dx a pair's distance falls at most as fast as the bound L
// on its vertices' relative speed, so advancing t by 0.9 d / L, re-measuring,
// and stopping once d < 0.1 d(0) keeps d > 0 on the whole segment.
//
// Units mm, N. Inputs: positions (n,3) row-major [mm], faces (m,3), fixed (n,)
// (clamped or attached vertices: obstacles, a pair of only fixed vertices is
// skipped). Outputs as documented per function.
#pragma once
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Sparse>

namespace sheet {

// The sheet's primitives, built once per solve.
struct SelfContactMesh {
  int n = 0, m = 0;
  const int *faces = nullptr;   // (m,3)
  const bool *fixed = nullptr;  // (n,) may be null: all free
  std::vector<int> edges;       // (ne,2) the unique edges, a < b
};

void build_self_contact_mesh(int n, int m, const int *faces, const bool *fixed, SelfContactMesh &M);

// kind 0: vertex v[0] and triangle (v[1], v[2], v[3]); kind 1: edge (v[0], v[1])
// and edge (v[2], v[3]).
struct ContactPair {
  int kind = 0;
  int v[4] = {0, 0, 0, 0};
};

// The pairs whose bounding boxes over the motion from xa to xb (n,3) (xb may
// equal xa: static boxes) come closer than `inflate` [mm] in the max-norm: a
// superset of every pair whose distance drops below `inflate` somewhere on the
// linear motion xa -> xb. Incident pairs and pairs of fixed vertices only are
// left out; static boxes (xa == xb, the same pointer) keep only the pairs
// closer than `inflate`. Without duplicates.
void self_contact_candidates(const SelfContactMesh &M, const double *xa, const double *xb, double inflate,
                             std::vector<ContactPair> &out);

// Unsigned distance [mm] of one pair at x (n,3); w (4) the closest-point
// weights with Σ w_i x_i = d n, and n (unit; any unit vector when d = 0).
double pair_distance(const ContactPair &c, const double *x, double w[4], Eigen::Vector3d *n);

// b(d) and its first two derivatives (d in mm, energy N mm); 0 for d >= d̂,
// +inf for d <= 0.
double barrier(double d, double dhat, double kappa, double *db = nullptr, double *d2b = nullptr);

struct BarrierSum {
  double energy = 0.0;  // N mm, +inf if some pair has d <= 0
  int active = 0;       // pairs with d < d̂
  double min_distance = std::numeric_limits<double>::infinity();  // over the pairs given [mm]
};

// Π_sc over `pairs` at x (n,3). With g: adds its gradient (3n) [N]. With H and
// free_id (vertex -> free index or -1): appends the Gauss-Newton Hessian's
// free-free 3x3 blocks as triplets (rows/cols 3*free_id + r).
BarrierSum self_contact_barrier(const std::vector<ContactPair> &pairs, const double *x, double dhat, double kappa,
                                std::vector<double> *g, std::vector<Eigen::Triplet<double, int>> *H,
                                const std::vector<int> *free_id);

// The largest t in [0, t_max] such that on x + s dx, s in [0, t], every pair
// keeps d > 0 (each pair at least 0.1 of its starting distance): additive CCD.
// x, dx (3n) [mm]. Pairs already at d <= 0 give 0.
double self_contact_step_bound(const std::vector<ContactPair> &pairs, const double *x, const double *dx, double t_max);

// For a move made outside Newton, xa -> xb (n,3): the additive-CCD bound t of
// the whole linear motion (1: safe) and, in blocked (n,), the moving vertices
// of the pairs (those within d̂ [mm] somewhere on the move) that would come
// closer than half of min(start distance, d̂): a move may bring layers into
// contact, never deep into the barrier or through each other.
double self_contact_motion_bound(const SelfContactMesh &M, const double *xa, const double *xb, double dhat,
                                 std::vector<char> *blocked);

// The smallest distance [mm] over the pairs closer than `radius` at x
// (+inf if none), and their number.
double self_contact_min_distance(const SelfContactMesh &M, const double *x, double radius, int *count);

// Π_sc as a term of one load step's Newton solve (sheet/quasistatic_forming_step.cpp).
// Each iteration's step selects, from a Verlet list of candidates (built with
// a margin beyond d̂ and rebuilt once the sheet has moved half of it), the
// pairs that can come within d̂ for some α of the line search: the trials'
// energies and the next iterate's gradient and Hessian see every active pair.
class SelfContactTerm {
 public:
  using SpMat = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;
  // dhat <= 0 or kappa <= 0: off. x0 (n,3) the solve's start.
  void begin(int n, int m, const int *faces, const bool *fixed, const double *x0, double dhat, double kappa);
  bool on() const { return on_; }
  // Π_sc at x over the selected pairs; adds the gradient into g (3n) when
  // given; with free_id, also the free-DOF Hessian (size nfree3) as hessian().
  double add(const std::vector<double> &x, std::vector<double> *g, const std::vector<int> *free_id, int nfree3);
  // The Hessian of the last add with free_id (null: no active pair).
  const SpMat *hessian() const { return has_h_ ? &H_ : nullptr; }
  // The step α in [0, alpha0] along dx (3n, zero on fixed vertices) from x
  // that keeps every pair apart; selects the pairs of this step.
  double cap_step(const std::vector<double> &x, const std::vector<double> &dx, double alpha0);
  int max_active = 0;                                             // most pairs within d̂ at an iterate
  double min_distance = std::numeric_limits<double>::infinity();  // smallest pair distance at an iterate [mm]
  int capped_steps = 0;                                           // iterations whose step CCD shortened
  int rebuilds = 0;                                               // candidate searches after the first
  double time_search = 0.0, time_ccd = 0.0, time_barrier = 0.0;  // s: candidates, step caps, energy terms

 private:
  void select_near(const std::vector<double> &x, const std::vector<double> &dx, double alpha0);
  bool on_ = false, has_h_ = false, reusable_ = false;
  double dhat_ = 0.0, kappa_ = 0.0, margin_ = 0.0;
  SelfContactMesh mesh_;
  std::vector<ContactPair> pairs_, near_;
  std::vector<Eigen::Triplet<double, int>> trip_;
  std::vector<double> xb_, x_built_, zero_;
  SpMat H_;
};

}  // namespace sheet
