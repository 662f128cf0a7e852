// Render and compare: the scene estimate fitted to the photo (docs/planner.md, "Scene fit").
//
// Every estimated box is rendered with the observation's camera model (exact ray casting, as
// camera/render), and its pose (6 dof; the visible width and height too for a box sized from
// the view) is moved to minimise the robust residual between the rendered and the observed
// depth over its window: its own pixels, its silhouette's edges (a pixel its segment holds but
// the render gives to something else, or the reverse, costs as a depth mismatch does), and an
// overlap with another box or the shelf (in the last sweep). The boxes are fitted in turn, each
// against the others as they stand (Gauss-Seidel sweeps), so the fit is joint. The curvature of
// each box's residual says how well the photo pins it down (BoxFit sigmas): the hypotheses are
// spread by it.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "camera/camera.hpp"
#include "perception/box_estimate.hpp"
#include "perception/segmenter.hpp"

namespace shelfpick::perception {

struct FitConfig {
  bool enabled = true;
  /// A pixel's depth residual counts at most this (mm): robust to stray returns and to what the
  /// estimate lacks.
  double truncation_mm = 15;
  /// A pixel whose segment and render disagree on the box (an edge of the silhouette) costs this
  /// fraction of truncation_mm^2 on top of its depth residual.
  double label_weight = 0.05;
  /// Cost per mm^2 of overlap beyond overlap_m with another box or the shelf (the simulator's
  /// soft contacts let resting boxes overlap by about 0.2 mm).
  double penetration_weight = 200;
  double overlap_m = 0.0002;
  /// Gravity's prior on tilt: tilt_weight * min(tilt, tilt_prior_deg)^2 (degrees), so that a
  /// box lies flat unless the photo says otherwise and a leaning box is not pulled upright.
  double tilt_weight = 200;
  double tilt_prior_deg = 1.5;
  /// Pixels compared per box at most (the window is sampled with a stride that keeps to it).
  int max_pixels = 900;
  /// The window: the box's segment and its render's outline, widened by this (pixels at a 380 px
  /// focal length; scaled with the camera's).
  int margin_px = 4;
  /// Pattern search steps: the first and the last (m and degrees), halved in between.
  double step_m = 0.002, min_step_m = 0.000125;
  double step_deg = 0.8, min_step_deg = 0.05;
  int sweeps = 2;  ///< Gauss-Seidel passes over the boxes
  /// Boxes sized from the view (the object set unknown): width and height fitted too.
  bool fit_view_sizes = true;
  /// The image's depth scale measured on the shelf's returns (observed over rendered) and taken
  /// out before the boxes are fitted (a sensor's depth scale error moves every box along its ray).
  bool depth_scale = true;
  /// The sensor's edge dropout, as camera/noise.hpp's edge term models it: no return within
  /// this many pixels of a depth jump of more than edge_jump_mm. The compare expects no return
  /// where the render has such a jump (the simulator's default noise: 1 px; 0: not modelled).
  int edge_dropout_px = 1;
  double edge_jump_mm = 15;
  /// The depth noise (mm, sigma) the sigmas assume; 0: each box's own residual.
  double noise_mm = 0;
  /// The spread of the hypotheses is clamped to these (m, degrees).
  double min_sigma_m = 0.0005, max_sigma_m = 0.008;
  double min_sigma_deg = 0.2, max_sigma_deg = 3;
  void validate(const std::string& context) const;
};

/// Fits `estimate` (from estimate_scene on these segments and this depth) to the photo in place:
/// the boxes' poses (and view sizes), each box's residual and sigmas, the estimate's residual
/// before and after, the depth scale. Without config.enabled only the residuals are measured.
void fit_scene(SceneEstimate& estimate, const std::vector<Segment>& segments,
               const cv::Mat& depth_mm, const CameraConfig& camera, const FitConfig& config);

/// The residual of the estimate's scene as it stands (at rest, say) against the photo: each
/// box's residual_mm and the estimate's residual_mm are set (nothing moves).
void measure_residual(SceneEstimate& estimate, const std::vector<Segment>& segments,
                      const cv::Mat& depth_mm, const CameraConfig& camera, const FitConfig& config);

}  // namespace shelfpick::perception
