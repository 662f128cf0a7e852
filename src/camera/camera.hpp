// Front depth camera: pinhole model, exact ray casting against the scene's boxes.
//
// Camera frame: OpenCV/ROS optical frame (x right, y down, z forward). Depth is the z
// coordinate of the seen point in that frame, in millimetres, 0 = no return.
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "common/geometry.hpp"
#include "common/json_util.hpp"
#include "common/rng.hpp"
#include "scene/scene.hpp"

namespace shelfpick {

struct Intrinsics {
  int width = 256, height = 256;
  double fx = 380, fy = 380;      ///< focal lengths, pixels (37 degree field of view)
  double cx = 127.5, cy = 127.5;  ///< principal point, pixels (pixel centres at integers)
};

struct CameraConfig {
  Intrinsics intrinsics;
  Vec3 position{0, -0.45, 0.17};  ///< shelf frame, m (0.45-0.75 m from the objects)
  Vec3 look_at{0, 0.15, 0.05};    ///< a point on the optical axis, shelf frame, m
  double max_range = 2.0;         ///< m; farther surfaces give no return (0)
};

/// Rigid transform of the camera: camera frame -> shelf frame.
struct CameraPose {
  Vec3 position;
  Vec3 x_axis, y_axis, z_axis;  ///< camera axes expressed in the shelf frame
  Vec3 to_camera(const Vec3& p_shelf) const;
  Vec3 to_shelf(const Vec3& p_camera) const;
  /// A direction (rotation only) from the camera frame to the shelf frame.
  Vec3 direction_to_shelf(const Vec3& d_camera) const;
};
CameraPose camera_pose(const CameraConfig& config);

/// Where a hand-placed camera may stand (issue 18's real-like photos): `distance_m` in front of
/// the shelf's opening, up to `lateral_m` to either side, at `height_m`, aimed at the pile
/// (`aim`, shelf frame) and then turned by up to `yaw_deg` and `pitch_deg` either way.
struct FrontPoseRange {
  double min_distance_m = 0.4, max_distance_m = 0.8;
  double lateral_m = 0.05;
  double height_m = 0.17;
  Vec3 aim{0, 0.15, 0.08};
  double yaw_deg = 10, pitch_deg = 10;
};
/// A camera with `intrinsics` at a pose drawn uniformly from `range`.
CameraConfig random_front_camera(const Intrinsics& intrinsics, const FrontPoseRange& range,
                                 Rng& rng);

/// Value in the instance map for pixels that see the shelf.
constexpr int kInstanceShelf = 255;
/// Value in the instance map for object `id` (ids 0..253).
inline int instance_value(int id) { return id + 1; }

/// What the camera sees of a scene.
struct Observation {
  cv::Mat depth;     ///< CV_16UC1, mm, 0 = no return
  cv::Mat instance;  ///< CV_8UC1: 0 nothing, id+1 object id, 255 shelf
  Intrinsics intrinsics;
};

/// Render a scene exactly (ray-box intersection for every pixel centre).
Observation render(const Scene& scene, const CameraConfig& config);

/// The primitive render() casts rays against: an oriented box ready for ray tests.
struct RayBox {
  Vec3 centre, half;
  Quat inverse;  ///< shelf -> box frame
  int value;     ///< instance value
};
RayBox ray_box(const Vec3& centre, const Vec3& half_size, const Quat& orientation, int value);
/// The scene's shelf panels (kInstanceShelf) and objects (instance_value(i)) as ray boxes.
std::vector<RayBox> scene_ray_boxes(const Scene& scene);
/// Smallest t >= 0 where origin + t * dir enters the box, or +inf (slab method, exact).
double ray_entry(const RayBox& box, const Vec3& origin, const Vec3& dir);
/// The ray through pixel (u, v)'s centre, in the shelf frame, scaled so that its camera-frame z
/// is 1: the entry distance along it is the pixel's depth (m).
Vec3 pixel_ray(const CameraPose& pose, const Intrinsics& k, double u, double v);

/// Pixel count of each object in an instance map (index = object id).
std::vector<int> visible_pixels(const cv::Mat& instance, int num_objects);

void validate(const CameraConfig& config, const std::string& context);
Json to_json(const CameraConfig& config);
/// Read a camera config; missing fields keep `defaults`. Intrinsics fields are those of a ROS
/// CameraInfo (width, height, fx, fy, cx, cy).
CameraConfig camera_from_json(const Json& j, const std::string& context,
                              const CameraConfig& defaults = {});

}  // namespace shelfpick
