// A real depth sensor as a user's robot meets it (the real photos' sensor, measured in
// docs/segmenter.md "Real photos against the sensor model"): a camera pose of its own before
// the shelf, 8-bit depth over a range set for the pile with its quantisation and near clip,
// JPEG, printed labels and bands, seams and edge dropouts. What `trial --sensor real` sees.
#pragma once

#include <string>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "common/json_util.hpp"
#include "common/rng.hpp"
#include "scene/scene.hpp"

namespace shelfpick {

struct RealSensorModel {
  /// The real photos' sensor at half its size: 1280 x 1024 with fx 2000 (a 35-degree view)
  /// becomes 640 x 512 with fx 1000.
  Intrinsics intrinsics{640, 512, 1000, 1000, 319.5, 255.5};
  /// The pose, drawn per image (the user's mount): distance from the shelf's opening, to the
  /// side, height, aim, yaw and pitch.
  FrontPoseRange pose{0.55, 0.7, 0.03, 0.16, {0, 0.15, 0.08}, 5, 5};
  double height_jitter_m = 0.03;
  /// The 8-bit range: from near_margin_mm (drawn 0..this) before the opening, range_mm long
  /// (the real sensor's 200), longer where the pile's boxes reach farther (set for the pile).
  double range_mm = 200, near_margin_mm = 40;
  int jpeg_quality = 90;  ///< 0 = PNG
  /// Artefacts, each count drawn 0..max per image: labels, bands, text marks; seams
  /// 1..max_seam_px; no dark shelf (the pose is estimated from the shelf's walls and floor).
  int max_labels = 1, max_bands = 1, max_marks = 1, max_seam_px = 2;
  bool dark_shelf = false;
  /// Noise: the real photos' plane noise is 0.5-0.95 mm at 0.65 m.
  NoiseModel noise{1.5, 0.005, 0.002, 1, 15};
  void validate(const std::string& context) const;
};
Json to_json(const RealSensorModel& m);
/// `base` with a settings object's fields (as to_json writes them) applied; unknown fields and
/// bad values are errors naming `context`.
RealSensorModel real_sensor_from_json(const Json& j, const std::string& context,
                                      RealSensorModel base = {});

/// One image as the sensor delivers it.
struct SensedImage {
  CameraConfig camera;  ///< the true camera (the pose drawn); a user knows only the intrinsics
  std::string encoded;  ///< the file as the sensor writes it (JPEG, or PNG with jpeg_quality 0)
  bool jpeg = false;
  cv::Mat grey;      ///< the 8-bit image (decoded)
  DepthRange range;  ///< what the user passes as --depth-range
  cv::Mat instance;  ///< the render's instance map at that camera (for the judge only)
  SensorArtefacts artefacts;
  NoiseModel noise;
};

/// `scene` seen by the sensor, every draw from `rng`.
SensedImage sense(const Scene& scene, const RealSensorModel& model, Rng& rng);

}  // namespace shelfpick
