// The shelf frame from depth and intrinsics (see shelf_frame.hpp for the two estimates).
#include "perception/shelf_frame.hpp"

#include <algorithm>
#include <cmath>
#include <optional>

#include <pcl/ModelCoefficients.h>
#include <pcl/point_types.h>
#include <pcl/segmentation/sac_segmentation.h>

#include "common/error.hpp"
#include "perception/stages.hpp"

namespace shelfpick::perception {

namespace {

using stages::kDeg;
using stages::percentile;

/// Returns with their normals (camera frame, m) at the estimator's working size.
struct Points {
  std::vector<Vec3> p;      ///< every return
  std::vector<Vec3> n;      ///< normal of p[i] where one was computed (else 0)
  std::vector<int> with_n;  ///< indices into p that have a normal
};

constexpr int kMinReturns = 500;
constexpr double kPlaneTol = 0.003;          ///< RANSAC inlier distance, m
constexpr double kBeyondTol = 0.025;         ///< a surface's own edge may lie this far beyond it, m
constexpr double kBeyondShare = 0.005;       ///< ... and at most this share of the returns farther
constexpr double kObjectBeforeBack = 0.015;  ///< an object's front before the back wall, m

Points points_with_normals(const cv::Mat& depth_mm, const Intrinsics& full) {
  // About 300 px of focal length: a face of a few centimetres still has hundreds of points.
  const int k = std::max(1, static_cast<int>(std::max(full.fx, full.fy) / 300));
  const cv::Mat small = k > 1 ? stages::decimate_depth(depth_mm, k) : depth_mm;
  const Intrinsics ik = k > 1 ? stages::decimated(full, k, small.size()) : full;
  // Mean of neighbours within 6 mm (against 8-bit steps and noise), then central differences.
  const cv::Mat pts = depth_to_points(smooth_depth(small, 2, 6.0), ik);
  Points out;
  constexpr int s = 2;
  for (int v = 0; v < pts.rows; ++v)
    for (int u = 0; u < pts.cols; ++u) {
      const cv::Vec3f& c = pts.at<cv::Vec3f>(v, u);
      if (!std::isfinite(c[2])) continue;
      out.p.push_back(stages::to_vec(c));
      Vec3 n;
      if (u >= s && v >= s && u + s < pts.cols && v + s < pts.rows) {
        const Vec3 l = stages::to_vec(pts.at<cv::Vec3f>(v, u - s)),
                   r = stages::to_vec(pts.at<cv::Vec3f>(v, u + s)),
                   t = stages::to_vec(pts.at<cv::Vec3f>(v - s, u)),
                   b = stages::to_vec(pts.at<cv::Vec3f>(v + s, u));
        // Both neighbours on the pixel's surface: a plane seen at any slant has (almost) no
        // second difference in depth, a step to another surface a large one.
        const double z = c[2], bend = 0.004 + 0.005 * z;
        const bool ok = std::isfinite(l.z) && std::isfinite(r.z) && std::isfinite(t.z) &&
                        std::isfinite(b.z) && std::abs(l.z + r.z - 2 * z) < bend &&
                        std::abs(t.z + b.z - 2 * z) < bend;
        if (ok) {
          n = (r - l).cross(b - t).normalized();
          if (n.dot(stages::to_vec(c)) > 0) n = n * -1.0;  // toward the camera
        }
      }
      if (n.norm() > 0.5) out.with_n.push_back(static_cast<int>(out.p.size()) - 1);
      out.n.push_back(n);
    }
  return out;
}

/// Mean direction of the normals near `start`, narrowed in steps (a mode of the normals).
std::optional<Vec3> normal_mode(const Points& pts, Vec3 start, int min_count,
                                const std::optional<Vec3>& exclude = std::nullopt) {
  Vec3 d = start.normalized();
  for (const double window : {25.0, 12.0, 6.0}) {
    Vec3 sum;
    int count = 0;
    for (int i : pts.with_n) {
      const Vec3& n = pts.n[i];
      if (exclude && std::abs(n.dot(*exclude)) > std::cos(45 * kDeg)) continue;
      if (n.dot(d) > std::cos(window * kDeg)) sum = sum + n, ++count;
    }
    if (count < min_count) return std::nullopt;
    d = sum.normalized();
  }
  return d;
}

struct PlaneFound {
  Vec3 normal;               ///< unit, camera frame
  std::vector<int> inliers;  ///< indices into Points::p
  double rms_mm = 0;
};

/// The outermost surface facing `facing` (a unit normal, camera frame): among the points whose
/// normal is within 15 degrees of it, the dense level of p . facing's opposite side that lies
/// farthest out (`outward` = the direction "beyond" it), fitted by RANSAC; accepted when its
/// normal is within 10 degrees of `facing` and at most kBeyondShare of all returns lie more
/// than kBeyondTol beyond it.
std::optional<PlaneFound> outer_plane(const Points& pts, const Vec3& facing, int min_count) {
  const Vec3 outward = facing * -1.0;
  std::vector<int> cand;
  std::vector<double> level;
  for (int i : pts.with_n)
    if (pts.n[i].dot(facing) > std::cos(15 * kDeg)) {
      cand.push_back(i);
      level.push_back(pts.p[i].dot(outward));
    }
  if (static_cast<int>(cand.size()) < min_count) return std::nullopt;
  // 5 mm bins from the outermost inward; the first whose three-bin window holds min_count.
  const double top = *std::max_element(level.begin(), level.end());
  const int bins = 400;  // 2 m
  std::vector<int> hist(bins + 2, 0);
  for (double l : level) {
    const int b = static_cast<int>((top - l) / 0.005);
    if (b < bins) ++hist[b + 1];
  }
  int found = -1;
  for (int b = 1; b <= bins && found < 0; ++b)
    if (hist[b - 1] + hist[b] + hist[b + 1] >= min_count) found = b - 1;
  if (found < 0) return std::nullopt;
  const double centre = top - 0.005 * (found + 0.5);
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  std::vector<int> index;
  for (std::size_t j = 0; j < cand.size(); ++j)
    if (std::abs(level[j] - centre) < 0.015) {
      const Vec3& p = pts.p[cand[j]];
      cloud->push_back(
          pcl::PointXYZ(static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z)));
      index.push_back(cand[j]);
    }
  if (static_cast<int>(index.size()) < min_count) return std::nullopt;
  pcl::SACSegmentation<pcl::PointXYZ> sac;
  sac.setModelType(pcl::SACMODEL_PLANE);
  sac.setMethodType(pcl::SAC_RANSAC);
  sac.setDistanceThreshold(kPlaneTol);
  sac.setMaxIterations(300);
  sac.setOptimizeCoefficients(true);
  sac.setInputCloud(cloud);
  pcl::PointIndices in;
  pcl::ModelCoefficients coeff;
  sac.segment(in, coeff);
  if (static_cast<int>(in.indices.size()) < min_count || coeff.values.size() < 4)
    return std::nullopt;
  PlaneFound f;
  f.normal = Vec3{coeff.values[0], coeff.values[1], coeff.values[2]}.normalized();
  if (f.normal.dot(facing) < 0) f.normal = f.normal * -1.0;
  if (f.normal.dot(facing) < std::cos(10 * kDeg)) return std::nullopt;
  double offset = 0, ss = 0;
  for (int j : in.indices) offset += pts.p[index[j]].dot(f.normal);
  offset /= static_cast<double>(in.indices.size());
  for (int j : in.indices) {
    const double e = pts.p[index[j]].dot(f.normal) - offset;
    ss += e * e;
    f.inliers.push_back(index[j]);
  }
  f.rms_mm = 1000 * std::sqrt(ss / static_cast<double>(in.indices.size()));
  // Nothing but the surface's own edges may lie beyond it.
  int beyond = 0;
  for (const Vec3& p : pts.p) beyond += p.dot(f.normal) - offset < -kBeyondTol;
  if (beyond > kBeyondShare * static_cast<double>(pts.p.size())) return std::nullopt;
  return f;
}

double mean_along(const Points& pts, const std::vector<int>& idx, const Vec3& axis) {
  double s = 0;
  for (int i : idx) s += pts.p[i].dot(axis);
  return idx.empty() ? 0 : s / static_cast<double>(idx.size());
}

Vec3 orthogonal_to(const Vec3& v, const Vec3& unit) {
  return (v - unit * v.dot(unit)).normalized();
}

}  // namespace

