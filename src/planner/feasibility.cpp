#include "planner/feasibility.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

#include <opencv2/imgproc.hpp>
#include "scene/box_geometry.hpp"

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

/// The largest disk on the face's plane, measured in metres: the segment's pixels whose points
/// lie within `tolerance` of the face's plane and that connect to the face (edge pixels whose
/// normals region growing mixed up, and coplanar pieces it split off, count), laid out in the
/// plane's own coordinates with each pixel covering its footprint there.
std::optional<ToolPoint> metric_tool_on_face(const perception::Segment& segment,
                                             const perception::Face& face, const cv::Mat& points,
                                             const Intrinsics& k, const char* name, bool press,
                                             double tolerance, int edge_gap_px,
                                             double tool_diameter) {
  const Vec3 n = face.normal.normalized(), c = face.centroid;
  // Worked out on the segment's bounding box grown by the edge gap: every pixel used lies
  // there, so this equals the whole image (and costs far less at 1280 x 1024).
  const cv::Rect box = cv::boundingRect(segment.mask);
  if (box.area() == 0) return std::nullopt;
  const int grow = std::max(edge_gap_px, 0) + 1;
  const cv::Rect roi =
      cv::Rect(box.x - grow, box.y - grow, box.width + 2 * grow, box.height + 2 * grow) &
      cv::Rect(0, 0, segment.mask.cols, segment.mask.rows);
  const cv::Mat seg = segment.mask(roi), fmask = face.mask(roi), pts = points(roi);
  cv::Mat on(roi.size(), CV_8UC1, cv::Scalar(0));
  for (int v = 0; v < on.rows; ++v)
    for (int u = 0; u < on.cols; ++u) {
      if (!seg.at<std::uint8_t>(v, u)) continue;
      const cv::Vec3f& p = pts.at<cv::Vec3f>(v, u);
      if (!std::isfinite(p[2])) continue;
      if (std::abs(n.dot(Vec3{p[0], p[1], p[2]} - c)) <= tolerance) on.at<std::uint8_t>(v, u) = 255;
    }
  on |= fmask & seg;  // the face itself, also where its pixels lack a point
  // Pixels without a return next to it: sensors lose the pixels that straddle a depth jump
  // (an edge), so the face's edge lies there, not at its outermost return.
  if (edge_gap_px > 0) {
    cv::Mat grown, none(on.size(), CV_8UC1, cv::Scalar(0));
    for (int v = 0; v < on.rows; ++v)
      for (int u = 0; u < on.cols; ++u)
        if (!std::isfinite(pts.at<cv::Vec3f>(v, u)[2])) none.at<std::uint8_t>(v, u) = 255;
    cv::dilate(
        on, grown,
        cv::getStructuringElement(cv::MORPH_RECT, {2 * edge_gap_px + 1, 2 * edge_gap_px + 1}));
    on |= grown & none;
  }
  // Keep the pieces that touch the face.
  cv::Mat labels;
  const int count = cv::connectedComponents(on, labels, 8, CV_32S);
  std::vector<char> keep(count, 0);
  for (int v = 0; v < on.rows; ++v)
    for (int u = 0; u < on.cols; ++u)
      if (fmask.at<std::uint8_t>(v, u)) keep[labels.at<int>(v, u)] = 1;
  keep[0] = 0;
  // Plane coordinates: a along the camera's x projected on the plane, b = n x a.
  Vec3 ax = Vec3{1, 0, 0} - n * n.x;
  if (ax.norm() < 1e-6) ax = Vec3{0, 1, 0} - n * n.y;
  ax = ax.normalized();
  const Vec3 bx = n.cross(ax);
  // Each kept pixel as its footprint on the plane: the quadrilateral where the rays through its
  // four corners meet the plane (exact for any obliquity).
  const double nc = n.dot(c);
  const auto on_plane = [&](double u, double v, double& a, double& b) {
    const Vec3 ray{(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0};
    const double along = n.dot(ray);
    if (std::abs(along) < 1e-6) return false;
    const Vec3 q = ray * (nc / along) - c;
    a = q.dot(ax), b = q.dot(bx);
    return true;
  };
  std::vector<std::array<cv::Point2d, 4>> quads;
  double a0 = 1e9, a1 = -1e9, b0 = 1e9, b1 = -1e9;
  for (int v = 0; v < on.rows; ++v)
    for (int u = 0; u < on.cols; ++u) {
      if (!keep[labels.at<int>(v, u)]) continue;
      std::array<cv::Point2d, 4> quad;
      const double du[4] = {-0.5, 0.5, 0.5, -0.5}, dv[4] = {-0.5, -0.5, 0.5, 0.5};
      bool ok = true;
      for (int i = 0; i < 4 && ok; ++i)
        ok = on_plane(u + roi.x + du[i], v + roi.y + dv[i], quad[i].x, quad[i].y);
      if (!ok) continue;
      for (const auto& q : quad)
        a0 = std::min(a0, q.x), a1 = std::max(a1, q.x), b0 = std::min(b0, q.y),
        b1 = std::max(b1, q.y);
      quads.push_back(quad);
    }
  if (quads.empty()) return std::nullopt;
  constexpr double kCell = 0.0005;  // m
  constexpr int margin = 2;
  const int w = static_cast<int>((a1 - a0) / kCell) + 2 * margin + 1;
  const int h = static_cast<int>((b1 - b0) / kCell) + 2 * margin + 1;
  if (w > 4000 || h > 4000) return std::nullopt;  // not a face of a shelf box
  cv::Mat grid(h, w, CV_8UC1, cv::Scalar(0));
  constexpr int kShift = 4;  // sub-cell accuracy of the polygon corners
  for (const auto& quad : quads) {
    cv::Point corners[4];
    for (int i = 0; i < 4; ++i)
      corners[i] = {
          static_cast<int>(std::lround(((quad[i].x - a0) / kCell + margin) * (1 << kShift))),
          static_cast<int>(std::lround(((quad[i].y - b0) / kCell + margin) * (1 << kShift)))};
    cv::fillConvexPoly(grid, corners, 4, cv::Scalar(255), cv::LINE_8, kShift);
  }
  cv::Mat dist;
  cv::distanceTransform(grid, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  double hi = 0;
  cv::minMaxLoc(dist, nullptr, &hi);
  // Of the cells within a cell of the largest radius, the one nearest the face's centroid.
  const double ma = -a0 / kCell + margin, mb = -b0 / kCell + margin;  // the centroid's cell
  double best = 1e18;
  cv::Point at;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (dist.at<float>(y, x) < hi - 1) continue;
      const double d2 = (x - ma) * (x - ma) + (y - mb) * (y - mb);
      if (d2 < best) best = d2, at = {x, y};
    }
  ToolPoint t;
  t.point = c + ax * ((at.x - margin) * kCell + a0) + bx * ((at.y - margin) * kCell + b0);
  t.clear_diameter = 2 * std::max(0.0, hi - 0.5) * kCell;
  t.direction = press ? n * -1.0 : n;
  t.face = name;
  // Other centres where the tool's disk fits, every 3 mm, nearest the chosen one first (for
  // tool paths blocked at the chosen centre).
  const double need = tool_diameter / 2 / kCell + 0.5;
  const int step = std::max(1, static_cast<int>(std::lround(0.003 / kCell)));
  std::vector<std::pair<double, cv::Point>> others;
  for (int y = at.y % step; y < h; y += step)
    for (int x = at.x % step; x < w; x += step)
      if ((x != at.x || y != at.y) && dist.at<float>(y, x) >= need)
        others.push_back({double(x - at.x) * (x - at.x) + double(y - at.y) * (y - at.y), {x, y}});
  std::sort(others.begin(), others.end(),
            [](const auto& p, const auto& q) { return p.first < q.first; });
  constexpr std::size_t kMaxOthers = 160;
  for (std::size_t i = 0; i < others.size() && i < kMaxOthers; ++i) {
    const cv::Point& o = others[i].second;
    t.alternatives.push_back(c + ax * ((o.x - margin) * kCell + a0) +
                             bx * ((o.y - margin) * kCell + b0));
  }
  return t;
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

namespace {
std::optional<ToolPoint> on_face(const perception::Segment& segment, int face,
                                 const cv::Mat& points, const Intrinsics& k,
                                 const FeasibilityConfig& config, const char* name, bool press) {
  if (config.metric_faces && !points.empty())
    return metric_tool_on_face(segment, segment.faces[face], points, k, name, press,
                               config.face_plane_tolerance, config.face_edge_gap_px,
                               press ? config.rod_diameter : config.suction_diameter);
  return tool_on_face(segment.faces[face], k, name, press);
}
}  // namespace

std::optional<ToolPoint> suction_point(const perception::Segment& target, const cv::Mat& points,
                                       const Intrinsics& k, const FeasibilityConfig& config) {
  if (target.faces.empty()) return std::nullopt;
  return on_face(target, target.front_face, points, k, config, "front", false);
}

std::optional<ToolPoint> support_point(const perception::Segment& support, const cv::Mat& points,
                                       const CameraConfig& camera,
                                       const FeasibilityConfig& config) {
  const int top = top_face(support, camera_pose(camera), config);
  if (top >= 0) {
    auto t = on_face(support, top, points, camera.intrinsics, config, "top", true);
    if (t && t->clear_diameter >= config.rod_diameter) return t;
  }
  if (support.faces.empty()) return std::nullopt;
  return on_face(support, support.front_face, points, camera.intrinsics, config, "front", true);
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
      e.y_back = std::max(e.y_back, p.y);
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

sim::ToolConfig tool_model(const FeasibilityConfig& config) {
  sim::ToolConfig t;
  t.cup_diameter = config.suction_diameter;
  t.rod_diameter = config.rod_diameter;
  t.max_face_tilt_deg = config.front_face_max_tilt_deg;
  return t;
}

namespace {

/// The first segment (other than `skip`) with at least path_min_points points inside `path`
/// shrunk by the tool model's tolerance, or the shelf part it enters: "" when none.
std::string obstruction(const OrientedBox& path, int skip,
                        const std::map<int, SegmentExtent>& extents,
                        const FeasibilityConfig& config, const sim::ToolConfig& tools) {
  const Vec3 lo = path.centre - path.half, hi = path.centre + path.half;
  const double t = tools.tolerance;
  for (const auto& [id, e] : extents) {
    if (id == skip) continue;
    // None of its points can be inside when its points' box is not (the same answer, faster).
    if (e.x_max <= lo.x + t || e.x_min >= hi.x - t || e.y_front >= hi.y - t ||
        e.y_back <= lo.y + t || e.z_max <= lo.z + t || e.z_min >= hi.z - t)
      continue;
    int inside = 0;
    for (const Vec3& p : e.points)
      if (p.x > lo.x + t && p.x < hi.x - t && p.y > lo.y + t && p.y < hi.y - t && p.z > lo.z + t &&
          p.z < hi.z - t && ++inside >= config.path_min_points)
        return "segment " + std::to_string(id);
  }
  for (const auto& [box, name] : sim::shelf_obstacles(Shelf{}))
    if (penetration_depth(path, box) > t) return name;
  return "";
}

}  // namespace

std::string cup_path_obstruction(ToolPoint& suction, int target,
                                 const std::map<int, SegmentExtent>& extents,
                                 const CameraConfig& camera, const FeasibilityConfig& config) {
  if (!config.check_tool_paths) return "";
  const CameraPose pose = camera_pose(camera);
  const sim::ToolConfig tools = tool_model(config);
  const Vec3 normal = pose.direction_to_shelf(suction.direction);
  std::string first;
  for (std::size_t i = 0; i <= suction.alternatives.size(); ++i) {
    const Vec3& at = i == 0 ? suction.point : suction.alternatives[i - 1];
    const OrientedBox path = sim::front_path(pose.to_shelf(at), normal, tools.cup_diameter, tools);
    const std::string what = obstruction(path, target, extents, config, tools);
    if (what.empty()) {
      suction.point = at;  // the first centre with a clear path
      return "";
    }
    if (first.empty()) first = what;
  }
  return first + " is in the cup's path to the target's front face";
}

std::string rod_path_obstruction(ToolPoint& support, int support_id, const ToolPoint& suction,
                                 const std::map<int, SegmentExtent>& extents,
                                 const CameraConfig& camera, const FeasibilityConfig& config) {
  if (!config.check_tool_paths) return "";
  const CameraPose pose = camera_pose(camera);
  const sim::ToolConfig tools = tool_model(config);
  const Vec3 normal = pose.direction_to_shelf(support.direction) * -1.0;  // pressed: -normal
  const OrientedBox cup =
      sim::front_path(pose.to_shelf(suction.point), pose.direction_to_shelf(suction.direction),
                      tools.cup_diameter, tools);
  std::string first;
  for (std::size_t i = 0; i <= support.alternatives.size(); ++i) {
    const Vec3& at = i == 0 ? support.point : support.alternatives[i - 1];
    const Vec3 p = pose.to_shelf(at);
    const OrientedBox path = support.face == "top"
                                 ? sim::top_path(p, normal, tools)
                                 : sim::front_path(p, normal, tools.rod_diameter, tools);
    std::string what = obstruction(path, support_id, extents, config, tools);
    if (!what.empty()) {
      what += " is in the rod's path to the support's " + support.face + " face";
    } else if (penetration_depth(path, cup) > tools.tolerance) {
      what = "the rod's path crosses the cup's";
    } else {
      support.point = at;
      return "";
    }
    if (first.empty()) first = what;
  }
  return first;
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
  const double front_cos = std::cos(config.front_face_max_tilt_deg * kDeg) - 1e-9;
  const double cup_off = -pose.direction_to_shelf(suction->direction).y;  // the face's normal
  if (cup_off < front_cos) {
    std::snprintf(buf, sizeof buf,
                  "target's front face is %.0f deg off the pull axis, the cup takes at most %.0f",
                  std::acos(std::clamp(cup_off, -1.0, 1.0)) / kDeg, config.front_face_max_tilt_deg);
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
  if (support->face == "front") {
    const double off = pose.direction_to_shelf(support->direction).y;  // pressed in: -normal
    if (off < front_cos) {
      std::snprintf(
          buf, sizeof buf,
          "support's front face is %.0f deg off the pull axis, the rod takes at most %.0f",
          std::acos(std::clamp(off, -1.0, 1.0)) / kDeg, config.front_face_max_tilt_deg);
      return buf;
    }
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
