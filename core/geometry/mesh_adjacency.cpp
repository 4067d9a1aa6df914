// Adjacency of a triangle mesh (geometry/mesh_adjacency.h).
#include "geometry/mesh_adjacency.h"

#include <algorithm>

namespace geometry {

void build_mesh_topology(int n_vertices, const RowMatX3i &F, MeshTopology &t) {
  const int n = n_vertices, m = int(F.rows());
  t.F = F;
  // faces around each vertex (counting sort), as (face, corner)
  std::vector<int> &vo = t.vf_off, &vc = t.vf_corner;
  vo.assign(n + 1, 0);
  for (int f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k) ++vo[F(f, k) + 1];
  for (int i = 0; i < n; ++i) vo[i + 1] += vo[i];
  vc.resize(vo[n]);
  {
    std::vector<int> fill(vo.begin(), vo.end() - 1);
    for (int f = 0; f < m; ++f)
      for (int k = 0; k < 3; ++k) vc[fill[F(f, k)]++] = 3 * f + k;
  }
  // One pass per vertex i over its half-edges: each incident face (f, corner k)
  // gives the neighbour next to i (half-edge i -> j in f) and the one before
  // it (j -> i in f). Sorted by neighbour, they give the one-ring, the
  // Laplacian row with its diagonal, every face's slots into that row, and
  // the face across each edge (one face with i -> j and one with j -> i).
  struct Item {
    int j;     // neighbour
    int f, k;  // face and the corner of i in it
    bool next; // j follows i in f (i -> j), else precedes it (j -> i)
  };
  std::vector<Item> items;
  OneRing &r = t.ring;
  r.off.assign(n + 1, 0);
  r.nbr.clear();
  r.nbr.reserve(vc.size());
  t.lap_off.assign(n + 1, 0);
  t.lap_col.clear();
  t.lap_col.reserve(vc.size() + n);
  t.lap_diag.assign(n, 0);
  t.slot.resize(m, 6);
  t.face_nbr.setConstant(m, 3, -1);
  for (int i = 0; i < n; ++i) {
    items.clear();
    for (int q = vo[i]; q < vo[i + 1]; ++q) {
      const int f = vc[q] / 3, k = vc[q] % 3;
      items.push_back({F(f, (k + 1) % 3), f, k, true});
      items.push_back({F(f, (k + 2) % 3), f, k, false});
    }
    std::sort(items.begin(), items.end(), [](const Item &a, const Item &b) { return a.j < b.j; });
    t.lap_off[i] = int(t.lap_col.size());
    bool diag = false;
    for (size_t a = 0; a < items.size();) {
      size_t b = a;
      while (b < items.size() && items[b].j == items[a].j) ++b;
      const int j = items[a].j;
      if (!diag && j > i) {
        t.lap_diag[i] = int(t.lap_col.size());
        t.lap_col.push_back(i);
        diag = true;
      }
      const int pos = int(t.lap_col.size());
      t.lap_col.push_back(j);
      r.nbr.push_back(j);
      int n_next = 0, n_prev = 0, f_next = -1, k_next = -1, f_prev = -1;
      for (size_t c = a; c < b; ++c) {
        const Item &it = items[c];
        // half-edge i -> j is the edge opposite corner k+2 of f (its (i, j) slot);
        // j -> i is the edge opposite corner k+1 (its (i, j) slot is the second)
        if (it.next) {
          t.slot(it.f, 2 * ((it.k + 2) % 3)) = pos;
          ++n_next;
          f_next = it.f;
          k_next = it.k;
        } else {
          t.slot(it.f, 2 * ((it.k + 1) % 3) + 1) = pos;
          ++n_prev;
          f_prev = it.f;
        }
      }
      if (n_next == 1 && n_prev == 1) t.face_nbr(f_next, k_next) = f_prev;
      a = b;
    }
    if (!diag) {
      t.lap_diag[i] = int(t.lap_col.size());
      t.lap_col.push_back(i);
    }
    r.off[i + 1] = int(r.nbr.size());
  }
  t.lap_off[n] = int(t.lap_col.size());
}

}  // namespace geometry
