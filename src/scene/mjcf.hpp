// MJCF (MuJoCo XML) for a scene: the model the simulator compiles, and the file
// `--mjcf FILE` writes for MuJoCo's own viewer ("simulate scene.xml").
#pragma once

#include <string>

#include "scene/physics_settings.hpp"
#include "scene/scene.hpp"

namespace shelfpick {

/// Geom and body names used in the MJCF, so other stages can look them up.
std::string object_name(int id);  ///< "obj<id>"

/// Collision bits (contype = conaffinity; two geoms collide when their bits share one):
/// shelf and room floor kShelfBits; objects kObjectBits. During an extraction the held support
/// gets kSupportBits (objects only: not the shelf, not the target) and the target kTargetBits
/// (shelf and objects, not the support).
constexpr int kShelfBits = 1, kObjectBits = 3, kSupportBits = 2, kTargetBits = 5;

std::string to_mjcf(const Scene& scene, const PhysicsSettings& physics);

}  // namespace shelfpick
