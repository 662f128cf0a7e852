// Stage 6 (optional): known box sizes. Two or three boxes of one size standing flush side by
// side (a row of books) show one plane and grow as one segment; where the object set is known
// and holds one box size, a segment whose front is exactly n boxes wide (and one box high) is
// split into n equal parts across the shelf.
#include <algorithm>
#include <array>
#include <cmath>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

namespace {

/// A face restricted to `part`: its pixels, centroid and mask (normal kept).
Face face_part(const Face& f, const cv::Mat& part, const cv::Mat& points) {
  Face out = f;
  out.mask = f.mask & part;
  out.pixels = cv::countNonZero(out.mask);
  mean_point(points, out.mask, out.centroid);
  return out;
}

}  // namespace

int split_by_box_sizes(std::vector<Segment>& segments, const cv::Mat& points,
                       const CameraConfig& camera, const std::vector<Vec3>& sizes, double tolerance,
                       int min_pixels) {
  // Only for a set of one box size (a row of one product, books): with mixed sizes a front n
  // times one box's side arises as often from other boxes (measured on issue 18's real-like
  // photos: splitting with the `various` set's sizes lost 3 objects, with `same` gained 2).
  if (sizes.empty()) return 0;
  const auto sorted = [](const Vec3& v) {
    std::array<double, 3> a{v.x, v.y, v.z};
    std::sort(a.begin(), a.end());
    return a;
  };
  for (const Vec3& b : sizes)
    for (int k = 0; k < 3; ++k)
      if (std::abs(sorted(b)[k] - sorted(sizes[0])[k]) > tolerance) return 0;
  const CameraPose pose = camera_pose(camera);
  std::vector<Segment> out;
  int splits = 0;
  for (Segment& s : segments) {
    const Face& front = s.faces[s.front_face];
    std::vector<double> xs, zs;
    for (int v = 0; v < front.mask.rows; ++v)
      for (int u = 0; u < front.mask.cols; ++u)
        if (front.mask.at<std::uint8_t>(v, u)) {
          const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
          if (!std::isfinite(p[2])) continue;
          const Vec3 q = pose.to_shelf(to_vec(p));
          xs.push_back(q.x), zs.push_back(q.z);
        }
    int parts = 1;
    if (xs.size() >= 50) {
      const double width = percentile(xs, 0.99) - percentile(xs, 0.01),
                   height = percentile(zs, 0.99) - percentile(zs, 0.01);
      // The dimensions of the boxes that are this high one way or another.
      std::vector<double> across;
      for (const Vec3& b : sizes) {
        const double d[3] = {b.x, b.y, b.z};
        for (int h = 0; h < 3; ++h)
          if (std::abs(height - d[h]) <= tolerance)
            for (int w = 0; w < 3; ++w)
              if (w != h) across.push_back(d[w]);
      }
      // Ambiguous (a single box of about that width, a bit cut or occluded): no split.
      const bool one_box = std::any_of(across.begin(), across.end(), [&](double d) {
        return std::abs(width - d) <= 3 * tolerance;
      });
      for (int n = 2; n <= 3 && !one_box && parts == 1; ++n)
        for (double d : across)
          if (std::abs(width - n * d) <= tolerance) parts = n;
      if (parts > 1) {
        const double x0 = percentile(xs, 0.01), step = width / parts;
        std::vector<cv::Mat> part(static_cast<std::size_t>(parts));
        for (auto& m : part) m = cv::Mat::zeros(s.mask.size(), CV_8UC1);
        for (int v = 0; v < s.mask.rows; ++v)
          for (int u = 0; u < s.mask.cols; ++u) {
            if (!s.mask.at<std::uint8_t>(v, u)) continue;
            const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
            if (!std::isfinite(p[2])) continue;
            const double x = pose.to_shelf(to_vec(p)).x;
            const int k = std::clamp(static_cast<int>((x - x0) / step), 0, parts - 1);
            part[static_cast<std::size_t>(k)].at<std::uint8_t>(v, u) = 255;
          }
        bool ok = true;
        for (const auto& m : part) ok = ok && cv::countNonZero(m) >= min_pixels;
        if (ok) {
          for (const auto& m : part) {
            Segment t;
            t.mask = m;
            t.area = cv::countNonZero(m);
            for (const Face& f : s.faces) {
              Face g = face_part(f, m, points);
              if (g.pixels > 0) t.faces.push_back(g);
            }
            if (t.faces.empty()) {  // its face was hosted by another's plane: fit its own
              Face g;
              g.mask = m.clone();
              g.pixels = t.area;
              if (!fit_plane(points, g.mask, g.centroid, g.normal)) continue;
              t.faces.push_back(g);
            }
            t.front_face = front_face_of(t.faces, pose);
            t.front_normal = t.faces[t.front_face].normal;
            Vec3 sum;
            int n = 0;
            for (const Face& f : t.faces) sum = sum + f.centroid * f.pixels, n += f.pixels;
            t.centroid = sum * (1.0 / std::max(1, n));
            out.push_back(std::move(t));
          }
          ++splits;
          continue;
        }
      }
    }
    out.push_back(std::move(s));
  }
  if (splits > 0) order_left_to_right(out);
  segments = std::move(out);
  return splits;
}

}  // namespace shelfpick::perception::stages
