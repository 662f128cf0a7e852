// What the robot's two tools can reach in the true scene: the suction cup on the target's face
// toward the opening, the rod on the support's top (or front) face. The simulator's judge of
// "can the robot do this at all", before any physics (docs/physics.md, "Tool access").
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common/json_util.hpp"
#include "scene/box_geometry.hpp"
#include "scene/scene.hpp"

namespace shelfpick::sim {

/// The two tools. The planner's FeasibilityConfig carries the same diameters (one tool model:
/// plan, trial, demo and serve set both from the same settings).
struct ToolConfig {
  double cup_diameter = 0.015;  ///< m, the suction cup's seal
  double cup_length = 0.10;     ///< m, the cup and its holder ahead of the wrist (a cylinder)
  double rod_diameter = 0.010;  ///< m
  /// A face within this of the tool's direction counts: the cup's face normal within it of the
  /// pull axis (-y), the rod's top face within it of horizontal.
  double max_face_tilt_deg = 30;
  /// 1: the rod may press the support's front face (toward +y) when no top-face patch can be
  /// reached (the planner's rule: top face first, else front face). 0: top face only.
  int rod_front_face = 1;
  double rod_gap = 0.001;  ///< m, the rod slides in this far above the support's top face
  /// m a tool's swept volume may overlap another box or the shelf: settled boxes touch with
  /// up to 0.21 mm of soft-contact overlap, so touching is not an obstruction.
  double tolerance = 0.0005;
  double patch_step = 0.002;  ///< m between the patch centres tried on a face
};

enum class Tool { none, cup, rod };
const char* to_string(Tool t);

/// Where a tool touches (shelf frame).
struct ToolContact {
  Vec3 point;        ///< centre of the contact patch
  Vec3 direction;    ///< unit: the cup's pull direction, the rod's press direction
  std::string face;  ///< "front" or "top"
};

struct Access {
  bool reachable = true;
  Tool tool = Tool::none;  ///< the tool that cannot reach (reachable false)
  std::string reason;      ///< why, e.g. "the target's front face (12 x 40 mm) is smaller ..."
  std::optional<ToolContact> cup, rod;
  /// "" when reachable, else "cup: <reason>" or "rod: <reason>".
  std::string why() const;
};

/// {"reachable", "tool", "reason", "cup", "rod"} (points in mm, shelf frame).
Json to_json(const Access& a);

/// Can the cup reach `target` and (with a support) the rod reach `support` in `scene`, each
/// through the opening without touching another box, the shelf, its top (z = height, the board
/// of the compartment above) or the other tool's path? Exact geometry on the scene's boxes; the
/// tools' swept volumes are square prisms of the tool's diameter (containing its cylinder).
Access tool_access(const Scene& scene, int target, std::optional<int> support,
                   const ToolConfig& config);

/// The swept volumes (shelf frame), square prisms of the tool's diameter grown by `margin`: a
/// tool of diameter `d` pushed along +y from outside the shelf to the patch centred at `point`
/// on a face with outward normal `normal` (the cup, and the rod on a front face) ...
OrientedBox front_path(const Vec3& point, const Vec3& normal, double d, const ToolConfig& config,
                       double margin = 0);
/// ... and the rod slid in horizontally `rod_gap` above a top face to a patch there.
OrientedBox top_path(const Vec3& point, const Vec3& normal, const ToolConfig& config,
                     double margin = 0);
/// The shelf's panels and the compartment's top board (z = height), named for messages.
std::vector<std::pair<OrientedBox, std::string>> shelf_obstacles(const Shelf& shelf);

/// Throws Error naming `context` for a value out of range.
void validate(const ToolConfig& config, const std::string& context);

}  // namespace shelfpick::sim
