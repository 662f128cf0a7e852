// Straight seams inside a segment (SegmenterConfig::seam_mm), at the input's full size: two
// flush boxes, side by side, stacked or leaning at one tilt, continue each other's front with
// no depth step the region growing sees at its working size. What parts them:
// - a seam 1-6 px wide that lies a little farther (a dip of 1-3 mm), or a narrow run without
//   returns;
// - a small step between two flat fronts (2-3 mm, smeared over a few pixels by the sensor);
// - the outline: two rectangles meet at concave corners.
// A line along one of the segment's rectangle's axes (within 3 degrees) where most pixels show
// such a break (half as many through a concave corner), or a line through two concave corners,
// cuts the segment when each side is box-like (the box-shape prior: a visible face is a
// rectangle) and at least seam_min_width_mm wide and long. Applied again to the parts.
#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

namespace {

constexpr double kPi = 3.14159265358979323846;

/// The extent of pixels along unit direction (nx, ny): 5th to 95th percentile.
double extent_along(const std::vector<cv::Point>& px, double nx, double ny) {
  if (px.size() < 2) return 0;
  std::vector<double> s(px.size());
  for (std::size_t i = 0; i < px.size(); ++i) s[i] = px[i].x * nx + px[i].y * ny;
  const std::size_t lo = s.size() / 20, hi = s.size() - 1 - s.size() / 20;
  std::nth_element(s.begin(), s.begin() + lo, s.end());
  const double a = s[lo];
  std::nth_element(s.begin(), s.begin() + hi, s.end());
  return s[hi] - a;
}

struct Cut {
  double nx = 0, ny = 0, s = 0;  ///< the line p . n = s
  double score = 0;
  std::vector<cv::Point> a, b;  ///< the mask's pixels on either side (the seam's strip left out)
};

class SeamCutter {
 public:
  SeamCutter(const cv::Mat& depth_mm, const Intrinsics& k, const SegmenterConfig& cfg)
      : depth_(depth_mm), k_(k), cfg_(cfg) {
    const double scale = cfg.counts_focal_px > 0 ? std::pow(k.fx / cfg.counts_focal_px, 2) : 1.0;
    min_px_ = std::max(16, static_cast<int>(cfg.min_segment_pixels * scale));
  }

  /// The pixels `px` on either side of the line p . (nx, ny) = s0 (a 3 px strip left out) as
  /// `c`, when both are box-like: min_px_ pixels, min_width_px wide across the line and along
  /// it, box_fill of their rectangle.
  bool split(const std::vector<cv::Point>& px, double nx, double ny, double s0, double score,
             double min_width_px, Cut& c) const {
    c = Cut{};
    c.nx = nx, c.ny = ny, c.s = s0, c.score = score;
    for (const cv::Point& p : px) {
      const double d = p.x * nx + p.y * ny - s0;
      if (d < -1.5)
        c.a.push_back(p);
      else if (d > 1.5)
        c.b.push_back(p);
    }
    if (static_cast<int>(c.a.size()) < min_px_ || static_cast<int>(c.b.size()) < min_px_)
      return false;
    if (extent_along(c.a, nx, ny) < min_width_px || extent_along(c.b, nx, ny) < min_width_px)
      return false;
    if (extent_along(c.a, -ny, nx) < min_width_px || extent_along(c.b, -ny, nx) < min_width_px)
      return false;
    return rectangle_fill(c.a) >= cfg_.box_fill && rectangle_fill(c.b) >= cfg_.box_fill;
  }

  /// The deepest points of the outline's convexity defects at least `depth_px` deep (image
  /// coordinates; `mask` is at `tl`).
  static std::vector<cv::Point> concave_corners(const cv::Mat& mask, const cv::Point& tl,
                                                double depth_px) {
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    std::vector<cv::Point> out;
    if (contours.empty()) return out;
    const auto& c =
        *std::max_element(contours.begin(), contours.end(),
                          [](const auto& a, const auto& b) { return a.size() < b.size(); });
    if (c.size() < 8) return out;
    std::vector<int> hull;
    cv::convexHull(c, hull, false, false);
    if (hull.size() < 3) return out;
    std::vector<cv::Vec4i> defects;
    try {
      cv::convexityDefects(c, hull, defects);
    } catch (const cv::Exception&) {
      return out;  // a self-intersecting hull of a ragged outline: no corners
    }
    for (const cv::Vec4i& d : defects)
      if (d[3] / 256.0 >= std::max(3.0, depth_px)) out.push_back(c[d[2]] + tl);
    return out;
  }

