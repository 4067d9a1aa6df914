// Python bindings of the deformation operators of a drop step (thesis §2.3,
// Fig 2.2): external forces, mean-curvature flow, contact angle, volume
// correction, and the tangential relaxation.
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <nanobind/eigen/dense.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "bindings/bindings.h"
#include "bindings/ndarray_args.h"
#include "drops/contact_angle.h"
#include "drops/external_forces.h"
#include "drops/mean_curvature_flow.h"
#include "drops/tangential_relaxation.h"
#include "drops/volume_correction.h"

void bind_external_forces(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_gravity",
      [](DropMesh &mesh, nb::handle g_, double dt) {
        auto g = fabsim_args::array_arg<double>(g_, "g", {3});
        Eigen::Vector3d gv(g.data()[0], g.data()[1], g.data()[2]);
        nb::gil_scoped_release r;
        gravity_step(mesh, gv, dt);
      },
      nb::arg("mesh"), nb::arg("g"), nb::arg("dt"),
      "§2.3.1: v += g dt, x += v dt (g in mm/s², dt in s)");
  m.def(
      "drop_solid_contact",
      [](DropMesh &mesh, const DropSolids &solids, double dt, double friction, double tol) {
        SolidContactStats st;
        {
          nb::gil_scoped_release r;
          st = solid_contact(mesh, solids, dt, friction, tol);
        }
        nb::dict d;
        d["attached"] = st.attached;
        d["film_held"] = st.film_held;
        return d;
      },
      nb::arg("mesh"), nb::arg("solids"), nb::arg("dt"), nb::arg("friction") = 0.0, nb::arg("tol") = 1e-6,
      "§2.3.1: project penetrating vertices, inelastic update (eq 2.1), mark attached, friction\n"
      "(eq 2.2, deceleration `friction` mm/s²). A free vertex whose landing would turn a patch face out\n"
      "of the solid (the drop's upper surface on its own wetted patch) is held a tenth of an edge above\n"
      "it instead. Returns {attached, film_held}.");
  m.def(
      "drop_rigid_support",
      [](DropMesh &mesh, double dt) {
        nb::gil_scoped_release r;
        return rigid_support(mesh, dt);
      },
      nb::arg("mesh"), nb::arg("dt"),
      "Support of a solid carried through the drop: for each drop touching a solid, the part of its\n"
      "mean velocity that points into the solid (mean contact normal) is removed from its free\n"
      "vertices (x moved back accordingly). Returns the largest speed removed [mm/s].");
  m.def(
      "drop_viscous_damping",
      [](DropMesh &mesh, double dt, double mu, double eta) {
        nb::gil_scoped_release r;
        return viscous_damping(mesh, dt, mu, eta);
      },
      nb::arg("mesh"), nb::arg("dt"), nb::arg("mu"), nb::arg("eta"),
      "eq 2.3: v = (1 - mu dt) v + eta dt Δv (mu 1/s, eta mm²/s). Returns the eta used (capped for\n"
      "stability of the explicit Laplacian).");
}

void bind_mean_curvature_flow(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_mean_curvature_flow",
      [](DropMesh &mesh, double gamma, double dt, double tol, int max_iterations, bool update_velocity,
         double max_displacement, const std::string &preconditioner, bool non_wetting) {
        if (preconditioner != "ic" && preconditioner != "jacobi")
          throw std::invalid_argument("preconditioner: 'ic' (incomplete Cholesky, the thesis) or 'jacobi'");
        CurvatureFlowStats st;
        {
          nb::gil_scoped_release r;
          st = mean_curvature_flow(mesh, gamma, dt, tol, max_iterations, update_velocity, max_displacement,
                                   preconditioner == "jacobi", non_wetting);
        }
        nb::dict d;
        d["iterations"] = st.iterations;
        d["residual"] = st.residual;
        d["converged"] = st.converged;
        d["free_vertices"] = st.free_vertices;
        d["capped"] = st.capped;
        d["released"] = st.released;
        return d;
      },
      nb::arg("mesh"), nb::arg("gamma"), nb::arg("dt"), nb::arg("tol") = 1e-8, nb::arg("max_iterations") = 200,
      nb::arg("update_velocity") = true, nb::arg("max_displacement") = 0.0, nb::arg("preconditioner") = "ic",
      nb::arg("non_wetting") = false,
      "§2.3.2 eq 2.5: (M + gamma dt L) D = -gamma dt L X, IC-preconditioned CG, attached vertices\n"
      "held; X += D, v += D/dt if update_velocity; |D| per vertex capped at max_displacement (> 0). gamma [mm²/s]: a sphere follows r² = r0² - 4 gamma t.\n"
      "An attached vertex with no attached neighbour (a point contact) moves with the flow when it takes\n"
      "it off the solid and is detached; with non_wetting (θr = θa = 180°, no adhesion) so does every\n"
      "contact point. Returns {iterations, residual, converged, free_vertices, capped,\n"
      "released}.");
}

