#include "scene/spawn.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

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

/// flat and spread stack every box at an even height interval (the original generator).
bool stacks_evenly(const PileConfig& c) { return c.style == "flat" || c.style == "spread"; }

/// Rotation that stands a box on its smallest face (largest extent vertical) or, with
/// probability `middle`, on its middle face; a random quarter turn about z on top.
Quat stand_up(const Vec3& size, double middle, Rng& rng) {
  const double d[3] = {size.x, size.y, size.z};
  int order[3] = {0, 1, 2};
  std::sort(order, order + 3, [&](int a, int b) { return d[a] < d[b]; });
  const int up = rng.uniform() < middle ? order[1] : order[2];
  Quat q;  // maps the local axis `up` onto world z
  if (up == 0) q = Quat::from_axis_angle({0, 1, 0}, -M_PI / 2);
  if (up == 1) q = Quat::from_axis_angle({1, 0, 0}, M_PI / 2);
  if (rng.uniform() < 0.5) q = Quat::from_axis_angle({0, 0, 1}, M_PI / 2) * q;
  return q.normalized();
}

/// `q` turned a quarter about z if needed so that the box's thinner horizontal side faces across
/// the shelf (along x).
Quat thin_side_across(const Vec3& size, const Quat& q) {
  const Vec3 h = aabb_half(size, q);
  return h.x > h.y ? Quat::from_axis_angle({0, 0, 1}, M_PI / 2) * q : q;
}

struct Aabb {
  Vec3 lo, hi;
};

/// Height of the highest placed box whose footprint overlaps the rectangle, 0 on the floor.
double floor_under(double x, double y, const Vec3& h, const std::vector<Aabb>& placed) {
  double z = 0;
  for (const auto& b : placed)
    if (x - h.x < b.hi.x && x + h.x > b.lo.x && y - h.y < b.hi.y && y + h.y > b.lo.y)
      z = std::max(z, b.hi.z);
  return z;
}

/// Fraction of the rectangle's area that lies over the placed boxes' footprints.
double rect_overlap(double x, double y, const Vec3& h, const std::vector<Aabb>& placed) {
  double area = 0;
  for (const auto& b : placed) {
    const double ox = std::min(x + h.x, b.hi.x) - std::max(x - h.x, b.lo.x);
    const double oy = std::min(y + h.y, b.hi.y) - std::max(y - h.y, b.lo.y);
    if (ox > 0 && oy > 0) area += ox * oy;
  }
  return area / (4 * h.x * h.y);
}

/// Reflection of a pose through the plane x = 0 (a box's mirror image is a box).
Pose mirrored(const Pose& p) {
  return {{-p.position.x, p.position.y, p.position.z},
          {p.orientation.w, p.orientation.x, -p.orientation.y, -p.orientation.z}};
}

