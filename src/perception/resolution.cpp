// Stage 0: the working resolution. An image larger than the segmenter's bound (max_width_px x
// max_height_px) is segmented at 1/k of its size, k the smallest whole factor that fits it, and
// the segments' masks are brought back to the input's pixels: every output stays in them.
#include <algorithm>
#include <cmath>
#include <vector>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

namespace {
constexpr double kSimulatorFocalPx = 380;  ///< working_focal_px auto for 16-bit depth
}  // namespace

int working_factor(const cv::Size& size, const Intrinsics& intrinsics, const SegmenterConfig& cfg) {
  int k = 1;
  const double focal = cfg.working_focal_px < 0 ? kSimulatorFocalPx : cfg.working_focal_px;
  if (focal > 0)
    // The nearest whole ratio, halves rounded down (1.5 times the focal length is kept).
    k = std::max(k,
                 static_cast<int>(std::ceil(std::max(intrinsics.fx, intrinsics.fy) / focal - 0.5)));
  if (cfg.max_width_px > 0) k = std::max(k, (size.width + cfg.max_width_px - 1) / cfg.max_width_px);
  if (cfg.max_height_px > 0)
    k = std::max(k, (size.height + cfg.max_height_px - 1) / cfg.max_height_px);
  return k;
}

SegmenterConfig at_working_focal(const SegmenterConfig& cfg, const Intrinsics& working) {
  SegmenterConfig c = cfg;
  const double f = std::max(working.fx, working.fy);
  if (cfg.counts_focal_px <= 0 || f <= cfg.counts_focal_px) return c;
  const double area = (f / cfg.counts_focal_px) * (f / cfg.counts_focal_px);
  const auto scaled = [&](int n) { return static_cast<int>(std::lround(n * area)); };
  c.min_cluster = scaled(cfg.min_cluster);
  c.min_face_pixels = scaled(cfg.min_face_pixels);
  c.min_segment_pixels = scaled(cfg.min_segment_pixels);
  return c;
}

cv::Mat decimate_depth(const cv::Mat& depth_mm, int k) {
  const int h = depth_mm.rows / k, w = depth_mm.cols / k;
  cv::Mat out(h, w, CV_16UC1, cv::Scalar(0));
  std::vector<std::uint16_t> block;
  block.reserve(static_cast<std::size_t>(k) * k);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      block.clear();
      for (int dv = 0; dv < k; ++dv)
        for (int du = 0; du < k; ++du) {
          const std::uint16_t d = depth_mm.at<std::uint16_t>(v * k + dv, u * k + du);
          if (d) block.push_back(d);
        }
      if (block.size() * 2 < static_cast<std::size_t>(k) * k) continue;  // mostly no return
      auto mid = block.begin() + static_cast<long>(block.size() / 2);
      std::nth_element(block.begin(), mid, block.end());
      out.at<std::uint16_t>(v, u) = *mid;
    }
  return out;
}

Intrinsics decimated(const Intrinsics& k_full, int k, const cv::Size& small) {
  Intrinsics s = k_full;
  s.width = small.width, s.height = small.height;
  s.fx = k_full.fx / k, s.fy = k_full.fy / k;
  // A working pixel stands for a k x k block; its centre is at k * u + (k - 1) / 2.
  s.cx = (k_full.cx - (k - 1) / 2.0) / k;
  s.cy = (k_full.cy - (k - 1) / 2.0) / k;
  return s;
}

namespace {
/// A working-size mask at the input's size: pixel (v, u) takes block (v / k, u / k) (the last
/// block's where the size is not a multiple of k).
cv::Mat upscale_mask(const cv::Mat& small, const cv::Size& full, int k) {
  cv::Mat out(full, CV_8UC1);
  for (int v = 0; v < full.height; ++v)
    for (int u = 0; u < full.width; ++u)
      out.at<std::uint8_t>(v, u) =
          small.at<std::uint8_t>(std::min(v / k, small.rows - 1), std::min(u / k, small.cols - 1));
  return out;
}
}  // namespace

void upscale_segments(std::vector<Segment>& segments, const cv::Mat& small_depth,
                      const cv::Mat& full_depth, int k, double same_surface_mm) {
  const int hs = small_depth.rows, ws = small_depth.cols;
  cv::Mat small_label(small_depth.size(), CV_32SC1, cv::Scalar(-1));
  for (std::size_t i = 0; i < segments.size(); ++i)
    small_label.setTo(static_cast<int>(i), segments[i].mask);
  cv::Mat full_label(full_depth.size(), CV_32SC1, cv::Scalar(-1));
  for (int v = 0; v < full_depth.rows; ++v)
    for (int u = 0; u < full_depth.cols; ++u) {
      const int sv = std::min(v / k, hs - 1), su = std::min(u / k, ws - 1);
      const int d = full_depth.at<std::uint16_t>(v, u);
      if (d == 0) {  // no return: as its block
        full_label.at<int>(v, u) = small_label.at<int>(sv, su);
        continue;
      }
      // The block's surface, or a neighbouring block's where this pixel is another surface
      // (at an object's edge a block's median is one of the surfaces it holds).
      const int dc = small_depth.at<std::uint16_t>(sv, su);
      if (dc && std::abs(d - dc) <= same_surface_mm) {
        full_label.at<int>(v, u) = small_label.at<int>(sv, su);
        continue;
      }
      int best = -1;
      double best_d = same_surface_mm;
      for (int dv = -1; dv <= 1; ++dv)
        for (int du = -1; du <= 1; ++du) {
          const int y = sv + dv, x = su + du;
          if (y < 0 || x < 0 || y >= hs || x >= ws) continue;
          const int ds = small_depth.at<std::uint16_t>(y, x);
          if (ds == 0) continue;
          const double diff = std::abs(d - ds);
          if (diff < best_d) best_d = diff, best = small_label.at<int>(y, x);
        }
      full_label.at<int>(v, u) = best;
    }
  for (std::size_t i = 0; i < segments.size(); ++i) {
    Segment& s = segments[i];
    s.mask = full_label == static_cast<int>(i);
    s.area = cv::countNonZero(s.mask);
    for (Face& f : s.faces) {
      f.mask = upscale_mask(f.mask, full_depth.size(), k) & s.mask;
      f.pixels = cv::countNonZero(f.mask);
    }
  }
}

}  // namespace shelfpick::perception::stages
