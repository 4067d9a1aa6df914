// Python bindings of the topology operators of a drop step (thesis §2.4):
// remeshing and pinch-off, merge detection, mesh health, fold repair and the
// last-resort resampling.
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <nanobind/eigen/dense.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "bindings/bindings.h"
#include "drops/fold_repair.h"
#include "drops/merge_detection.h"
#include "drops/mesh_health.h"
#include "drops/remesh.h"
#include "drops/resample.h"

void bind_drop_remesh(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_remesh",
      [](DropMesh &mesh, double l_min, double l_max, double patch_weight, bool flips, bool split_necks,
         int max_operations) {
        if (!(l_min > 0) || !(l_max > 2 * l_min))
          throw std::invalid_argument("remesh: need 0 < l_min and l_max > 2 l_min (thesis: l_max = 3 l_min)");
        if (!(patch_weight > 0)) throw std::invalid_argument("remesh: patch_weight must be > 0");
        RemeshParams p;
        p.l_min = l_min;
        p.l_max = l_max;
        p.patch_weight = patch_weight;
        p.flips = flips;
        p.split_necks = split_necks;
        p.max_operations = max_operations;
        RemeshStats st;
        {
          nb::gil_scoped_release r;
          st = remesh(mesh, p);
        }
        nb::dict d;
        d["collapses"] = st.collapses;
        d["splits"] = st.splits;
        d["flips"] = st.flips;
        d["pinch_offs"] = st.pinch_offs;
        d["tetrahedra_removed"] = st.tetrahedra_removed;
        d["fragments_removed"] = st.fragments_removed;
        d["refused_collapses"] = st.refused_collapses;
        d["drops_before"] = st.drops_before;
        d["drops_after"] = st.drops_after;
        d["volume_removed"] = st.volume_removed;
        d["capped"] = st.capped;
        return d;
      },
      nb::arg("mesh"), nb::arg("l_min"), nb::arg("l_max"), nb::arg("patch_weight") = 1.0, nb::arg("flips") = true,
      nb::arg("split_necks") = true, nb::arg("max_operations") = -1,
      "§2.4.1 remeshing: heap-ordered collapse of edges shorter than l_min and split of edges longer\n"
      "than l_max [mm] (lengths weighted by patch_weight inside contact patches, Fig 2.10), then\n"
      "Delaunay flips; the contact line is never flipped. With split_necks, §2.4.2 pinch-off (A-B-E\n"
      "cut, tetrahedron removal; components below the volume of a sphere of diameter 2 l_min are deleted\n"
      "as fragments). max_operations <= 0: 8 per face + 1000; splits are capped at one per\n"
      "face (capped = True when a cap stopped the pass). Returns operation counts and drops before/after.");
}

void bind_drop_intersect(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_intersecting_pairs",
      [](const DropMesh &mesh, bool cull_boxes) {
        nb::gil_scoped_release r;
        return intersecting_drops(mesh, cull_boxes);
      },
      nb::arg("mesh"), nb::arg("cull_boxes") = true,
      "§2.4.3: pairs (a, b), a < b, of drops whose boxes overlap and whose surfaces cross\n"
      "(edge-face tests on the faces inside the overlap box). cull_boxes=False: every pair, all faces.");
  m.def(
      "drop_bounds",
      [](const DropMesh &mesh) {
        RowMatX3d lo, hi;
        drop_bounds(mesh, lo, hi);
        return std::make_pair(lo, hi);
      },
      nb::arg("mesh"), "(lo, hi): (k,3) bounding box of each drop [mm]");
}

void bind_drop_mesh_check(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_mesh_health",
      [](const DropMesh &mesh) {
        MeshHealth h;
        {
          nb::gil_scoped_release r;
          h = mesh_health(mesh.V, mesh.F, &mesh.attached);
        }
        nb::dict d;
        d["non_manifold_edges"] = h.non_manifold_edges;
        d["inconsistent_edges"] = h.inconsistent_edges;
        d["inverted_faces"] = h.inverted_faces;
        d["degenerate_faces"] = h.degenerate_faces;
        d["non_finite_vertices"] = h.non_finite_vertices;
        d["unused_vertices"] = h.unused_vertices;
        d["min_angle_deg"] = h.min_angle_deg;
        return d;
      },
      nb::arg("mesh"),
      "Closed oriented 2-manifold check: non_manifold_edges (face count != 2), inconsistent_edges,\n"
      "inverted_faces (normal against the sum of its edge neighbours' normals; the contact line, a\n"
      "crease of the contact angle, is not compared across), degenerate_faces,\n"
      "non_finite_vertices, unused_vertices, min_angle_deg.");
}

