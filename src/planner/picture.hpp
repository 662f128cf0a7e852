// The planner's picture of the pile, built once per plan (docs/planner.md, "The picture"):
//   1. one oriented box per segment (perception/box_estimate.hpp),
//   2. fitted to the photo by render and compare (perception/scene_fit.hpp),
//   3. released in the simulator (the held settling): a seen box that falls or tilts needs
//      support the view does not show, and boxes the camera cannot see are proposed there (from
//      the object set when it is known, else sized to the gap), placed where they change
//      nothing the camera sees; several such completions are kept, each brought to rest and
//      weighted by how little the seen boxes move on the way (how well it explains the photo),
//   4. hypotheses: the completions at rest, then copies spread by each box's own uncertainty,
//      settled, each with a weight.
// Feasibility by estimate, verification and the simulated look-ahead all read this one picture.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "perception/box_estimate.hpp"
#include "perception/segmenter.hpp"
#include "planner/verify.hpp"

namespace shelfpick::planner {

/// One way the seen boxes may be held up: the estimate with the hidden boxes it adds (after the
/// seen ones, EstimatedBox::hidden), brought to rest.
struct Completion {
  perception::SceneEstimate estimate;  ///< fitted; hidden boxes appended
  SettledHypothesis rest;              ///< its scene at rest
  int hidden = 0;                      ///< hidden boxes added
  double seen_motion_m = 0;            ///< the farthest a seen box moved on the way to rest
  double weight = 0;                   ///< normalised over the completions kept
};

struct ScenePicture {
  /// The estimate the plan works with: the best completion, its scene at rest, its residual
  /// against the photo measured there.
  perception::SceneEstimate estimate;
  std::vector<Completion> completions;  ///< best first
  /// Settled hypotheses (the first ones are the completions at rest), each with a weight
  /// (normalised over the usable ones). Empty unless asked for.
  std::vector<SettledHypothesis> hypotheses;
  std::vector<double> weights;
  std::vector<int> completion_of;  ///< which completion each hypothesis came from
  /// Boxes the held settling moved beyond CompletionConfig's motion (seen boxes needing support).
  std::vector<int> unsupported;
  double ms = 0, fit_ms = 0, rest_ms = 0, completion_ms = 0, hypotheses_ms = 0;
  int usable_hypotheses() const;
  /// The scene at rest of the estimate (what feasibility by estimate and the look-ahead use).
  const Scene& at_rest() const { return estimate.scene; }
};

/// Builds the picture from the plan's segments and depth image. `hypotheses`: how many settled
/// hypotheses to make (0: only the estimate at rest, for feasibility or the look-ahead).
ScenePicture build_picture(const std::vector<perception::Segment>& segments,
                           const cv::Mat& depth_mm, const CameraConfig& camera,
                           const VerifyConfig& config, int hypotheses);

/// Hidden boxes proposed under a seen one: one, or a stack of two of the same size, standing on
/// the shelf floor or on the estimated box below, and how far the seen box must rise to stand
/// on them (0 when they fit under it as estimated; at most 3 mm).
struct HiddenSupport {
  std::vector<SceneObject> boxes;
  double lift_m = 0;
};

/// The hidden boxes that would hold up seen box `box` of `estimate` (its scene as fitted): under
/// the box's centre of mass, on the floor or the highest estimated box below, sized from
/// `box_sizes` (any orientation, one or two stacked, whose height fits the gap under the box
/// within -12 / +3 mm) or, empty, to the gap,
/// placed as far back as the box's footprint allows, touching nothing and not seen by the
/// camera (it may show in a few pixels where the photo has the same depth). Best first (the
/// height nearest the gap), at most `max`.
std::vector<HiddenSupport> hidden_supports(const perception::SceneEstimate& estimate, int box,
                                           const cv::Mat& depth_mm, const CameraConfig& camera,
                                           const std::vector<Vec3>& box_sizes, int max);

}  // namespace shelfpick::planner
