#include "camera/camera.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "common/error.hpp"

namespace shelfpick {

Vec3 CameraPose::to_camera(const Vec3& p) const {
  const Vec3 d = p - position;
  return {d.dot(x_axis), d.dot(y_axis), d.dot(z_axis)};
}

Vec3 CameraPose::to_shelf(const Vec3& p) const {
  return position + x_axis * p.x + y_axis * p.y + z_axis * p.z;
}

Vec3 CameraPose::direction_to_shelf(const Vec3& d) const {
  return x_axis * d.x + y_axis * d.y + z_axis * d.z;
}

CameraPose camera_pose(const CameraConfig& c) {
  CameraPose pose;
  pose.position = c.position;
  pose.z_axis = (c.look_at - c.position).normalized();
  pose.x_axis = pose.z_axis.cross({0, 0, 1}).normalized();
  pose.y_axis = pose.z_axis.cross(pose.x_axis);
  return pose;
}

CameraConfig random_front_camera(const Intrinsics& intrinsics, const FrontPoseRange& r, Rng& rng) {
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  CameraConfig c;
  c.intrinsics = intrinsics;
  c.position = {rng.uniform(-r.lateral_m, r.lateral_m),
                -rng.uniform(r.min_distance_m, r.max_distance_m), r.height_m};
  const Vec3 d = r.aim - c.position;
  const double yaw = std::atan2(d.x, d.y) + rng.uniform(-r.yaw_deg, r.yaw_deg) * kDeg;
  const double pitch =
      std::atan2(d.z, std::hypot(d.x, d.y)) + rng.uniform(-r.pitch_deg, r.pitch_deg) * kDeg;
  c.look_at =
      c.position +
      Vec3{std::sin(yaw) * std::cos(pitch), std::cos(yaw) * std::cos(pitch), std::sin(pitch)} * 0.5;
  return c;
}

RayBox ray_box(const Vec3& centre, const Vec3& half_size, const Quat& orientation, int value) {
  return {centre, half_size, orientation.normalized().conjugate(), value};
}

std::vector<RayBox> scene_ray_boxes(const Scene& scene) {
  std::vector<RayBox> boxes;
  for (const ShelfPanel& p : shelf_panels(scene.shelf))
    boxes.push_back({p.centre, p.half_size, Quat{}, kInstanceShelf});
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    const SceneObject& o = scene.objects[i];
    boxes.push_back(ray_box(o.pose.position, o.size * 0.5, o.pose.orientation,
                            instance_value(static_cast<int>(i))));
  }
  return boxes;
}

double ray_entry(const RayBox& b, const Vec3& origin, const Vec3& dir) {
  const Vec3 o = b.inverse.rotate(origin - b.centre);
  const Vec3 d = b.inverse.rotate(dir);
  double t0 = 0, t1 = std::numeric_limits<double>::infinity();
  const double oo[3] = {o.x, o.y, o.z}, dd[3] = {d.x, d.y, d.z},
               hh[3] = {b.half.x, b.half.y, b.half.z};
  for (int k = 0; k < 3; ++k) {
    if (std::abs(dd[k]) < 1e-15) {
      if (std::abs(oo[k]) > hh[k]) return std::numeric_limits<double>::infinity();
      continue;
    }
    double ta = (-hh[k] - oo[k]) / dd[k], tb = (hh[k] - oo[k]) / dd[k];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return std::numeric_limits<double>::infinity();
  }
  return t0;
}

Vec3 pixel_ray(const CameraPose& pose, const Intrinsics& k, double u, double v) {
  return pose.x_axis * ((u - k.cx) / k.fx) + pose.y_axis * ((v - k.cy) / k.fy) + pose.z_axis;
}

void validate(const CameraConfig& c, const std::string& context) {
  const Intrinsics& k = c.intrinsics;
  if (k.width < 32 || k.height < 32 || k.width > 4096 || k.height > 4096)
    throw Error(context + ": image size must be between 32 and 4096 pixels, got " +
                std::to_string(k.width) + " x " + std::to_string(k.height));
  if (!(k.fx > 0 && k.fy > 0)) throw Error(context + ": fx and fy must be > 0");
  if ((c.look_at - c.position).norm() < 1e-6)
    throw Error(context + ": look_at must differ from the camera position");
  const Vec3 f = (c.look_at - c.position).normalized();
  if (std::abs(f.z) > 0.99) throw Error(context + ": the camera must not look straight up or down");
  if (!(c.max_range > 0)) throw Error(context + ": max_range must be > 0");
}

