// Stage 5b: bands. A dark printed band across a box returns nothing, and cuts its face in two
// (issue 40's real photos: depth6, depth8). Two segments are one box seen through such a band
// when their front faces lie on one plane, what lies between them (their convex hull less
// their pixels) is no return or returns on that plane (the band's speckles, which a gap
// between two boxes, open to the far background, does not give), and the two together fill
// a rectangle as a box's front does.
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

namespace {

/// What lies between two segments: their hull's pixels outside both.
struct Between {
  int pixels = 0;       ///< hull less the two segments
  int on_plane = 0;     ///< returns on the front plane
  int off_plane = 0;    ///< returns off it, or pixels of a third segment
  double filled = 0;    ///< hull area / its minimum-area rectangle's
  double union_px = 0;  ///< the two segments' pixels
};

Between between(const std::vector<Segment>& segs, int a, int b, const cv::Mat& points,
                const Vec3& centroid, const Vec3& normal, double plane_tol) {
  Between out;
  const cv::Mat both = segs[a].mask | segs[b].mask;
  std::vector<cv::Point> px;
  cv::findNonZero(both, px);
  std::vector<cv::Point> hull;
  cv::convexHull(px, hull);
  cv::Mat region = cv::Mat::zeros(both.size(), CV_8UC1);
  cv::fillConvexPoly(region, hull, 255);
  const double hull_area = cv::countNonZero(region);
  const cv::RotatedRect rect = cv::minAreaRect(hull);
  out.filled = hull_area / std::max(1.0, static_cast<double>(rect.size.area()));
  out.union_px = cv::countNonZero(both);
  cv::Mat others = cv::Mat::zeros(both.size(), CV_8UC1);
  for (std::size_t s = 0; s < segs.size(); ++s)
    if (static_cast<int>(s) != a && static_cast<int>(s) != b) others |= segs[s].mask;
  for (int v = 0; v < region.rows; ++v)
    for (int u = 0; u < region.cols; ++u) {
      if (!region.at<std::uint8_t>(v, u) || both.at<std::uint8_t>(v, u)) continue;
      ++out.pixels;
      if (others.at<std::uint8_t>(v, u)) {
        ++out.off_plane;
        continue;
      }
      const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
      if (!std::isfinite(p[2])) continue;  // no return
      const double d = std::abs((to_vec(p) - centroid).dot(normal));
      (d <= plane_tol ? out.on_plane : out.off_plane)++;
    }
  return out;
}

}  // namespace

int join_across_bands(std::vector<Segment>& segs, const cv::Mat& points,
                      const SegmenterConfig& cfg) {
  if (cfg.band_join_fraction <= 0) return 0;
  const double cos_parallel = std::cos(cfg.box_edge_tolerance_deg / 2 * kDeg);
  const double plane_tol = 2 * cfg.planarity_mm / 1000.0;
  int joined = 0;
  for (bool again = true; again;) {
    again = false;
    for (std::size_t a = 0; a < segs.size() && !again; ++a)
      for (std::size_t b = a + 1; b < segs.size() && !again; ++b) {
        const Face& fa = segs[a].faces[segs[a].front_face];
        const Face& fb = segs[b].faces[segs[b].front_face];
        if (fa.normal.dot(fb.normal) < cos_parallel) continue;
        if (std::abs((fb.centroid - fa.centroid).dot(fa.normal)) > plane_tol ||
            std::abs((fa.centroid - fb.centroid).dot(fb.normal)) > plane_tol)
          continue;
        const Between w = between(segs, static_cast<int>(a), static_cast<int>(b), points,
                                  fa.centroid, fa.normal, plane_tol);
        // A band, not a seam: wide against the box; with speckles on the plane; nothing else
        // between; a rectangle together.
        if (w.pixels < cfg.band_join_fraction * w.union_px) continue;
        if (w.on_plane < std::max(10.0, 0.02 * w.pixels)) continue;
        if (w.off_plane > 0.02 * w.pixels) continue;
        if (w.pixels - w.on_plane - w.off_plane < 0.9 * w.pixels) continue;  // mostly no return
        if (w.filled < 0.85) continue;  // a trapezoid: a box yawed in perspective
        Segment& keep = segs[a];
        Segment& gone = segs[b];
        keep.mask |= gone.mask;
        keep.area = cv::countNonZero(keep.mask);
        const int front = fa.pixels >= fb.pixels
                              ? keep.front_face
                              : static_cast<int>(keep.faces.size()) + gone.front_face;
        for (Face& f : gone.faces) keep.faces.push_back(std::move(f));
        keep.front_face = front;
        keep.front_normal = keep.faces[front].normal;
        mean_point(points, keep.mask, keep.centroid);
        segs.erase(segs.begin() + static_cast<long>(b));
        ++joined;
        again = true;
      }
  }
  if (joined) order_left_to_right(segs);
  return joined;
}

}  // namespace shelfpick::perception::stages