  /// The best cut of the pixels `px` (one segment or a part of one), if any.
  bool best_cut(const std::vector<cv::Point>& px, Cut& out) const {
    if (static_cast<int>(px.size()) < 2 * min_px_) return false;
    const cv::Rect box = cv::boundingRect(px);
    cv::Mat mask(box.size(), CV_8UC1, cv::Scalar(0));
    std::vector<double> zs;
    zs.reserve(px.size());
    for (const cv::Point& p : px) {
      mask.at<std::uint8_t>(p - box.tl()) = 255;
      const int d = depth_.at<std::uint16_t>(p);
      if (d > 0) zs.push_back(d);
    }
    if (zs.size() < px.size() / 3) return false;
    std::nth_element(zs.begin(), zs.begin() + zs.size() / 2, zs.end());
    const double z_mm = zs[zs.size() / 2];
    const double min_width_px = cfg_.seam_min_width_mm * k_.fx / z_mm;
    // The seam's strip may hold pixels outside the mask (no return, not filled): the region
    // searched is the mask closed over a few pixels.
    cv::Mat region;
    cv::morphologyEx(mask, region, cv::MORPH_CLOSE,
                     cv::getStructuringElement(cv::MORPH_RECT, {7, 7}));
    std::vector<cv::Point> hull;
    cv::convexHull(px, hull);
    const cv::RotatedRect rect = cv::minAreaRect(hull);
    const double base = rect.angle * kPi / 180;
    bool found = false;
    // The outline's concave corners (convexity defects at least 3 mm deep): where two boxes'
    // rectangles meet. Two of them on one line along an axis of the rectangle (within 6
    // degrees) cut the segment there when both parts are box-like, whatever the depth shows
    // (two leaning boxes of one tilt, offset along their length); a line through one needs half
    // the evidence (an L of two boxes: which of the corner's two lines is the seam).
    const std::vector<cv::Point> corners = concave_corners(mask, box.tl(), 3 * k_.fx / z_mm);
    for (std::size_t i = 0; i < corners.size(); ++i)
      for (std::size_t j = i + 1; j < corners.size(); ++j) {
        const cv::Point2d d = corners[j] - corners[i];
        const double length = std::hypot(d.x, d.y);
        if (length < 2 * min_width_px) continue;
        const double nx = -d.y / length, ny = d.x / length;
        const double off = std::remainder(std::atan2(ny, nx) - base, kPi / 2);
        if (std::abs(off) > 6 * kPi / 180) continue;
        Cut c;
        if (split(px, nx, ny, corners[i].x * nx + corners[i].y * ny, 2.0, min_width_px, c) &&
            c.score > out.score)
          out = std::move(c), found = true;
      }
    for (int axis = 0; axis < 2; ++axis) {
      const double a0 = base + axis * kPi / 2;
      const cv::Mat ev = evidence(mask, region, box.tl(), std::cos(a0), std::sin(a0));
      for (int step = -6; step <= 6; ++step) {
        const double a = a0 + step * 0.5 * kPi / 180;
        const double nx = std::cos(a), ny = std::sin(a);
        // Per 1-px strip across n: the pixels of the region and those with seam evidence.
        double smin = 1e18, smax = -1e18;
        for (int v = 0; v < region.rows; ++v)
          for (int u = 0; u < region.cols; ++u)
            if (region.at<std::uint8_t>(v, u)) {
              const double s = (u + box.x) * nx + (v + box.y) * ny;
              smin = std::min(smin, s), smax = std::max(smax, s);
            }
        if (smax - smin < 2 * min_width_px) continue;
        const int bins = static_cast<int>(smax - smin) + 2;
        std::vector<int> len(bins, 0), hits(bins, 0);
        for (int v = 0; v < region.rows; ++v)
          for (int u = 0; u < region.cols; ++u) {
            if (!region.at<std::uint8_t>(v, u)) continue;
            const int b = static_cast<int>((u + box.x) * nx + (v + box.y) * ny - smin + 0.5);
            ++len[b];
            hits[b] += ev.at<std::uint8_t>(v, u) ? 1 : 0;
          }
        const int margin = static_cast<int>(min_width_px);
        for (int b = margin; b < bins - margin; ++b) {
          if (len[b] < 24) continue;
          const double score = double(hits[b]) / len[b];
          int through = 0;  // concave corners on the line
          for (const cv::Point& q : corners)
            if (std::abs(q.x * nx + q.y * ny - (smin + b)) <= 2.5) ++through;
          const double needed = through > 0 ? 0.5 * cfg_.seam_fraction : cfg_.seam_fraction;
          if (score < needed || score <= out.score) continue;
          if (b > 0 && double(hits[b - 1]) / std::max(1, len[b - 1]) > score) continue;
          if (b + 1 < bins && double(hits[b + 1]) / std::max(1, len[b + 1]) > score) continue;
          Cut c;
          if (!split(px, nx, ny, smin + b, score, min_width_px, c)) continue;
          out = std::move(c);
          found = true;
        }
      }
    }
    return found;
  }

