#include "scene/spawn.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "common/error.hpp"

namespace shelfpick {

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

/// Half extents of the axis-aligned bounding box of a rotated box.
Vec3 aabb_half(const Vec3& size, const Quat& q) {
  Vec3 h;
  const Vec3 axes[3] = {q.rotate({size.x / 2, 0, 0}), q.rotate({0, size.y / 2, 0}),
                        q.rotate({0, 0, size.z / 2})};
  for (const auto& a : axes) {
    h.x += std::abs(a.x);
    h.y += std::abs(a.y);
    h.z += std::abs(a.z);
  }
  return h;
}

/// Orientation whose worst case (largest vertical extent) the spawn has to allow for.
Quat worst_tilt(const PileConfig& c) {
  const double t = std::min(c.tilt_range_deg, 90.0) * kDegToRad;
  return Quat::from_axis_angle({1, 0, 0}, t) * Quat::from_axis_angle({0, 1, 0}, t);
}

/// Footprint of a box on the floor plane (its yaw only), as an OpenCV rotated rectangle.
cv::RotatedRect footprint(double x, double y, const Vec3& size, const Quat& q) {
  const Vec3 ax = q.rotate({1, 0, 0});
  const double yaw = std::atan2(ax.y, ax.x);
  return cv::RotatedRect(cv::Point2f(float(x), float(y)), cv::Size2f(float(size.x), float(size.y)),
                         float(yaw * 180 / M_PI));
}

double overlap_area(const cv::RotatedRect& a, const cv::RotatedRect& b) {
  std::vector<cv::Point2f> poly;
  if (cv::rotatedRectangleIntersection(a, b, poly) == cv::INTERSECT_NONE || poly.size() < 3)
    return 0;
  std::vector<cv::Point2f> hull;
  cv::convexHull(poly, hull);
  return cv::contourArea(hull);
}

}  // namespace

double drop_interval(const ObjectSet& set, const PileConfig& config) {
  double extent = 0;
  for (const auto& b : set.boxes)
    extent = std::max(extent, 2 * aabb_half(b.size, worst_tilt(config)).z);
  return extent + config.drop_gap;
}

void check_pile_fits(const ObjectSet& set, const Shelf& shelf, const PileConfig& config,
                     const std::string& context) {
  if (config.num_objects < 1)
    throw Error(context + ": the number of objects must be at least 1, got " +
                std::to_string(config.num_objects));
  if (!(config.max_overlap >= 0 && config.max_overlap <= 1) || config.placement_tries < 1)
    throw Error(context + ": max_overlap must be in [0, 1] and placement_tries >= 1");
  if (config.wall_margin < 0 || config.drop_gap < 0 || config.depth_spread < 0)
    throw Error(context + ": wall_margin, drop_gap and depth_spread must be >= 0");
  if (config.yaw_range_deg < 0 || config.tilt_range_deg < 0 || config.tilt_range_deg > 45)
    throw Error(context + ": yaw_range_deg must be >= 0 and tilt_range_deg in [0, 45]");
  for (const auto& b : set.boxes) {
    const double mm = 1000;
    const std::string dims = std::to_string(int(std::lround(b.size.x * mm))) + " x " +
                             std::to_string(int(std::lround(b.size.y * mm))) + " x " +
                             std::to_string(int(std::lround(b.size.z * mm))) + " mm";
    if (b.size.x + 2 * config.wall_margin > shelf.width ||
        b.size.y + 2 * config.wall_margin > shelf.depth || b.size.z > shelf.height)
      throw Error(context + ": box '" + b.name + "' (" + dims + ") is larger than the shelf (" +
                  std::to_string(int(std::lround(shelf.width * mm))) + " x " +
                  std::to_string(int(std::lround(shelf.depth * mm))) + " x " +
                  std::to_string(int(std::lround(shelf.height * mm))) + " mm)");
  }
  const double interval = drop_interval(set, config);
  const double need = config.drop_gap + config.num_objects * interval;
  if (need > shelf.height)
    throw Error(context + ": " + std::to_string(config.num_objects) +
                " objects do not fit: dropped one above another every " +
                std::to_string(int(std::lround(interval * 1000))) + " mm they need " +
                std::to_string(int(std::lround(need * 1000))) + " mm, the shelf is " +
                std::to_string(int(std::lround(shelf.height * 1000))) + " mm high");
}

Scene spawn_pile(const ObjectSet& set, const Shelf& shelf, const Material& material,
                 const PileConfig& config, Rng& rng) {
  Scene scene;
  scene.shelf = shelf;
  scene.material = material;
  scene.object_set = set.name;
  const double interval = drop_interval(set, config);
  const double m = config.wall_margin;
  for (int i = 0; i < config.num_objects; ++i) {
    const BoxType& box = set.boxes[rng.below(set.boxes.size())];
    const double yaw = rng.uniform(-1, 1) * config.yaw_range_deg * kDegToRad;
    const double roll = rng.uniform(-1, 1) * config.tilt_range_deg * kDegToRad;
    const double pitch = rng.uniform(-1, 1) * config.tilt_range_deg * kDegToRad;
    const Quat tilt =
        Quat::from_axis_angle({1, 0, 0}, roll) * Quat::from_axis_angle({0, 1, 0}, pitch);
    Quat q = (Quat::from_axis_angle({0, 0, 1}, yaw) * tilt).normalized();
    Vec3 h = aabb_half(box.size, q);
    if (2 * h.x + 2 * m > shelf.width || 2 * h.y + 2 * m > shelf.depth) {
      q = tilt;  // this yaw does not fit; the unrotated box does (check_pile_fits)
      h = aabb_half(box.size, q);
    }
    double best_x = 0, best_y = 0, best_overlap = 2;
    for (int t = 0; t < config.placement_tries && best_overlap > config.max_overlap; ++t) {
      const double x = rng.uniform(-shelf.width / 2 + h.x + m, shelf.width / 2 - h.x - m);
      const double y_max = shelf.depth - h.y - m;
      const double y = rng.uniform(std::max(h.y + m, y_max - config.depth_spread), y_max);
      double overlap = 0;
      if (config.max_overlap < 1) {
        const cv::RotatedRect mine = footprint(x, y, box.size, q);
        for (const auto& o : scene.objects)
          overlap += overlap_area(
              mine, footprint(o.pose.position.x, o.pose.position.y, o.size, o.pose.orientation));
        overlap /= box.size.x * box.size.y;
      }
      if (overlap < best_overlap) best_x = x, best_y = y, best_overlap = overlap;
    }
    const double z = config.drop_gap + (i + 0.5) * interval;
    scene.objects.push_back({box.name, box.size, {{best_x, best_y, z}, q}});
  }
  return scene;
}

}  // namespace shelfpick
