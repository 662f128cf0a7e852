// The shelf compartment and the material of the objects.
//
// Shelf frame (used everywhere in shelfpick): origin at the front-centre of the shelf floor's
// top surface; x across (to the right as seen from the camera), y into the shelf from the open
// front, z up. The interior is x in [-width/2, width/2], y in [0, depth], z in [0, height].
#pragma once

#include <array>

#include "common/geometry.hpp"

namespace shelfpick {

struct Shelf {
  double width = 0.300;   ///< interior, m
  double depth = 0.300;   ///< interior, m
  double height = 0.500;  ///< interior, m
  double wall = 0.020;    ///< thickness of floor, back and side walls, m

  /// True if the point lies inside the interior (with a tolerance, m).
  bool contains(double x, double y, double z, double tol = 0.0) const {
    return x >= -width / 2 - tol && x <= width / 2 + tol && y >= -tol && y <= depth + tol &&
           z >= -tol && z <= height + tol;
  }
};

/// One static box of the shelf (floor, back, left or right wall), axis-aligned.
struct ShelfPanel {
  const char* name;
  Vec3 centre;
  Vec3 half_size;
};

/// The shelf's static geometry; the simulator and the camera both use exactly these boxes.
inline std::array<ShelfPanel, 4> shelf_panels(const Shelf& s) {
  const double hw = s.width / 2 + s.wall, hd = (s.depth + s.wall) / 2, hh = s.height / 2;
  return {{{"shelf_floor", {0, hd, -s.wall / 2}, {hw, hd, s.wall / 2}},
           {"shelf_back", {0, s.depth + s.wall / 2, hh}, {hw, s.wall / 2, hh}},
           {"shelf_left", {-(s.width + s.wall) / 2, hd, hh}, {s.wall / 2, hd, hh}},
           {"shelf_right", {(s.width + s.wall) / 2, hd, hh}, {s.wall / 2, hd, hh}}}};
}

/// Object material as given by the paper (PhysX terms). See docs/physics.md for the mapping
/// onto MuJoCo's single friction coefficient and soft contacts.
struct Material {
  double static_friction = 0.9;
  double dynamic_friction = 0.8;
  double restitution = 0.1;
  double density = 1.0;  ///< kg/m^3
};

}  // namespace shelfpick