Observation render(const Scene& scene, const CameraConfig& config) {
  validate(config, "camera");
  if (scene.objects.size() > 254) throw Error("render: at most 254 objects per scene");
  const std::vector<RayBox> boxes = scene_ray_boxes(scene);
  const CameraPose pose = camera_pose(config);
  const Intrinsics& k = config.intrinsics;
  Observation obs;
  obs.intrinsics = k;
  obs.depth = cv::Mat::zeros(k.height, k.width, CV_16UC1);
  obs.instance = cv::Mat::zeros(k.height, k.width, CV_8UC1);
  for (int v = 0; v < k.height; ++v) {
    auto* drow = obs.depth.ptr<std::uint16_t>(v);
    auto* irow = obs.instance.ptr<std::uint8_t>(v);
    for (int u = 0; u < k.width; ++u) {
      // Ray through the pixel centre; with camera-frame z = 1, t equals the depth.
      const Vec3 dir = pixel_ray(pose, k, u, v);
      double best = std::numeric_limits<double>::infinity();
      int value = 0;
      for (const RayBox& b : boxes) {
        const double t = ray_entry(b, pose.position, dir);
        if (t < best) best = t, value = b.value;
      }
      if (best <= config.max_range && best > 0) {
        drow[u] = static_cast<std::uint16_t>(std::lround(best * 1000));
        irow[u] = static_cast<std::uint8_t>(value);
      }
    }
  }
  return obs;
}

std::vector<int> visible_pixels(const cv::Mat& instance, int num_objects) {
  std::vector<int> count(num_objects, 0);
  for (int v = 0; v < instance.rows; ++v) {
    const auto* row = instance.ptr<std::uint8_t>(v);
    for (int u = 0; u < instance.cols; ++u)
      if (row[u] >= 1 && row[u] <= num_objects) ++count[row[u] - 1];
  }
  return count;
}

namespace {
Vec3 vec_from(const JsonReader& r, const std::string& key, const Vec3& fallback) {
  if (!r.has(key)) {
    r.number(key, 0);  // mark as seen
    return fallback;
  }
  return vec3_from_json(r.raw(key), r.where(key) + " (m)");
}
}  // namespace

Json to_json(const CameraConfig& c) {
  const Intrinsics& k = c.intrinsics;
  return {{"width", k.width},
          {"height", k.height},
          {"fx", k.fx},
          {"fy", k.fy},
          {"cx", k.cx},
          {"cy", k.cy},
          {"position_m", vec3_json(c.position)},
          {"look_at_m", vec3_json(c.look_at)},
          {"max_range_m", c.max_range}};
}

CameraConfig camera_from_json(const Json& j, const std::string& context,
                              const CameraConfig& defaults) {
  JsonReader r(j, context);
  CameraConfig c = defaults;
  Intrinsics& k = c.intrinsics;
  k.width = r.int_in("width", k.width, 32, 4096);
  k.height = r.int_in("height", k.height, 32, 4096);
  // Without explicit intrinsics for a new size, keep the field of view and centre the image.
  const double sx = double(k.width) / defaults.intrinsics.width;
  const double sy = double(k.height) / defaults.intrinsics.height;
  // Focal lengths from a 1-degree to a 175-degree field of view; the principal point within
  // one image size of the image.
  const int side = std::max(k.width, k.height);
  k.fx = r.number_in("fx", defaults.intrinsics.fx * sx, 0.02 * side, 60.0 * side, "px");
  k.fy = r.number_in("fy", defaults.intrinsics.fy * sy, 0.02 * side, 60.0 * side, "px");
  k.cx = r.number_in("cx", (k.width - 1) / 2.0, -k.width, 2.0 * k.width, "px");
  k.cy = r.number_in("cy", (k.height - 1) / 2.0, -k.height, 2.0 * k.height, "px");
  c.position = vec_from(r, "position_m", c.position);
  c.look_at = vec_from(r, "look_at_m", c.look_at);
  c.max_range = r.number_in("max_range_m", c.max_range, 0.01, 100, "m");
  for (const Vec3* p : {&c.position, &c.look_at})
    for (double x : {p->x, p->y, p->z})
      if (!(std::abs(x) <= 100))
        throw Error(context + ": position_m and look_at_m must lie within 100 m of the shelf");
  r.finish();
  validate(c, context);
  return c;
}

}  // namespace shelfpick
