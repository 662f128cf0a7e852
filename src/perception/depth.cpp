// Stage 1: the depth the segmenter works on (noise estimate, edge-preserving smoothing) and its
// back-projection to points in the camera frame.
#include <cmath>
#include <limits>

#include "common/error.hpp"
#include "perception/stages.hpp"

namespace shelfpick::perception {

namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
}  // namespace

double estimate_depth_noise_mm(const cv::Mat& depth_mm) {
  if (depth_mm.type() != CV_16UC1)
    throw Error("depth noise estimate: depth must be a 16-bit single-channel image (mm)");
  constexpr double kClip = 12.0;
  double sum = 0;
  long n = 0;
  auto add = [&](int a, int b, int c) {
    if (!a || !b || !c) return;
    const double d2 = double(a) - 2.0 * b + c;
    if (std::abs(d2) > kClip) return;
    sum += d2 * d2, ++n;
  };
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u) {
      const int d = depth_mm.at<std::uint16_t>(v, u);
      if (u > 0 && u + 1 < depth_mm.cols)
        add(depth_mm.at<std::uint16_t>(v, u - 1), d, depth_mm.at<std::uint16_t>(v, u + 1));
      if (v > 0 && v + 1 < depth_mm.rows)
        add(depth_mm.at<std::uint16_t>(v - 1, u), d, depth_mm.at<std::uint16_t>(v + 1, u));
    }
  return n ? std::sqrt(sum / n / 6.0) : 0.0;
}

int auto_smooth_radius(double noise_mm) {
  constexpr double kStart = 1.0, kTarget = 0.45;
  if (noise_mm <= kStart) return 0;
  int r = 0;
  while (r < 5 && noise_mm / (2 * r + 1) > kTarget) ++r;
  return r;
}

Smoothing smoothing_for(const cv::Mat& depth_mm, const SegmenterConfig& cfg) {
  Smoothing s;
  s.noise_mm = estimate_depth_noise_mm(depth_mm);
  if (cfg.smooth_radius_px >= 0) {
    s.radius_px = cfg.smooth_radius_px, s.range_mm = cfg.smooth_range_mm;
  } else {
    // From the measured noise, averaging only neighbours within 2.5 noise deviations, so that
    // faces a few mm apart in depth, as flush-looking neighbours often are, stay apart.
    s.radius_px = auto_smooth_radius(s.noise_mm), s.range_mm = 2.5 * s.noise_mm;
  }
  return s;
}

cv::Mat smooth_depth(const cv::Mat& depth_mm, int radius, double range_mm) {
  cv::Mat out(depth_mm.size(), CV_32FC1);
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u) {
      const int d0 = depth_mm.at<std::uint16_t>(v, u);
      if (d0 == 0 || radius == 0) {
        out.at<float>(v, u) = static_cast<float>(d0);
        continue;
      }
      double sum = 0;
      int n = 0;
      for (int dv = -radius; dv <= radius; ++dv)
        for (int du = -radius; du <= radius; ++du) {
          const int vv = v + dv, uu = u + du;
          if (vv < 0 || uu < 0 || vv >= depth_mm.rows || uu >= depth_mm.cols) continue;
          const int d = depth_mm.at<std::uint16_t>(vv, uu);
          if (d == 0 || std::abs(d - d0) > range_mm) continue;
          sum += d, ++n;
        }
      out.at<float>(v, u) = static_cast<float>(sum / n);
    }
  return out;
}

cv::Mat depth_to_points(const cv::Mat& depth_mm, const Intrinsics& k) {
  if (depth_mm.type() != CV_16UC1 && depth_mm.type() != CV_32FC1)
    throw Error("depth_to_points: depth must be 16-bit or float (mm)");
  cv::Mat depth;
  depth_mm.convertTo(depth, CV_32FC1);
  cv::Mat pts(depth_mm.size(), CV_32FC3);
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u) {
      const float d = depth.at<float>(v, u);
      if (d == 0) {
        pts.at<cv::Vec3f>(v, u) = {kNaN, kNaN, kNaN};
        continue;
      }
      const double z = d / 1000.0;
      pts.at<cv::Vec3f>(v, u) = {float((u - k.cx) * z / k.fx), float((v - k.cy) * z / k.fy),
                                 float(z)};
    }
  return pts;
}

namespace stages {

void check_depth(const cv::Mat& depth, const Intrinsics& k, const std::string& what) {
  if (depth.empty() || depth.type() != CV_16UC1)
    throw Error(what + ": depth must be a 16-bit single-channel image (mm)");
  if (depth.cols != k.width || depth.rows != k.height)
    throw Error(what + ": image is " + std::to_string(depth.cols) + " x " +
                std::to_string(depth.rows) + " but the intrinsics say " + std::to_string(k.width) +
                " x " + std::to_string(k.height));
  if (cv::countNonZero(depth) == 0) throw Error(what + ": depth image has no valid pixel (all 0)");
}

cv::Mat smoothed(const cv::Mat& depth_mm, const SegmenterConfig& cfg, Smoothing* applied) {
  const Smoothing s = smoothing_for(depth_mm, cfg);
  if (applied) *applied = s;
  return smooth_depth(depth_mm, s.radius_px, s.range_mm);
}

}  // namespace stages
}  // namespace shelfpick::perception
