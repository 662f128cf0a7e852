#include "planner/feasibility.hpp"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <opencv2/imgproc.hpp>

namespace shelfpick::planner {

namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

/// Largest inscribed disk of a mask: its centre pixel and radius in pixels. Worked out on the
/// mask's bounding box with a margin: closing cannot reach outside the box, and the nearest
/// pixel off the face is never further away than the margin, so this equals the whole image.
bool inscribed_disk(const cv::Mat& full, cv::Point& centre, double& radius_px) {
  const cv::Rect box = cv::boundingRect(full);  // of the non-zero pixels
  if (box.area() == 0) return false;
  constexpr int kMargin = 4;  // > the closing's reach (2)
  const cv::Rect roi = cv::Rect(box.x - kMargin, box.y - kMargin, box.width + 2 * kMargin,
                                box.height + 2 * kMargin) &
                       cv::Rect(0, 0, full.cols, full.rows);
  const cv::Mat mask = full(roi);
  // Isolated pixels without depth (sensor dropouts) inside a face do not stop a cup.
  cv::Mat closed, padded, dist;
  cv::morphologyEx(mask, closed, cv::MORPH_CLOSE,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
  cv::copyMakeBorder(closed, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, 0);
  cv::distanceTransform(padded, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  double hi = 0;
  cv::minMaxLoc(dist, nullptr, &hi);
  // Of the (often many) pixels within half a pixel of the largest radius, the one nearest the
  // face's centroid.
  const cv::Moments m = cv::moments(mask, true);
  const cv::Point2d mid(m.m10 / m.m00, m.m01 / m.m00);
  double best = 1e18;
  for (int v = 0; v < mask.rows; ++v)
    for (int u = 0; u < mask.cols; ++u) {
      if (dist.at<float>(v + 1, u + 1) < hi - 0.5) continue;
      const double d2 = (u - mid.x) * (u - mid.x) + (v - mid.y) * (v - mid.y);
      if (d2 < best) best = d2, centre = {u + roi.x, v + roi.y};
    }
  radius_px = hi;
  return true;
}

std::optional<ToolPoint> tool_on_face(const perception::Face& face, const Intrinsics& k,
                                      const char* name, bool press) {
  cv::Point c;
  double r = 0;
  if (!inscribed_disk(face.mask, c, r)) return std::nullopt;
  // The disk centre's ray meets the face's plane there (also where that pixel has no depth).
  const Vec3 ray{(c.x - k.cx) / k.fx, (c.y - k.cy) / k.fy, 1.0};
  const double along = face.normal.dot(ray);
  if (std::abs(along) < 1e-6) return std::nullopt;  // face seen edge-on
  ToolPoint t;
  t.point = ray * (face.normal.dot(face.centroid) / along);
  // A pixel at depth z spans z / f metres on a face seen head-on (a lower bound when tilted).
  t.clear_diameter = 2 * r * t.point.z / std::max(k.fx, k.fy);
  t.direction = press ? face.normal * -1.0 : face.normal;
  t.face = name;
  return t;
}

/// The segment's face nearest to horizontal within top_face_max_tilt_deg (-1: none).
int top_face(const perception::Segment& segment, const CameraPose& pose,
             const FeasibilityConfig& config) {
  int top = -1;
  double best = std::cos(config.top_face_max_tilt_deg * kDeg);
  for (std::size_t f = 0; f < segment.faces.size(); ++f) {
    const double up = pose.direction_to_shelf(segment.faces[f].normal).z;
    if (up >= best) best = up, top = static_cast<int>(f);
  }
  return top;
}

}  // namespace

std::optional<ToolPoint> suction_point(const perception::Segment& target, const Intrinsics& k) {
  if (target.faces.empty()) return std::nullopt;
  return tool_on_face(target.faces[target.front_face], k, "front", false);
}

std::optional<ToolPoint> support_point(const perception::Segment& support,
                                       const CameraConfig& camera,
                                       const FeasibilityConfig& config) {
  const int top = top_face(support, camera_pose(camera), config);
  if (top >= 0) {
    auto t = tool_on_face(support.faces[top], camera.intrinsics, "top", true);
    if (t && t->clear_diameter >= config.rod_diameter) return t;
  }
  if (support.faces.empty()) return std::nullopt;
  return tool_on_face(support.faces[support.front_face], camera.intrinsics, "front", true);
}

SegmentExtent segment_extent(const perception::Segment& segment, const cv::Mat& points,
                             const CameraConfig& camera, const FeasibilityConfig& config) {
  const CameraPose pose = camera_pose(camera);
  SegmentExtent e;
  const int top = top_face(segment, pose, config);
  if (top >= 0) {
    e.has_top = true;
    e.top_point = pose.to_shelf(segment.faces[top].centroid);
    e.top_normal = pose.direction_to_shelf(segment.faces[top].normal).normalized();
  }
  for (int v = 0; v < segment.mask.rows; ++v)
    for (int u = 0; u < segment.mask.cols; ++u) {
      if (!segment.mask.at<std::uint8_t>(v, u)) continue;
      const cv::Vec3f& c = points.at<cv::Vec3f>(v, u);
      if (!std::isfinite(c[2])) continue;
      const Vec3 p = pose.to_shelf({c[0], c[1], c[2]});
      e.points.push_back(p);
      e.x_min = std::min(e.x_min, p.x), e.x_max = std::max(e.x_max, p.x);
      e.z_min = std::min(e.z_min, p.z), e.z_max = std::max(e.z_max, p.z);
      e.y_front = std::min(e.y_front, p.y);
      if (top >= 0 && segment.faces[top].mask.at<std::uint8_t>(v, u))
        e.top_y_max = std::max(e.top_y_max, p.y);
    }
  return e;
}

bool support_in_pull_path(const SegmentExtent& target, const SegmentExtent& support,
                          const FeasibilityConfig& config) {
  const double m = config.block_margin;
  // (a) In front of the target, inside its outline.
  int inside = 0;
  for (const Vec3& p : support.points)
    if (p.y < target.y_front - m && p.x > target.x_min + m && p.x < target.x_max - m &&
        p.z > target.z_min + m && p.z < target.z_max - m)
      if (++inside >= config.block_min_points) return true;
  // (b) On a top face that rises toward the back: pulled forward, the target's higher part
  // comes under the held support.
  if (!target.has_top || target.top_normal.z <= 0) return false;
  const Vec3& n = target.top_normal;
  const double slope = -n.y / n.z;  // height gained per metre toward the back
  if (slope <= 0) return false;
  int wedged = 0;
  for (const Vec3& p : support.points) {
    if (p.x <= target.x_min + m || p.x >= target.x_max - m || p.y > target.top_y_max) continue;
    const double plane_z =
        target.top_point.z -
        (n.x * (p.x - target.top_point.x) + n.y * (p.y - target.top_point.y)) / n.z;
    const double above = p.z - plane_z;
    if (above < -m || above > config.block_contact) continue;
    if (slope * (target.top_y_max - p.y) > config.block_rise &&
        ++wedged >= config.block_min_wedge_points)
      return true;
  }
  return false;
}

std::string infeasibility(const std::optional<ToolPoint>& suction,
                          const std::optional<ToolPoint>& support, bool has_support,
                          const CameraConfig& camera, const FeasibilityConfig& config) {
  char buf[160];
  const CameraPose pose = camera_pose(camera);
  if (!suction) return "target has no visible front face";
  if (suction->clear_diameter < config.suction_diameter) {
    std::snprintf(buf, sizeof buf,
                  "target's front face holds a %.0f mm disk, the suction cup needs %.0f mm",
                  suction->clear_diameter * 1000, config.suction_diameter * 1000);
    return buf;
  }
  if (!config.tool_workspace.contains(pose.to_shelf(suction->point)))
    return "suction point outside the workspace";
  if (!has_support) return "";
  if (!support) return "support has no reachable top or front face";
  if (support->clear_diameter < config.rod_diameter) {
    std::snprintf(buf, sizeof buf, "support's %s face holds a %.0f mm disk, the rod needs %.0f mm",
                  support->face.c_str(), support->clear_diameter * 1000,
                  config.rod_diameter * 1000);
    return buf;
  }
  if (!config.tool_workspace.contains(pose.to_shelf(support->point)))
    return "support point outside the workspace";
  const double d = (suction->point - support->point).norm();
  if (d < config.min_tool_distance) {
    std::snprintf(buf, sizeof buf, "tool points %.0f mm apart, at least %.0f mm needed", d * 1000,
                  config.min_tool_distance * 1000);
    return buf;
  }
  return "";
}

}  // namespace shelfpick::planner