void bind_drop_fold_repair(nb::module_ &m) {
  m.def(
      "drop_repair_folds",
      [](drops::DropMesh &mesh, int passes, double crease_deg, int grow_rings) {
        int found = 0, remaining = 0, creases = 0, grown = 0;
        {
          nb::gil_scoped_release r;
          found = drops::repair_folds(mesh, passes, &remaining, crease_deg, &creases, grow_rings, &grown);
        }
        nb::dict d;
        d["found"] = found;
        d["remaining"] = remaining;
        d["creases"] = creases;
        d["grown"] = grown;
        return d;
      },
      nb::arg("mesh"), nb::arg("passes") = 5, nb::arg("crease_deg") = 180.0, nb::arg("grow_rings") = 0,
      "Triangles turned over against their edge neighbours: their corners move to the one-ring\n"
      "centroid (attached ones within the solid plane) and take the one-ring mean velocity (local\n"
      "η, §2.3.1), up to `passes` times. Returns {found: folded triangles in the first pass, remaining:\n"
      "folded triangles left after the last, creases: free-surface edges with a dihedral above\n"
      "crease_deg (degrees, 180 = off) in the first pass; their faces' corners are moved the same way,\n"
      "grown: 1 when folds outlasted the corner moves and a second repair with the region grown by up to\n"
      "grow_rings rings of free vertices (0 = never) left fewer of them, and was kept}.");
}

void bind_drop_resample(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_winding_numbers",
      [](const RowMatX3d &V, const RowMatX3i &F, const RowMatX3d &X, double cluster) {
        for (int f = 0; f < F.rows(); ++f)
          for (int k = 0; k < 3; ++k)
            if (F(f, k) < 0 || F(f, k) >= V.rows()) throw std::invalid_argument("F: vertex index out of range");
        Eigen::VectorXd w;
        {
          nb::gil_scoped_release r;
          w = winding_numbers(V, F, X, cluster);
        }
        return w;
      },
      nb::arg("V"), nb::arg("F"), nb::arg("X"), nb::arg("cluster") = 0.0,
      "Generalized winding number of the closed triangle mesh (V, F) at the points X (k,3): the sum\n"
      "of the faces' signed solid angles (Van Oosterom-Strackee) / 4π; 1 inside, 0 outside a clean\n"
      "outward mesh. cluster > 0 [mm]: faces bucketed in cubes of that size, far cubes summed by their\n"
      "dipole term (what drop_resample uses, with 4 grid cells); 0: exact.");
  m.def(
      "drop_folded_faces",
      [](const DropMesh &mesh) {
        std::vector<int> f;
        {
          nb::gil_scoped_release r;
          f = folded_faces(mesh);
        }
        return f;
      },
      nb::arg("mesh"),
      "Faces whose unit normal points against the sum of their edge neighbours' (not compared across\n"
      "the contact line): the inverted faces of drop_mesh_health, as a list of face ids.");
  m.def(
      "drop_resample",
      [](DropMesh &mesh, const std::vector<int> &drops, double spacing) {
        ResampleStats st;
        {
          nb::gil_scoped_release r;
          st = resample_drops(mesh, drops, spacing);
        }
        nb::dict d;
        d["drops"] = st.drops;
        d["faces_before"] = st.faces_before;
        d["faces_after"] = st.faces_after;
        d["grid_nodes"] = st.grid_nodes;
        d["volume_before"] = st.volume_before;
        d["volume_after"] = st.volume_after;
        return d;
      },
      nb::arg("mesh"), nb::arg("drops"), nb::arg("spacing"),
      "Last-resort resampling (Müller 2009) of the listed drops (drop ids; drops with an attached\n"
      "vertex are skipped): inside/outside by the generalized winding number on a grid of `spacing` [mm]\n"
      "over each drop's box + 2 cells, the surface re-extracted by marching tetrahedra (closed,\n"
      "oriented, manifold; slivers left to the remeshing), velocities carried over from the old mesh,\n"
      "rest volumes kept. Returns {drops, faces_before, faces_after, grid_nodes, volume_before,\n"
      "volume_after}.");
}
