// Depth noise models of structured-light sensors (for inspection and training augmentation).
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "common/rng.hpp"

namespace shelfpick {

/// All terms are off at 0. Spec string: "none", "default", or comma-separated terms
/// "gaussian=MM,dropout=P,scale=S,edge=PX" (see docs/planner.md, "Depth noise").
struct NoiseModel {
  double gaussian_mm = 0;    ///< std. dev. of additive noise at 1 m; grows with depth^2
  double dropout = 0;        ///< fraction of pixels set to 0 (no return)
  double scale = 0;          ///< std. dev. of one multiplicative factor per image
  int edge_px = 0;           ///< no return within this many pixels of a depth jump
  double edge_jump_mm = 15;  ///< depth difference between neighbours that counts as an edge
  bool enabled() const { return gaussian_mm > 0 || dropout > 0 || scale > 0 || edge_px > 0; }
};

NoiseModel parse_noise(const std::string& spec, const std::string& context);

/// A noise model with every term of `max` drawn uniformly from zero up to it (edge: 0..edge_px),
/// so that exact and clean depth are drawn too (segdata's images, train --noise-from-zero).
NoiseModel noise_from_zero(const NoiseModel& max, Rng& rng);
std::string to_string(const NoiseModel& model);

/// A noisy copy of a 16-bit depth image (mm, 0 = no return).
cv::Mat apply_noise(const cv::Mat& depth_mm, const NoiseModel& model, Rng& rng);

/// What a real structured-light sensor loses beyond noise (issue 18). Spec string: "none" or
/// comma-separated terms "shadow=BASELINE_M,labels=N".
struct SensorArtefacts {
  /// The projector sits this far to the camera's right (+x): pixels it cannot light, behind a
  /// nearer surface's left edge as the camera sees it, give no return. 0 = off.
  double shadow_baseline_m = 0;
  /// Dark printed labels: up to this many objects carry a patch (30-60 % of their outline's
  /// width and height, inside the object) without a return. 0 = off.
  int labels = 0;
  /// A dark (or out-of-range) shelf: its floor, walls and back give no return, only the
  /// objects do (the sensor of issue 18 saw its shelf so).
  bool dark_shelf = false;
  /// Printed bands (the real photos' dark print across a box): up to this many objects carry a
  /// band across their whole face, horizontal or vertical, 25-55 % of it wide, that returns
  /// nothing but 2-15 % speckles. 0 = off.
  int bands = 0;
  /// Text-like marks: up to this many objects carry 3-12 small dark strokes (2-8 px high, a
  /// few to 40 px long) without a return. 0 = off.
  int marks = 0;
  /// Seams: no return within this many pixels of a boundary between two objects of the
  /// instance map, flush ones included (the real flush stacks' 2-6 px seams). 0 = off.
  int seam_px = 0;
  /// Active stereo: the second camera sits this far to the right (+x, or to the left with
  /// stereo_left): what it cannot see, beside a nearer surface's edge, gives no return (the
  /// left-right check). 0 = off.
  double stereo_baseline_m = 0;
  bool stereo_left = false;
  /// Flying pixels: within this many pixels beside a depth jump (> 15 mm), on the far side,
  /// half of the pixels take a depth blended between the two surfaces. 0 = off.
  int flying_px = 0;
  bool enabled() const {
    return shadow_baseline_m > 0 || labels > 0 || dark_shelf || bands > 0 || marks > 0 ||
           seam_px > 0 || stereo_baseline_m > 0 || flying_px > 0;
  }
};
std::string to_string(const SensorArtefacts& artefacts);
SensorArtefacts parse_artefacts(const std::string& spec, const std::string& context);

/// Depth (16-bit mm) with the artefacts applied; `instance` (the render's instance map) places
/// the labels, `fx` (px) sizes the shadows. Apply before apply_noise (on the exact render).
cv::Mat apply_artefacts(const cv::Mat& depth_mm, const cv::Mat& instance, double fx,
                        const SensorArtefacts& artefacts, Rng& rng);

/// Depth range of an 8-bit image: 255 = near, 1 = far, 0 = no data (mm).
struct DepthRange {
  double near_mm = 0, far_mm = 0;
};

/// 8-bit grey (bright = near) -> 16-bit mm: v in 1..255 maps linearly onto FAR..NEAR, 0 stays 0.
cv::Mat depth_from_8bit(const cv::Mat& grey, const DepthRange& range);
/// The inverse (for making such images): 0 stays 0, depths outside the range are clamped, or
/// with `outside_is_no_return` 0 (as a sensor configured for that range stores them); with
/// `near_clips` too, what is nearer than the range is 255 all the same (the real sensor's near
/// clip: a hand held before the shelf).
cv::Mat depth_to_8bit(const cv::Mat& depth_mm, const DepthRange& range,
                      bool outside_is_no_return = false, bool near_clips = false);

/// The far end of an 8-bit range set for a pile: `far_mm`, or 10 mm beyond the 99th percentile
/// of the objects' exact depths (instance values 1 up to `end`, exclusive) where that is farther.
double far_end_for_objects(double far_mm, const cv::Mat& depth_mm, const cv::Mat& instance,
                           int end);

/// How an 8-bit depth image is read (plan, serve, segdata, the real-sensor trials): values
/// below 8 in a JPEG are its ringing around the black (no return); the near clip (255, and
/// 250-255 in a JPEG, whose blocks spread it) is "at the near end or nearer", not a depth, so
/// no return too; the rest maps onto the range (depth_from_8bit). Returns 16-bit mm.
cv::Mat read_8bit_depth(cv::Mat grey, const DepthRange& range, bool jpeg);

}  // namespace shelfpick