 private:
  /// 255 where the depth shows a concave break across direction (nx, ny): the pixel (the mean
  /// of it and its two neighbours across) lies at least seam_mm farther than the mean of the
  /// two sides 3-6 px away, or the pixel has no return within a run of at most 6 px with
  /// returns of the segment on both sides. Pixels near the outline (a side outside the
  /// segment) show none.
  cv::Mat evidence(const cv::Mat& mask, const cv::Mat& region, const cv::Point& tl, double nx,
                   double ny) const {
    cv::Mat ev(mask.size(), CV_8UC1, cv::Scalar(0));
    const auto at = [&](int u, int v, double t, int& d) {
      const int uu = u + static_cast<int>(std::lround(t * nx));
      const int vv = v + static_cast<int>(std::lround(t * ny));
      if (uu < 0 || vv < 0 || uu >= mask.cols || vv >= mask.rows) return false;
      if (!mask.at<std::uint8_t>(vv, uu)) return false;
      d = depth_.at<std::uint16_t>(vv + tl.y, uu + tl.x);
      return d > 0;
    };
    const auto mean_over = [&](int u, int v, int sign, int from, int to, double& mean) {
      int n = 0, d = 0;
      double sum = 0;
      for (int t = from; t <= to; ++t)
        if (at(u, v, sign * t, d)) sum += d, ++n;
      if (2 * n < to - from + 1) return false;
      mean = sum / n;
      return true;
    };
    const auto side = [&](int u, int v, int sign, double& mean) {
      return mean_over(u, v, sign, 3, 6, mean);
    };
    // Each side 4-8 px away, where it is flat: its mean there and 10-14 px away differ by at
    // most 0.4 seam_mm (a face that recedes or curves, so that its depth changes by seam_mm
    // over the 12 px between the two sides, is not flat at that bound).
    const auto flat_side = [&](int u, int v, int sign, double& near) {
      double far = 0;
      if (!mean_over(u, v, sign, 4, 8, near) || !mean_over(u, v, sign, 10, 14, far)) return false;
      return std::abs(near - far) <= 0.4 * cfg_.seam_mm;
    };
    for (int v = 0; v < mask.rows; ++v)
      for (int u = 0; u < mask.cols; ++u) {
        if (!region.at<std::uint8_t>(v, u)) continue;
        const int d0 =
            mask.at<std::uint8_t>(v, u) ? depth_.at<std::uint16_t>(v + tl.y, u + tl.x) : 0;
        if (d0 > 0) {
          double left = 0, right = 0;
          if (!side(u, v, -1, left) || !side(u, v, 1, right)) continue;
          int n = 1, d = 0;
          double c = d0;
          if (at(u, v, -1, d)) c += d, ++n;
          if (at(u, v, 1, d)) c += d, ++n;
          c /= n;
          if (2 * c - left - right >= 2 * cfg_.seam_mm) {
            ev.at<std::uint8_t>(v, u) = 255;
            continue;
          }
          // A step: two flat sides seam_mm or more apart.
          double el = 0, er = 0;
          if (flat_side(u, v, -1, el) && flat_side(u, v, 1, er) &&
              std::abs(el - er) >= cfg_.seam_mm)
            ev.at<std::uint8_t>(v, u) = 255;
        } else {
          // A narrow run without returns: a return of the segment within 6 px each way.
          int d = 0;
          bool before = false, after = false;
          for (int t = 1; t <= 6 && !before; ++t) before = at(u, v, -t, d);
          for (int t = 1; t <= 6 && !after; ++t) after = at(u, v, t, d);
          if (before && after) ev.at<std::uint8_t>(v, u) = 255;
        }
      }
    return ev;
  }

  const cv::Mat& depth_;
  const Intrinsics& k_;
  const SegmenterConfig& cfg_;
  int min_px_ = 16;
};

}  // namespace

cv::Mat cut_along_seams(const std::vector<Segment>& segments, const cv::Mat& depth_mm,
                        const Intrinsics& k, const SegmenterConfig& cfg) {
  if (segments.empty() || segments.size() > 250 || !(cfg.seam_mm > 0)) return {};
  const SeamCutter cutter(depth_mm, k, cfg);
  std::vector<std::vector<cv::Point>> parts;
  bool changed = false;
  for (const Segment& seg : segments) {
    std::vector<cv::Point> px;
    cv::findNonZero(seg.mask, px);
    std::vector<std::vector<cv::Point>> todo{std::move(px)};
    // Each part is tried again: a row of flush boxes is cut one seam at a time.
    for (int round = 0; !todo.empty() && round < 8; ++round) {
      std::vector<std::vector<cv::Point>> next;
      for (auto& p : todo) {
        Cut c;
        if (cutter.best_cut(p, c)) {
          // The strip's pixels join the side they lie on.
          for (const cv::Point& q : p) {
            const double d = q.x * c.nx + q.y * c.ny - c.s;
            if (d >= -1.5 && d <= 1.5) (d < 0 ? c.a : c.b).push_back(q);
          }
          next.push_back(std::move(c.a));
          next.push_back(std::move(c.b));
          changed = true;
        } else {
          parts.push_back(std::move(p));
        }
      }
      todo = std::move(next);
    }
    for (auto& p : todo) parts.push_back(std::move(p));
  }
  if (!changed) return {};
  cv::Mat instance(depth_mm.size(), CV_8UC1, cv::Scalar(0));
  int id = 0;
  for (const auto& p : parts) {
    ++id;
    for (const cv::Point& q : p)
      instance.at<std::uint8_t>(q) = static_cast<std::uint8_t>(std::min(id, 254));
  }
  return instance;
}

}  // namespace shelfpick::perception::stages
