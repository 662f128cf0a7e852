// MJCF (MuJoCo XML) for a scene: the model the simulator compiles, and the file
// `--mjcf FILE` writes for MuJoCo's own viewer ("simulate scene.xml").
#pragma once

#include <string>

#include "scene/physics_settings.hpp"
#include "scene/scene.hpp"

namespace shelfpick {

/// Geom and body names used in the MJCF, so other stages can look them up.
std::string object_name(int id);  ///< "obj<id>"

/// Collision bits: shelf geoms use kShelfBits; objects kObjectBits. An object whose
/// contype/conaffinity is set to kKinematicBits collides with objects but not with the shelf.
constexpr int kShelfBits = 1, kObjectBits = 3, kKinematicBits = 2;

std::string to_mjcf(const Scene& scene, const PhysicsSettings& physics);

}  // namespace shelfpick
