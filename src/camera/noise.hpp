// Depth noise models of structured-light sensors (for inspection and training augmentation).
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "common/rng.hpp"

namespace shelfpick {

/// All terms are off at 0. Spec string: "none", "default", or comma-separated terms
/// "gaussian=MM,dropout=P,scale=S,edge=PX" (see README "Depth noise").
struct NoiseModel {
  double gaussian_mm = 0;    ///< std. dev. of additive noise at 1 m; grows with depth^2
  double dropout = 0;        ///< fraction of pixels set to 0 (no return)
  double scale = 0;          ///< std. dev. of one multiplicative factor per image
  int edge_px = 0;           ///< no return within this many pixels of a depth jump
  double edge_jump_mm = 15;  ///< depth difference between neighbours that counts as an edge
  bool enabled() const { return gaussian_mm > 0 || dropout > 0 || scale > 0 || edge_px > 0; }
};

NoiseModel parse_noise(const std::string& spec, const std::string& context);
std::string to_string(const NoiseModel& model);

/// A noisy copy of a 16-bit depth image (mm, 0 = no return).
cv::Mat apply_noise(const cv::Mat& depth_mm, const NoiseModel& model, Rng& rng);

}  // namespace shelfpick