void bind_contact_angle(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_contact_angle",
      [](DropMesh &mesh, double receding_deg, double advancing_deg, double alpha, double dt, bool apply,
         double pin_speed) {
        ContactAngles c;
        {
          nb::gil_scoped_release r;
          const double k = M_PI / 180.0;
          c = contact_angle(mesh, receding_deg * k, advancing_deg * k, alpha, dt, apply, pin_speed);
        }
        Eigen::VectorXi v(c.vertex.size());
        Eigen::VectorXd t(c.theta.size());
        for (size_t i = 0; i < c.vertex.size(); ++i) {
          v[i] = c.vertex[i];
          t[i] = c.theta[i] * 180.0 / M_PI;
        }
        return nb::make_tuple(v, t, c.sliding);
      },
      nb::arg("mesh"), nb::arg("receding_deg"), nb::arg("advancing_deg"), nb::arg("alpha"), nb::arg("dt"),
      nb::arg("apply") = true, nb::arg("pin_speed") = INFINITY,
      "§2.3.3: contact points and their angles (degrees) between the solid normal and the area-\n"
      "weighted liquid normal; with apply, the boundary force of eq 2.8 (gain alpha mm/s² per rad)\n"
      "moves them: v += f dt, x += f dt². With a band (receding < advancing) a contact point inside it\n"
      "is pinned (its velocity along the solid, relative to it, set to zero and this step's slide undone)\n"
      "unless it already slides faster than pin_speed (mm/s), and, when all of a drop's contact points\n"
      "are pinned, so is the rest of its wetted patch.\n"
      "Returns (vertex indices, angles in degrees, contact points inside the band left sliding).");
}

void bind_volume_correction(nb::module_ &m) {
  using namespace drops;
  m.def(
      "drop_volume_correction",
      [](DropMesh &mesh, double dt, bool local, bool global) {
        VolumeStats st;
        {
          nb::gil_scoped_release r;
          st = volume_correction(mesh, dt, local, global);
        }
        nb::dict d;
        d["volume_before"] = st.volume_before;
        d["volume_after"] = st.volume_after;
        d["max_global_step"] = st.max_global_step;
        d["capped"] = st.capped;
        return d;
      },
      nb::arg("mesh"), nb::arg("dt"), nb::arg("local") = false, nb::arg("global_") = true,
      "§2.3.4: remove the rigid velocity, local (eq 2.9-2.11) and/or global (d = ΔV/A) correction,\n"
      "add the rigid velocity back. Returns {volume_before, volume_after, max_global_step}.");
}

void bind_tangential_relaxation(nb::module_ &m) {
  m.def(
      "drop_tangential_relaxation",
      [](drops::DropMesh &mesh, double lam) {
        nb::gil_scoped_release r;
        drops::tangential_relaxation(mesh, lam);
      },
      nb::arg("mesh"), nb::arg("lam") = 0.5,
      "Slide vertices a fraction lam towards their one-ring centroid, in the tangent plane (free\n"
      "vertices) or the solid plane (contact patch); contact points stay. Stand-in for §2.4.1\n"
      "remeshing; positions only.");

}
