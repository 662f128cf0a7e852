#include "camera/sensor.hpp"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "common/error.hpp"

namespace shelfpick {

void RealSensorModel::validate(const std::string& context) const {
  const auto fail = [&](const std::string& what) { throw Error(context + ": " + what); };
  if (intrinsics.width < 16 || intrinsics.height < 16 || !(intrinsics.fx > 0) ||
      !(intrinsics.fy > 0))
    fail("intrinsics must be at least 16 x 16 px with focal lengths > 0");
  if (!(pose.min_distance_m >= 0.2 && pose.max_distance_m >= pose.min_distance_m &&
        pose.max_distance_m <= 2))
    fail("min_distance_m/max_distance_m must satisfy 0.2 <= min <= max <= 2");
  if (!(range_mm >= 20 && range_mm <= 2000)) fail("range_mm must be in 20..2000");
  if (!(near_margin_mm >= 0 && near_margin_mm <= 500)) fail("near_margin_mm must be in 0..500");
  if (jpeg_quality < 0 || jpeg_quality > 100) fail("jpeg_quality must be in 0..100 (0 = PNG)");
  if (max_labels < 0 || max_bands < 0 || max_marks < 0 || max_seam_px < 0)
    fail("max_labels, max_bands, max_marks and max_seam_px must be >= 0");
}

Json to_json(const RealSensorModel& m) {
  return Json{{"width", m.intrinsics.width},
              {"height", m.intrinsics.height},
              {"fx", m.intrinsics.fx},
              {"fy", m.intrinsics.fy},
              {"cx", m.intrinsics.cx},
              {"cy", m.intrinsics.cy},
              {"min_distance_m", m.pose.min_distance_m},
              {"max_distance_m", m.pose.max_distance_m},
              {"lateral_m", m.pose.lateral_m},
              {"height_m", m.pose.height_m},
              {"height_jitter_m", m.height_jitter_m},
              {"yaw_deg", m.pose.yaw_deg},
              {"pitch_deg", m.pose.pitch_deg},
              {"range_mm", m.range_mm},
              {"near_margin_mm", m.near_margin_mm},
              {"jpeg_quality", m.jpeg_quality},
              {"max_labels", m.max_labels},
              {"max_bands", m.max_bands},
              {"max_marks", m.max_marks},
              {"max_seam_px", m.max_seam_px},
              {"dark_shelf", m.dark_shelf},
              {"noise", to_string(m.noise)}};
}

RealSensorModel real_sensor_from_json(const Json& j, const std::string& context,
                                      RealSensorModel m) {
  if (!j.is_object()) throw Error(context + ": must be a JSON object");
  for (const auto& [key, v] : j.items()) {
    const auto num = [&]() {
      if (!v.is_number()) throw Error(context + ": '" + key + "' must be a number");
      return v.get<double>();
    };
    const auto integer = [&]() {
      if (!v.is_number_integer()) throw Error(context + ": '" + key + "' must be an integer");
      return v.get<int>();
    };
    if (key == "width")
      m.intrinsics.width = integer();
    else if (key == "height")
      m.intrinsics.height = integer();
    else if (key == "fx")
      m.intrinsics.fx = num();
    else if (key == "fy")
      m.intrinsics.fy = num();
    else if (key == "cx")
      m.intrinsics.cx = num();
    else if (key == "cy")
      m.intrinsics.cy = num();
    else if (key == "min_distance_m")
      m.pose.min_distance_m = num();
    else if (key == "max_distance_m")
      m.pose.max_distance_m = num();
    else if (key == "lateral_m")
      m.pose.lateral_m = num();
    else if (key == "height_m")
      m.pose.height_m = num();
    else if (key == "height_jitter_m")
      m.height_jitter_m = num();
    else if (key == "yaw_deg")
      m.pose.yaw_deg = num();
    else if (key == "pitch_deg")
      m.pose.pitch_deg = num();
    else if (key == "range_mm")
      m.range_mm = num();
    else if (key == "near_margin_mm")
      m.near_margin_mm = num();
    else if (key == "jpeg_quality")
      m.jpeg_quality = integer();
    else if (key == "max_labels")
      m.max_labels = integer();
    else if (key == "max_bands")
      m.max_bands = integer();
    else if (key == "max_marks")
      m.max_marks = integer();
    else if (key == "max_seam_px")
      m.max_seam_px = integer();
    else if (key == "dark_shelf") {
      if (!v.is_boolean()) throw Error(context + ": 'dark_shelf' must be true or false");
      m.dark_shelf = v.get<bool>();
    } else if (key == "noise") {
      if (!v.is_string()) throw Error(context + ": 'noise' must be a noise spec string");
      m.noise = parse_noise(v.get<std::string>(), context + ": 'noise'");
    } else
      throw Error(context + ": unknown field '" + key + "'");
  }
  m.validate(context);
  return m;
}

SensedImage sense(const Scene& scene, const RealSensorModel& m, Rng& rng) {
  SensedImage out;
  FrontPoseRange pose = m.pose;
  pose.height_m += rng.uniform(-m.height_jitter_m, m.height_jitter_m);
  out.camera = random_front_camera(m.intrinsics, pose, rng);
  const Observation obs = render(scene, out.camera);
  out.instance = obs.instance;
  SensorArtefacts& a = out.artefacts;
  const auto upto = [&](int n) {
    return static_cast<int>(rng.below(static_cast<std::uint64_t>(n) + 1));
  };
  a.labels = upto(m.max_labels);
  a.bands = upto(m.max_bands);
  a.marks = upto(m.max_marks);
  a.seam_px = m.max_seam_px > 0
                  ? 1 + static_cast<int>(rng.below(static_cast<std::uint64_t>(m.max_seam_px)))
                  : 0;
  a.dark_shelf = m.dark_shelf;
  cv::Mat depth = apply_artefacts(obs.depth, obs.instance, m.intrinsics.fx, a, rng);
  out.noise = m.noise;
  depth = apply_noise(depth, m.noise, rng);
  // The range, set for the pile: from before the opening, long enough for its boxes.
  const double front_mm = -out.camera.position.y * 1000;
  out.range.near_mm = std::round(front_mm - rng.uniform(0, m.near_margin_mm));
  out.range.far_mm = std::round(
      far_end_for_objects(out.range.near_mm + m.range_mm, obs.depth, obs.instance, kInstanceShelf));
  out.grey = depth_to_8bit(depth, out.range, true, true);
  out.jpeg = m.jpeg_quality > 0;
  std::vector<uchar> bytes;
  if (out.jpeg)
    cv::imencode(".jpg", out.grey, bytes, {cv::IMWRITE_JPEG_QUALITY, m.jpeg_quality});
  else
    cv::imencode(".png", out.grey, bytes);
  out.encoded.assign(bytes.begin(), bytes.end());
  if (out.jpeg) out.grey = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE);
  return out;
}

}  // namespace shelfpick
