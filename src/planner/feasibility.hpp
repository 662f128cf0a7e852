// Where the tools touch the objects, and whether the robot can do it ("if the robot's motion
// is out of the control range, we eliminate it and select the next best").
#pragma once

#include <optional>
#include <string>

#include <map>

#include "camera/camera.hpp"
#include "perception/segmenter.hpp"
#include "sim/access.hpp"

namespace shelfpick::planner {

struct FeasibilityConfig {
  /// m; the target's front face must hold this disk. 15 mm: the shipped object sets' smallest
  /// front faces are 20 mm high (a 30 mm cup, the paper's, fits only the 40 mm boxes). The one
  /// default of plan, trial and demo.
  double suction_diameter = 0.015;
  double rod_diameter = 0.010;  ///< m; the support's top or front face must hold this disk
  /// true: a face's disk is measured in metres on its fitted plane (the segment's pixels within
  /// face_plane_tolerance of it, each covering its footprint); false: the inscribed disk of the
  /// face's pixel mask, scaled by depth / focal length (before issue 31).
  bool metric_faces = true;
  double face_plane_tolerance = 0.002;  ///< m
  /// metric_faces: pixels without a return within this many pixels of the face count as face
  /// (a sensor loses the pixels straddling an edge; the default noise model loses 1).
  int face_edge_gap_px = 1;
  perception::Workspace tool_workspace = perception::shelf_workspace(Shelf{}, 0.0, 0.10, 0.0);
  /// m between the suction and support points. 0 since issue 31: the tools' paths are checked
  /// instead (check_tool_paths), as the simulator's tool model does; 0.05 before.
  double min_tool_distance = 0.0;
  double top_face_max_tilt_deg = 30;  ///< a face within this of horizontal counts as a top face
  /// A front face (the cup's, or the rod's when it presses in) within this of the pull axis,
  /// as the simulator's tool model (sim::ToolConfig::max_face_tilt_deg).
  double front_face_max_tilt_deg = 30;
  /// true: the cup's and the rod's swept volumes (sim/access.hpp's prisms, from the opening to
  /// their points) must hold fewer than path_min_points seen points of other segments, stay
  /// clear of the shelf and its top board, and not cross each other.
  bool check_tool_paths = true;
  int path_min_points = 5;
  /// The held support stops the target (the simulator's verdict "blocked") when at least
  /// `block_min_points` (for (b) `block_min_wedge_points`) of its points lie (a) in front of the
  /// target's front and inside its outline shrunk by `block_margin` (m) across and in height, or
  /// (b) on the target's top face (within `block_margin` below to `block_contact` above its plane)
  /// while that face rises toward the back by more than `block_rise` (m) between them and its far
  /// end: the target would be pulled up into the held support.
  double block_margin = 0.005;
  double block_contact = 0.010;
  double block_rise = 0.001;
  int block_min_points = 30;
  int block_min_wedge_points = 5;  ///< for (b): the contact on a top face is a thin strip
  /// The simulator's tool model (sim::tool_access) and pull-path test (pull_path_penetration)
  /// run on the scene estimated from the depth image, brought to rest (verify's "held"
  /// settling), next to the image rules above (issue 39):
  /// "image": the rules alone; "estimate": the simulator's tests on the estimate alone;
  /// "and": feasible when both say so; "or": when either does;
  /// "pull": the rules, and the support not in the pull path of the estimate's boxes;
  /// "or-pull": the rules or the estimate's tool access, and not blocked on the estimate.
  /// A candidate whose boxes were not estimated keeps the rules' verdict.
  std::string by_estimate = "image";
  /// The estimate's pull test: deeper than this (m) into the held support blocks (the
  /// simulator's ExtractionConfig::block_depth).
  double estimate_block_depth = 0.001;
};

/// Where a segment's points lie in the shelf frame.
struct SegmentExtent {
  double x_min = 1e9, x_max = -1e9, z_min = 1e9, z_max = -1e9;
  double y_front = 1e9;        ///< the nearest point to the open front (smallest y)
  double y_back = -1e9;        ///< the farthest (largest y)
  std::vector<Vec3> points;    ///< shelf frame, m
  bool has_top = false;        ///< a face within top_face_max_tilt_deg of horizontal
  Vec3 top_point, top_normal;  ///< its plane (shelf frame; normal upward)
  double top_y_max = -1e9;     ///< the far end of its points
};
/// `points` are depth_to_points of the depth image (camera frame).
SegmentExtent segment_extent(const perception::Segment& segment, const cv::Mat& points,
                             const CameraConfig& camera, const FeasibilityConfig& config);

/// Whether the support stands in the target's pull path (see FeasibilityConfig::block_margin).
bool support_in_pull_path(const SegmentExtent& target, const SegmentExtent& support,
                          const FeasibilityConfig& config);

struct ToolPoint {
  Vec3 point;      ///< camera frame, m
  Vec3 direction;  ///< unit, camera frame: pull direction (suction) or press direction (rod)
  double clear_diameter = 0;  ///< m, largest disk centred there that stays on the face
  std::string face;           ///< "front" or "top"
  /// metric_faces: other centres (camera frame) where the tool's disk fits on the face, nearest
  /// `point` first; the tool-path checks move `point` to the first with a clear path.
  std::vector<Vec3> alternatives;
};

/// Centre of the largest disk inside the target's front face; the pull direction is the face's
/// outward normal. nullopt if the face holds no pixel. `points`: depth_to_points of the depth
/// image (for metric_faces; empty: the pixel measure).
std::optional<ToolPoint> suction_point(const perception::Segment& target, const cv::Mat& points,
                                       const Intrinsics& k, const FeasibilityConfig& config);

/// The support's top face if it has one (pressed down), else its front face (pressed in).
std::optional<ToolPoint> support_point(const perception::Segment& support, const cv::Mat& points,
                                       const CameraConfig& camera, const FeasibilityConfig& config);

/// The simulator's tool model with the planner's diameters (one tool model).
sim::ToolConfig tool_model(const FeasibilityConfig& config);

/// What lies in the cup's path to `suction` on segment `target` (check_tool_paths): "" when
/// clear (`suction.point` is then the first of it and its alternatives with a clear path), else
/// the rule's reason. `extents` by segment id.
std::string cup_path_obstruction(ToolPoint& suction, int target,
                                 const std::map<int, SegmentExtent>& extents,
                                 const CameraConfig& camera, const FeasibilityConfig& config);
/// The same for the rod's path to `support` on segment `support_id`, and the rod's path
/// against the cup's.
std::string rod_path_obstruction(ToolPoint& support, int support_id, const ToolPoint& suction,
                                 const std::map<int, SegmentExtent>& extents,
                                 const CameraConfig& camera, const FeasibilityConfig& config);

/// Empty string if feasible, else the first failing rule.
std::string infeasibility(const std::optional<ToolPoint>& suction,
                          const std::optional<ToolPoint>& support, bool has_support,
                          const CameraConfig& camera, const FeasibilityConfig& config);

}  // namespace shelfpick::planner