/// Every style but flat and spread: each box is dropped just above what lies under it.
Scene spawn_dropped(const ObjectSet& set, const Shelf& shelf, const PileConfig& c, int n,
                    Scene scene, Rng& rng) {
  const double m = c.wall_margin;
  const bool mirror = rng.uniform() < 0.5;  // rows start at the left or the right wall
  double row_end = -shelf.width / 2;        // right end of the row (unmirrored frame)
  std::vector<Aabb> placed;
  auto small_yaw = [&] {
    return Quat::from_axis_angle({0, 0, 1}, rng.uniform(-1, 1) * c.yaw_range_deg * kDegToRad);
  };
  auto lean_angle = [&] { return rng.uniform(c.lean_min_deg, c.lean_max_deg) * kDegToRad; };
  for (int i = 0; i < n; ++i) {
    const BoxType& box = set.boxes[rng.below(set.boxes.size())];
    std::string kind = c.style;  // flat, upright, leaning or books for this box
    if (kind == "mixed") {
      const char* kinds[] = {"flat", "upright", "leaning"};
      kind = kinds[rng.below(3)];
    }
    Quat q;
    bool in_row = false, at_back = false;
    if (kind == "flat") {
      q = small_yaw();
    } else if (kind == "upright") {
      q = small_yaw() * stand_up(box.size, c.upright_middle_fraction, rng);
    } else if (kind == "books") {
      q = thin_side_across(box.size, stand_up(box.size, c.upright_middle_fraction, rng));
      in_row = at_back = true;
      if (i == n - 1 && i > 0 && rng.uniform() < 0.5)  // the last book leans on the row
        q = Quat::from_axis_angle({0, 1, 0}, -lean_angle()) * q;
    } else {  // leaning: against the back wall, or to the left on the row or the wall
      const Quat up = stand_up(box.size, c.upright_middle_fraction, rng);
      if (rng.uniform() < 0.5) {
        q = Quat::from_axis_angle({1, 0, 0}, -lean_angle()) * small_yaw() * up;
        at_back = true;
      } else {
        q = Quat::from_axis_angle({0, 1, 0}, -lean_angle()) * thin_side_across(box.size, up);
        in_row = at_back = true;
      }
    }
    q = q.normalized();
    const Vec3 h = aabb_half(box.size, q);
    const double x_min = -shelf.width / 2 + h.x + m, x_max = shelf.width / 2 - h.x - m;
    const double y_min = h.y + m, y_max = shelf.depth - h.y - m;
    if (x_min > x_max || y_min > y_max) continue;  // this orientation does not fit
    double x = 0, y = y_max;
    if (in_row) {
      x = row_end + rng.uniform(0, 0.008) + h.x + (row_end <= -shelf.width / 2 ? m : 0);
      if (x > x_max) continue;  // the row is full
    } else {
      double best = 2;
      for (int t = 0; t < c.placement_tries && best > c.max_overlap; ++t) {
        const double tx = rng.uniform(x_min, x_max);
        const double ty = at_back ? y_max : rng.uniform(y_min, y_max);
        const double o = rect_overlap(tx, ty, h, placed);
        if (o < best) x = tx, y = ty, best = o;
      }
    }
    const double z = floor_under(x, y, h, placed) + c.drop_gap + h.z;
    if (z + h.z > shelf.height) continue;  // no room above what is there
    if (in_row) row_end = x + h.x;
    placed.push_back({{x - h.x, y - h.y, z - h.z}, {x + h.x, y + h.y, z + h.z}});
    Pose pose{{x, y, z}, q};
    scene.objects.push_back({box.name, box.size, mirror ? mirrored(pose) : pose});
  }
  return scene;
}

}  // namespace

double drop_interval(const ObjectSet& set, const PileConfig& config) {
  double extent = 0;
  for (const auto& b : set.boxes)
    extent = std::max(extent, 2 * aabb_half(b.size, worst_tilt(config)).z);
  return extent + config.drop_gap;
}

bool is_pile_style(const std::string& style) {
  for (const char* s : kPileStyles)
    if (style == s) return true;
  return false;
}

double effective_depth_spread(const PileConfig& c) {
  return c.style == "spread" && c.depth_spread == 0 ? 0.1 : c.depth_spread;
}

void check_pile_fits(const ObjectSet& set, const Shelf& shelf, const PileConfig& config,
                     const std::string& context) {
  if (!is_pile_style(config.style))
    throw Error(context + ": pile style '" + config.style +
                "' is not one of flat, spread, upright, leaning, books, mixed");
  if (config.num_objects < 1)
    throw Error(context + ": the number of objects must be at least 1, got " +
                std::to_string(config.num_objects));
  if (config.min_objects < 0 || config.min_objects > config.num_objects)
    throw Error(context +
                ": min_objects must be in [0, num_objects = " + std::to_string(config.num_objects) +
                "], got " + std::to_string(config.min_objects));
  if (!(config.lean_min_deg >= 0 && config.lean_min_deg <= config.lean_max_deg &&
        config.lean_max_deg <= 45))
    throw Error(context + ": lean_min_deg and lean_max_deg must satisfy 0 <= min <= max <= 45");
  if (!(config.upright_middle_fraction >= 0 && config.upright_middle_fraction <= 1))
    throw Error(context + ": upright_middle_fraction must be in [0, 1]");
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
  if (!stacks_evenly(config)) {
    // Boxes are dropped onto what is below them and left out when they do not fit; each box
    // must at least stand upright in the shelf.
    for (const auto& b : set.boxes)
      if (std::max({b.size.x, b.size.y, b.size.z}) + config.drop_gap > shelf.height)
        throw Error(context + ": box '" + b.name + "' standing upright is higher than the shelf");
    return;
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
  scene.style = config.style;
  int n = config.num_objects;
  if (config.min_objects > 0 && config.min_objects < config.num_objects)
    n = config.min_objects + static_cast<int>(rng.below(static_cast<std::uint64_t>(
                                 config.num_objects - config.min_objects + 1)));
  if (!stacks_evenly(config)) return spawn_dropped(set, shelf, config, n, scene, rng);
  const double interval = drop_interval(set, config);
  const double m = config.wall_margin;
  const double spread = effective_depth_spread(config);
  for (int i = 0; i < n; ++i) {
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
      const double y = rng.uniform(std::max(h.y + m, y_max - spread), y_max);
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
