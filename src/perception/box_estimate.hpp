// Boxes from the depth image: one oriented box per segment in the shelf frame, a Scene the
// simulator can run (docs/planner.md, "Scene estimate").
//
// The visible faces give each box's orientation (the front face's normal, the top face's where
// it is seen) and the extents the camera sees. The hidden extents come from the object set when
// it is known (matched by the visible extents), else from what the view allows: the box reaches
// back to the shelf's back wall or to the box behind it, whichever is nearer. Overlaps the
// estimate would have are removed (the simulator cannot start from interpenetrating boxes).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "camera/camera.hpp"
#include "perception/segmenter.hpp"
#include "scene/scene.hpp"

namespace shelfpick::perception {

struct BoxEstimateConfig {
  /// The object set's box sizes (m, any order of the three extents; plan --objects); empty:
  /// unknown, the hidden extents are hypotheses.
  std::vector<Vec3> box_sizes;
  /// A known size matches when the visible extents exceed none of its extents by more than this
  /// (m) and the sum of their shortfalls is the smallest.
  double size_tolerance_m = 0.010;
  /// Unknown sizes: the hidden depth lies between the depth seen (at least this, m) and the
  /// space behind the front face.
  double min_depth_m = 0.02;
  /// Percentile (of the segment's points along each axis) taken as a face's edge: robust to
  /// noise and stray pixels.
  double edge_percentile = 0.02;
  /// A side of a segment counts as occluded (the box may extend there) when at least this
  /// fraction of its border pixels have a nearer return just beyond.
  double occluded_fraction = 0.3;
  /// Gap (m) left between boxes, and between boxes and the shelf, when overlaps are removed.
  double gap_m = 0.0005;
  void validate(const std::string& context) const;
};

/// One estimated box.
struct EstimatedBox {
  int segment = -1;    ///< the segment it was estimated from
  SceneObject object;  ///< size (box x = across, y = into the shelf, z = up) and pose
  bool size_from_set = false;
  std::string size_source;  ///< "object set" or "view"
  Vec3 seen;                ///< extents the camera saw along the box's axes, m
  /// The hidden depth's range (m): equal bounds when the object set gave it.
  double depth_min = 0, depth_max = 0;
  /// Which sides of the segment another surface hides (left, right, top, bottom).
  std::array<bool, 4> occluded{{false, false, false, false}};
  /// A box the camera does not see, proposed where the seen ones need support (segment -1).
  bool hidden = false;
  /// The render-and-compare fit (scene_fit.hpp): the RMS residual over its pixels (mm, -1 not
  /// measured), their count, and how well the photo pins the box down (1 sigma along the shelf
  /// axes, m, and about them, degrees).
  double residual_mm = -1;
  int residual_pixels = 0;
  Vec3 sigma_position_m{0.003, 0.003, 0.003};
  Vec3 sigma_rotation_deg{0.5, 0.5, 0.5};
};

struct SceneEstimate {
  Scene scene;  ///< object i is boxes[i] (its segment: boxes[i].segment)
  std::vector<EstimatedBox> boxes;
  double ms = 0;
  /// The fit (scene_fit.hpp): the photo's RMS residual over the object pixels before and after
  /// (mm, -1 not measured), the depth scale taken out (observed / rendered on the shelf), ms.
  double residual_before_mm = -1, residual_mm = -1;
  double depth_scale = 1;
  double fit_ms = 0;
  /// The scene object estimated from segment `id`, -1 if none.
  int object_of_segment(int id) const;
};

/// Estimates one box per segment (a segment with fewer than 10 points, or whose box still
/// overlaps another by more than 1.5 mm after the overlaps are removed and is the less seen of
/// the two, gets none). `depth_mm` is the image the segments came from (16-bit mm), `camera`
/// the frame planned with (the pose given or estimated).
SceneEstimate estimate_scene(const std::vector<Segment>& segments, const cv::Mat& depth_mm,
                             const CameraConfig& camera, const Shelf& shelf,
                             const BoxEstimateConfig& config);

/// Removes the overlaps of `scene`'s boxes with each other and with the shelf by the smallest
/// moves (objects marked in `trimmable` may instead lose hidden depth at the back), at most
/// `rounds` passes. Returns the deepest overlap left (m; <= 0 when none).
double separate_boxes(Scene& scene, const std::vector<bool>& trimmable, double gap_m,
                      int rounds = 6);

/// A hypothesis of the estimate: hidden depths drawn within their range (uniform), every box
/// moved in x and y and turned about z, then separated again. Hypothesis 0 is the estimate
/// itself. Spread "fit": each box by its own sigmas (EstimatedBox::sigma_*, how well the photo
/// pins it down, from the render-and-compare fit); "fixed": every box by N(0, position_sigma_m)
/// and N(0, yaw_sigma_deg).
struct HypothesisConfig {
  int count = 4;
  std::string spread = "fit";
  double position_sigma_m = 0.003;
  double yaw_sigma_deg = 0.5;  ///< 2 before issue 39 (the estimate's yaw error is 0.1-0.5 deg)
  void validate(const std::string& context) const;
};
Scene hypothesis(const SceneEstimate& estimate, const HypothesisConfig& config, int index,
                 std::uint64_t seed);

/// The estimate measured against the truth: per box matched to the true object under most of
/// its segment's pixels (trial::object_of_segment's rule).
struct EstimateError {
  int segment = -1, object = -1;
  double centre_mm = 0;        ///< centre distance
  double yaw_deg = 0;          ///< angle between the front faces' normals in the floor plane
  double tilt_deg = 0;         ///< angle between the up axes
  double extent_mm = 0;        ///< mean |extent difference| over the three axes (sorted sizes)
  double depth_extent_mm = 0;  ///< |hidden depth - true depth| (the true box's extent along y)
};
std::vector<EstimateError> estimate_errors(const SceneEstimate& estimate, const Scene& truth,
                                           const std::vector<Segment>& segments,
                                           const cv::Mat& true_instance);

/// Rendered-depth agreement: of the pixels where the observation or the estimate's render sees
/// an object, the fraction where both see one within `tolerance_mm` of each other.
double depth_iou(const cv::Mat& observed_depth, const cv::Mat& observed_objects,
                 const Observation& rendered, double tolerance_mm = 10);

/// The estimate's boxes drawn over the observed depth (BGR): each box's visible edges in its
/// segment's colour (segments_preview's palette).
cv::Mat estimate_preview(const cv::Mat& depth_mm, const SceneEstimate& estimate,
                         const std::vector<Segment>& segments, const CameraConfig& camera);

}  // namespace shelfpick::perception
