// Simulator settings that are part of a scene's MJCF (see docs/physics.md).
#pragma once

#include <string>

namespace shelfpick {

struct PhysicsSettings {
  double timestep = 0.002;        ///< s
  std::string solver = "Newton";  ///< MuJoCo solver: PGS, CG or Newton
  std::string cone = "elliptic";  ///< friction cone: pyramidal or elliptic
  int iterations = 50;
  double tolerance = 1e-10;
  int noslip_iterations = 5;        ///< MuJoCo's post-solver that removes friction creep
  double contact_timeconst = 0.01;  ///< solref[0], s (>= 2 timesteps)
  /// solref[1]. Empty value (< 0) means: derived from the restitution (docs/physics.md).
  double contact_dampratio = -1;
  double solimp_dmin = 0.95, solimp_dmax = 0.99, solimp_width = 0.001;
  double gravity = 9.81;  ///< m/s^2, along -z
  /// The room floor (a plane) lies this far below the shelf floor's top surface, m: a box that
  /// leaves the shelf stops there instead of falling forever.
  double room_floor_depth = 0.3;
};

/// Damping ratio of a mass-spring-damper whose coefficient of restitution is `restitution`:
/// e = exp(-zeta pi / sqrt(1 - zeta^2))  =>  zeta = -ln e / sqrt(pi^2 + ln^2 e).
double dampratio_for_restitution(double restitution);

}  // namespace shelfpick