ShelfFrame given_frame(const CameraConfig& camera) {
  ShelfFrame f;
  f.camera = camera;
  f.source = "given";
  f.origin_from = {"given", "given", "given"};
  return f;
}

ShelfFrame estimate_shelf_frame(const cv::Mat& depth_mm, const Intrinsics& intrinsics,
                                const Shelf& shelf, const std::string& what) {
  stages::check_depth(depth_mm, intrinsics, what);
  const Points pts = points_with_normals(depth_mm, intrinsics);
  const std::string cannot = what + ": the camera's pose relative to the shelf cannot be estimated";
  if (static_cast<int>(pts.p.size()) < kMinReturns)
    throw Error(cannot + ": only " + std::to_string(pts.p.size()) +
                " pixels have a return at the estimator's size (at least " +
                std::to_string(kMinReturns) + " needed); give the pose in the camera JSON");
  if (static_cast<int>(pts.with_n.size()) < kMinReturns / 5)
    throw Error(cannot + ": no surface large enough to take a direction from (" +
                std::to_string(pts.with_n.size()) + " pixels with a normal)");
  const int min_count = std::max(40, static_cast<int>(0.01 * static_cast<double>(pts.p.size())));
  ShelfFrame frame;
  frame.camera.intrinsics = intrinsics;

  // Directions first: up from the horizontal surfaces (or the image's down direction), into the
  // shelf from the surfaces facing the camera.
  const Vec3 image_up{0, -1, 0}, optical{0, 0, 1};
  const std::optional<Vec3> tops = normal_mode(pts, image_up, min_count);
  Vec3 Z = tops.value_or(image_up);
  Vec3 Y = orthogonal_to(
      normal_mode(pts, optical * -1.0, min_count, Z).value_or(optical * -1.0) * -1.0, Z);

  // The shelf's own planes, where they return.
  auto floor = outer_plane(pts, Z, min_count);
  // The floor and the back span most of the shelf's width (a box's top or front does not).
  const auto narrow = [&](const PlaneFound& f, const Vec3& across) {
    std::vector<double> xs;
    for (int i : f.inliers) xs.push_back(pts.p[i].dot(across));
    return percentile(xs, 0.98) - percentile(xs, 0.02) < 0.6 * shelf.width;
  };
  if (floor) {
    Z = floor->normal;
    Y = orthogonal_to(Y, Z);
  }
  Vec3 X = Y.cross(Z);
  const auto left = outer_plane(pts, X, min_count);
  const auto right = outer_plane(pts, X * -1.0, min_count);
  // Walls found but closer together than the shelf's width less 3 cm are boxes' sides.
  bool walls_ok = true;
  if (left && right) {
    const double gap = mean_along(pts, right->inliers, X) - mean_along(pts, left->inliers, X);
    walls_ok = std::abs(gap - shelf.width) < 0.03;
  }
  auto back = outer_plane(pts, Y * -1.0, min_count);
  if (back && narrow(*back, X)) back.reset();
  // A back seen without a floor or wall beside it must have the objects before it: a box
  // standing at the back wall has its front at least its smallest extent (20 mm in every object
  // set) before it. The flush fronts of a row of boxes, beyond which nothing returns where the
  // shelf is out of range (issue 40's demo_b: three boxes within 3 mm, one 10 mm before them),
  // are no back: cropped as one, they would leave no object.
  if (back && !floor && !(walls_ok && (left || right))) {
    const double offset = mean_along(pts, back->inliers, back->normal);
    int before = 0;
    for (const Vec3& p : pts.p) before += p.dot(back->normal) - offset > kObjectBeforeBack;
    if (before < min_count) back.reset();
  }
  // A floor with no wall or back beside it may be a box's top: then it must be wide.
  if (floor && !back && !(walls_ok && (left || right)) && narrow(*floor, X)) floor.reset();
  const bool shelf_seen = floor || (walls_ok && (left || right)) || back;

  if (!shelf_seen && !tops) {
    // Only objects return, and too few top faces to take up from: their front faces (the
    // largest surfaces facing the camera) give the direction into the shelf, and up is taken
    // square to it (from the image's down direction).
    if (const auto front = normal_mode(pts, optical * -1.0, min_count)) {
      Y = *front * -1.0;
      Z = orthogonal_to(Z, Y);
      X = Y.cross(Z);
    }
  }
  // Yaw from the walls and the back (each a direction into the shelf, level).
  if (shelf_seen) {
    Vec3 sum;
    if (walls_ok && left) sum = sum + orthogonal_to(Z.cross(left->normal), Z);
    if (walls_ok && right) sum = sum + orthogonal_to(Z.cross(right->normal * -1.0), Z);
    if (back) sum = sum + orthogonal_to(back->normal * -1.0, Z);
    if (sum.norm() > 0.5) Y = sum.normalized();
    X = Y.cross(Z);
  }

  // The origin along each axis (shelf coordinates of a camera-frame point p: p . axis - o).
  std::vector<double> along_x, along_y, along_z;
  for (const Vec3& p : pts.p) {
    along_x.push_back(p.dot(X));
    along_y.push_back(p.dot(Y));
    along_z.push_back(p.dot(Z));
  }
  double ox = 0, oy = 0, oz = 0;
  if (floor) {
    oz = mean_along(pts, floor->inliers, Z);
    frame.origin_from[2] = "floor";
  } else {
    oz = percentile(along_z, 0.002);  // the lowest return rests on the floor
    frame.origin_from[2] = "returns";
  }
  if (walls_ok && left && right) {
    ox = (mean_along(pts, left->inliers, X) + mean_along(pts, right->inliers, X)) / 2;
    frame.origin_from[0] = "walls";
  } else if (walls_ok && left) {
    ox = mean_along(pts, left->inliers, X) + shelf.width / 2;
    frame.origin_from[0] = "left wall";
  } else if (walls_ok && right) {
    ox = mean_along(pts, right->inliers, X) - shelf.width / 2;
    frame.origin_from[0] = "right wall";
  } else {
    ox = (percentile(along_x, 0.01) + percentile(along_x, 0.99)) / 2;
    frame.origin_from[0] = "returns";
  }
  if (back) {
    oy = mean_along(pts, back->inliers, Y) - shelf.depth;
    frame.origin_from[1] = "back";
  } else if (floor || (walls_ok && (left || right))) {
    std::vector<double> edge;
    const PlaneFound* edges[] = {floor ? &*floor : nullptr, walls_ok && left ? &*left : nullptr,
                                 walls_ok && right ? &*right : nullptr};
    for (const PlaneFound* plane : edges)
      if (plane)
        for (int i : plane->inliers) edge.push_back(pts.p[i].dot(Y));
    oy = percentile(edge, 0.005);
    frame.origin_from[1] = "front edges";
  } else {
    oy = percentile(along_y, 0.998) - shelf.depth;  // the farthest return touches the back
    frame.origin_from[1] = "returns";
  }
  if (floor)
    frame.planes.push_back({"floor", static_cast<int>(floor->inliers.size()), floor->rms_mm});
  if (walls_ok && left)
    frame.planes.push_back({"left", static_cast<int>(left->inliers.size()), left->rms_mm});
  if (walls_ok && right)
    frame.planes.push_back({"right", static_cast<int>(right->inliers.size()), right->rms_mm});
  if (back) frame.planes.push_back({"back", static_cast<int>(back->inliers.size()), back->rms_mm});
  frame.source = shelf_seen ? "planes" : "depth-range";

  // Camera pose in the shelf frame: its origin at -o, its optical axis (X.z, Y.z, Z.z).
  frame.camera.position = {-ox, -oy, -oz};
  frame.camera.look_at = frame.camera.position + Vec3{X.z, Y.z, Z.z} * 0.5;
  frame.roll_deg = std::asin(std::clamp(Z.x, -1.0, 1.0)) / kDeg;
  frame.tilt_deg = std::acos(std::clamp(Z.dot(image_up), -1.0, 1.0)) / kDeg;
  if (Y.z < std::cos(60 * kDeg))
    throw Error(cannot + ": the camera would look " +
                std::to_string(std::lround(std::acos(std::clamp(Y.z, -1.0, 1.0)) / kDeg)) +
                " degrees off the shelf's depth axis; give the pose in the camera JSON");
  return frame;
}

Json frame_json(const ShelfFrame& f) {
  Json planes = Json::array();
  for (const auto& p : f.planes)
    planes.push_back({{"name", p.name}, {"points", p.points}, {"rms_mm", p.rms_mm}});
  return {
      {"source", f.source},
      {"position_m", vec3_json(f.camera.position)},
      {"look_at_m", vec3_json(f.camera.look_at)},
      {"planes", planes},
      {"origin_from", {{"x", f.origin_from[0]}, {"y", f.origin_from[1]}, {"z", f.origin_from[2]}}},
      {"roll_deg", f.roll_deg},
      {"tilt_deg", f.tilt_deg}};
}

Workspace workspace_for(const Workspace& ws, const ShelfFrame& frame) {
  if (frame.source != "depth-range") return ws;
  Workspace w = ws;
  w.min.x -= 0.05, w.max.x += 0.05;
  w.max.y += 0.10, w.max.z += 0.10;
  w.min.z -= 0.02;
  return w;
}

}  // namespace shelfpick::perception
