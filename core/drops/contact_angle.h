// Contact angle at the contact line (thesis §2.3.3, eq 2.8), the third
// operator of a step (Fig 2.2):
//
//     f = α (θ - θr) n_p  for θ < θr,   f = α (θ - θa) n_p  for θ > θa,   0 between
//
// θ the angle between the solid normal and the liquid normal n_L at a contact
// point, n_p the unit projection of n_L onto the solid.
// Inputs: the drop mesh (X [mm], v [mm/s], attached vertices, solid normals
// and velocities), θr, θa [rad], α [mm/s² per rad], dt [s], pin_speed [mm/s].
// Outputs: v += f dt, x += f dt² in place (pinned points inside the band);
// ContactAngles (the contact points and θ [rad]).
#pragma once
#include <vector>

#include "drops/drop_mesh.h"

namespace drops {

// §2.3.3: contact points are attached vertices with a non-attached neighbour.
// At each, the liquid normal n_L is the area-weighted normal of its incident
// liquid faces (faces with a non-attached corner); the angle θ between the
// solid normal and n_L estimates the contact angle. The boundary force of
// eq 2.8 along n_p (n_L projected on the solid) with receding θr and advancing
// θa angles and gain α [mm/s² per rad] updates v += f dt, x += f dt².
// apply = false only measures. Output: the contact vertices and their angles.
struct ContactAngles {
  std::vector<int> vertex;
  std::vector<double> theta;  // radians
  int sliding = 0;             // inside the band but sliding faster than pin_speed: not pinned
};
ContactAngles contact_angle(DropMesh &mesh, double theta_r, double theta_a, double alpha, double dt, bool apply,
                            double pin_speed);

}  // namespace drops
