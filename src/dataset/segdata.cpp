#include "dataset/segdata.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <thread>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/writer.hpp"

namespace shelfpick {

namespace fs = std::filesystem;

SegDataConfig default_segdata_config(const fs::path& source_dir) {
  SegDataConfig c;
  for (const char* name : {"same", "various"})
    c.sets.push_back(
        load_object_set(source_dir / "configs/objects" / (std::string(name) + ".json")));
  for (const char* s : kPileStyles) c.styles.push_back(s);
  c.noise = parse_noise("gaussian=3,dropout=0.02,scale=0.003,edge=2", "segdata noise");
  c.stereo_noise = parse_noise("gaussian=8,dropout=0.03,scale=0.005,edge=1", "segdata noise");
  // Real sensors' fields of view reach down to 35 degrees (the real photos' sensor) and their
  // shelves are mostly dark.
  c.min_hfov_deg = 30;
  c.dark_shelf_probability = 0.6;
  c.eight_bit_probability = 0.6;
  return c;
}

Json to_json(const SegDataConfig& c) {
  Json sets = Json::array();
  for (const auto& s : c.sets) sets.push_back(to_json(s));
  return Json{
      {"sets", sets},
      {"styles", c.styles},
      {"random_set_probability", c.random_set_probability},
      {"random_box_min_m", vec3_json(c.random_box_min_m)},
      {"random_box_max_m", vec3_json(c.random_box_max_m)},
      {"min_objects", c.min_objects},
      {"max_objects", c.max_objects},
      {"views", c.views},
      {"min_distance_m", c.pose.min_distance_m},
      {"max_distance_m", c.pose.max_distance_m},
      {"lateral_m", c.pose.lateral_m},
      {"height_m", c.pose.height_m},
      {"height_jitter_m", c.height_jitter_m},
      {"aim", vec3_json(c.pose.aim)},
      {"yaw_deg", c.pose.yaw_deg},
      {"pitch_deg", c.pose.pitch_deg},
      {"min_width", c.min_width},
      {"max_width", c.max_width},
      {"min_hfov_deg", c.min_hfov_deg},
      {"max_hfov_deg", c.max_hfov_deg},
      {"shadow_probability", c.shadow_probability},
      {"min_baseline_m", c.min_baseline_m},
      {"max_baseline_m", c.max_baseline_m},
      {"max_labels", c.max_labels},
      {"dark_shelf_probability", c.dark_shelf_probability},
      {"eight_bit_probability", c.eight_bit_probability},
      {"jpeg_probability", c.jpeg_probability},
      {"hand_probability", c.hand_probability},
      {"max_bands", c.max_bands},
      {"max_marks", c.max_marks},
      {"seam_probability", c.seam_probability},
      {"max_seam_px", c.max_seam_px},
      {"tool_probability", c.tool_probability},
      {"min_range_mm", c.min_range_mm},
      {"max_range_mm", c.max_range_mm},
      {"near_margin_mm", c.near_margin_mm},
      {"stereo_probability", c.stereo_probability},
      {"min_stereo_baseline_m", c.min_stereo_baseline_m},
      {"max_stereo_baseline_m", c.max_stereo_baseline_m},
      {"max_flying_px", c.max_flying_px},
      {"stereo_noise", to_string(c.stereo_noise)},
      {"noise", to_string(c.noise)},
      {"noise_from_zero", c.noise_from_zero},
      {"seed", c.seed},
      {"piles", c.piles},
      {"shard", c.shard},
      {"num_shards", c.num_shards},
  };
}

void apply_segdata_settings(SegDataConfig& c, const Json& j, const std::string& context) {
  if (!j.is_object()) throw Error(context + ": must be a JSON object");
  const auto num = [&](const std::string& key, const Json& v) {
    if (!v.is_number()) throw Error(context + ": '" + key + "' must be a number");
    return v.get<double>();
  };
  const auto integer = [&](const std::string& key, const Json& v) {
    if (!v.is_number_integer()) throw Error(context + ": '" + key + "' must be an integer");
    return v.get<int>();
  };
  for (const auto& [key, v] : j.items()) {
    if (key == "sets") {
      if (!v.is_array() || v.empty())
        throw Error(context + ": 'sets' must be a non-empty list of object-set files");
      c.sets.clear();
      for (const auto& p : v) {
        if (!p.is_string()) throw Error(context + ": 'sets' must list file paths (strings)");
        c.sets.push_back(load_object_set(p.get<std::string>()));
      }
    } else if (key == "styles") {
      if (!v.is_array() || v.empty())
        throw Error(context + ": 'styles' must be a non-empty list of pile styles");
      c.styles.clear();
      for (const auto& s : v) {
        if (!s.is_string()) throw Error(context + ": 'styles' must list style names");
        c.styles.push_back(s.get<std::string>());
      }
    } else if (key == "random_set_probability")
      c.random_set_probability = num(key, v);
    else if (key == "random_box_min_m")
      c.random_box_min_m = vec3_from_json(v, context + ": 'random_box_min_m'");
    else if (key == "random_box_max_m")
      c.random_box_max_m = vec3_from_json(v, context + ": 'random_box_max_m'");
    else if (key == "min_objects")
      c.min_objects = integer(key, v);
    else if (key == "max_objects")
      c.max_objects = integer(key, v);
    else if (key == "views")
      c.views = integer(key, v);
    else if (key == "min_distance_m")
      c.pose.min_distance_m = num(key, v);
    else if (key == "max_distance_m")
      c.pose.max_distance_m = num(key, v);
    else if (key == "lateral_m")
      c.pose.lateral_m = num(key, v);
    else if (key == "height_m")
      c.pose.height_m = num(key, v);
    else if (key == "height_jitter_m")
      c.height_jitter_m = num(key, v);
    else if (key == "aim")
      c.pose.aim = vec3_from_json(v, context + ": 'aim'");
    else if (key == "yaw_deg")
      c.pose.yaw_deg = num(key, v);
    else if (key == "pitch_deg")
      c.pose.pitch_deg = num(key, v);
    else if (key == "min_width")
      c.min_width = integer(key, v);
    else if (key == "max_width")
      c.max_width = integer(key, v);
    else if (key == "min_hfov_deg")
      c.min_hfov_deg = num(key, v);
    else if (key == "max_hfov_deg")
      c.max_hfov_deg = num(key, v);
    else if (key == "shadow_probability")
      c.shadow_probability = num(key, v);
    else if (key == "min_baseline_m")
      c.min_baseline_m = num(key, v);
    else if (key == "max_baseline_m")
      c.max_baseline_m = num(key, v);
    else if (key == "max_labels")
      c.max_labels = integer(key, v);
    else if (key == "dark_shelf_probability")
      c.dark_shelf_probability = num(key, v);
    else if (key == "eight_bit_probability")
      c.eight_bit_probability = num(key, v);
    else if (key == "jpeg_probability")
      c.jpeg_probability = num(key, v);
    else if (key == "hand_probability")
      c.hand_probability = num(key, v);
    else if (key == "max_bands")
      c.max_bands = integer(key, v);
    else if (key == "max_marks")
      c.max_marks = integer(key, v);
    else if (key == "seam_probability")
      c.seam_probability = num(key, v);
    else if (key == "max_seam_px")
      c.max_seam_px = integer(key, v);
    else if (key == "tool_probability")
      c.tool_probability = num(key, v);
    else if (key == "min_range_mm")
      c.min_range_mm = num(key, v);
    else if (key == "max_range_mm")
      c.max_range_mm = num(key, v);
    else if (key == "near_margin_mm")
      c.near_margin_mm = num(key, v);
    else if (key == "stereo_probability")
      c.stereo_probability = num(key, v);
    else if (key == "min_stereo_baseline_m")
      c.min_stereo_baseline_m = num(key, v);
    else if (key == "max_stereo_baseline_m")
      c.max_stereo_baseline_m = num(key, v);
    else if (key == "max_flying_px")
      c.max_flying_px = integer(key, v);
    else if (key == "stereo_noise") {
      if (!v.is_string()) throw Error(context + ": 'stereo_noise' must be a noise spec string");
      c.stereo_noise = parse_noise(v.get<std::string>(), context + ": 'stereo_noise'");
    } else if (key == "noise") {
      if (!v.is_string()) throw Error(context + ": 'noise' must be a noise spec string");
      c.noise = parse_noise(v.get<std::string>(), context + ": 'noise'");
    } else if (key == "noise_from_zero") {
      if (!v.is_boolean()) throw Error(context + ": 'noise_from_zero' must be true or false");
      c.noise_from_zero = v.get<bool>();
    } else
      throw Error(context + ": unknown field '" + key + "'");
  }
  validate(c);
}

void validate(const SegDataConfig& c) {
  const auto fail = [](const std::string& field, const std::string& why) {
    throw Error("segdata config: '" + field + "' " + why);
  };
  if (c.sets.empty()) fail("sets", "must name at least one object set");
  if (c.styles.empty()) fail("styles", "must name at least one pile style");
  for (const auto& s : c.styles) {
    bool known = false;
    for (const char* k : kPileStyles) known = known || s == k;
    if (!known) fail("styles", "has an unknown pile style '" + s + "'");
  }
  if (c.min_objects < 1 || c.max_objects < c.min_objects || c.max_objects > 20)
    fail("min_objects/max_objects", "must satisfy 1 <= min <= max <= 20");
  if (c.views < 1 || c.views > 100) fail("views", "must be in 1..100");
  if (!(c.pose.min_distance_m >= 0.2 && c.pose.max_distance_m >= c.pose.min_distance_m &&
        c.pose.max_distance_m <= 2.0))
    fail("min_distance_m/max_distance_m", "must satisfy 0.2 <= min <= max <= 2");
  if (!(c.pose.yaw_deg >= 0 && c.pose.yaw_deg <= 45 && c.pose.pitch_deg >= 0 &&
        c.pose.pitch_deg <= 45))
    fail("yaw_deg/pitch_deg", "must be in 0..45");
  if (c.pose.lateral_m < 0 || c.height_jitter_m < 0)
    fail("lateral_m/height_jitter_m", "must be >= 0");
  if (c.min_width < 64 || c.max_width < c.min_width || c.max_width > 2048)
    fail("min_width/max_width", "must satisfy 64 <= min <= max <= 2048");
  if (!(c.min_hfov_deg >= 20 && c.max_hfov_deg >= c.min_hfov_deg && c.max_hfov_deg <= 120))
    fail("min_hfov_deg/max_hfov_deg", "must satisfy 20 <= min <= max <= 120");
  const std::pair<double, double> sides[] = {{c.random_box_min_m.x, c.random_box_max_m.x},
                                             {c.random_box_min_m.y, c.random_box_max_m.y},
                                             {c.random_box_min_m.z, c.random_box_max_m.z}};
  for (const auto& [lo, hi] : sides)
    if (!(lo >= 0.01)) fail("random_box_min_m", "must be at least 0.01 m in each dimension");
  for (const auto& [lo, hi] : sides)
    if (!(hi >= lo && hi <= 0.4))
      fail("random_box_max_m", "must be >= random_box_min_m and <= 0.4 m in each dimension");
  for (const auto& [name, p] : {std::pair{"random_set_probability", c.random_set_probability},
                                {"shadow_probability", c.shadow_probability},
                                {"dark_shelf_probability", c.dark_shelf_probability},
                                {"eight_bit_probability", c.eight_bit_probability},
                                {"jpeg_probability", c.jpeg_probability},
                                {"hand_probability", c.hand_probability},
                                {"seam_probability", c.seam_probability},
                                {"tool_probability", c.tool_probability},
                                {"stereo_probability", c.stereo_probability}})
    if (!(p >= 0 && p <= 1)) fail(name, "must be a probability in 0..1");
  if (!(c.min_baseline_m > 0 && c.max_baseline_m >= c.min_baseline_m && c.max_baseline_m <= 0.3))
    fail("min_baseline_m/max_baseline_m", "must satisfy 0 < min <= max <= 0.3");
  if (c.max_labels < 0 || c.max_labels > 20) fail("max_labels", "must be in 0..20");
  if (c.max_bands < 0 || c.max_bands > 20) fail("max_bands", "must be in 0..20");
  if (c.max_marks < 0 || c.max_marks > 20) fail("max_marks", "must be in 0..20");
  if (c.max_seam_px < 1 || c.max_seam_px > 10) fail("max_seam_px", "must be in 1..10");
  if (c.max_flying_px < 0 || c.max_flying_px > 10) fail("max_flying_px", "must be in 0..10");
  const bool legacy_range = c.min_range_mm == 0 && c.max_range_mm == 0;
  if (!legacy_range &&
      !(c.min_range_mm >= 50 && c.max_range_mm >= c.min_range_mm && c.max_range_mm <= 2000))
    fail("min_range_mm/max_range_mm", "must satisfy 50 <= min <= max <= 2000 (or both 0)");
  if (!(c.near_margin_mm >= 0 && c.near_margin_mm <= 500))
    fail("near_margin_mm", "must be in 0..500");
  if (!(c.min_stereo_baseline_m > 0 && c.max_stereo_baseline_m >= c.min_stereo_baseline_m &&
        c.max_stereo_baseline_m <= 0.3))
    fail("min_stereo_baseline_m/max_stereo_baseline_m", "must satisfy 0 < min <= max <= 0.3");
  if (c.piles < 1) fail("piles", "must be at least 1");
  if (c.num_shards < 1 || c.shard < 0 || c.shard >= c.num_shards)
    fail("shard", "must be in 0..num_shards-1");
}

Json to_json(const SegImageRecord& r) {
  return Json{{"pile", r.pile},
              {"view", r.view},
              {"depth", r.depth},
              {"instance", r.instance},
              {"camera", to_json(r.camera)},
              {"object_set", r.object_set},
              {"style", r.style},
              {"objects", r.objects},
              {"shadow_baseline_m", r.shadow_baseline_m},
              {"labels", r.labels},
              {"dark_shelf", r.dark_shelf},
              {"eight_bit", r.eight_bit},
              {"jpeg", r.jpeg},
              {"hand", r.hand},
              {"noise", r.noise},
              {"sensor", r.sensor},
              {"artefacts", r.artefacts},
              {"tool", r.tool},
              {"near_mm", r.near_mm},
              {"far_mm", r.far_mm}};
}

SegImageRecord seg_image_from_json(const Json& j, const std::string& context) {
  try {
    SegImageRecord r;
    r.pile = j.at("pile").get<int>();
    r.view = j.at("view").get<int>();
    r.depth = j.at("depth").get<std::string>();
    r.instance = j.at("instance").get<std::string>();
    r.camera = camera_from_json(j.at("camera"), context + ": camera");
    r.object_set = j.at("object_set").get<std::string>();
    r.style = j.at("style").get<std::string>();
    r.objects = j.at("objects").get<int>();
    r.shadow_baseline_m = j.at("shadow_baseline_m").get<double>();
    r.labels = j.at("labels").get<int>();
    r.dark_shelf = j.at("dark_shelf").get<bool>();
    r.eight_bit = j.at("eight_bit").get<bool>();
    r.jpeg = j.at("jpeg").get<bool>();
    r.hand = j.at("hand").get<bool>();
    r.noise = j.value("noise", std::string());    // datasets before noise_from_zero: absent
    r.sensor = j.value("sensor", std::string());  // ... before the real-sensor artefacts
    r.artefacts = j.value("artefacts", std::string());
    r.tool = j.value("tool", false);
    r.near_mm = j.value("near_mm", 0.0);
    r.far_mm = j.value("far_mm", 0.0);
    return r;
  } catch (const Json::exception& e) {
    throw Error(context + ": not a segdata image record (" + e.what() + ")");
  }
}

std::pair<cv::Mat, cv::Mat> render_sensor_view(const Scene& scene, const CameraConfig& camera,
                                               const SegDataConfig& c, Rng& rng,
                                               SegImageRecord& rec) {
  Scene seen = scene;
  rec.hand = rng.uniform() < c.hand_probability;
  if (rec.hand) {  // a gripper-sized block 6-12 cm in front of the opening, before the pile
    SceneObject h;
    h.type = "hand";
    h.size = {0.07, 0.05, 0.10};
    h.pose.position = {rng.uniform(-0.08, 0.08), -rng.uniform(0.06, 0.12) - 0.025,
                       rng.uniform(0.06, 0.2)};
    seen.objects.push_back(h);
  }
  // (Each new draw only where it is on, so that sets made before stay as they were.)
  rec.tool = c.tool_probability > 0 && rng.uniform() < c.tool_probability;
  if (rec.tool) {  // a rod held into the shelf from before it, its tip at the pile's front
    SceneObject t;
    t.type = "tool";
    const double side = rng.uniform(0.012, 0.022), length = rng.uniform(0.15, 0.3);
    t.size = {side, length, side};
    const double yaw = rng.uniform(-0.5, 0.5), pitch = rng.uniform(-0.4, 0.4);
    const double tip_y = rng.uniform(-0.02, 0.04);
    const Vec3 dir{std::sin(yaw) * std::cos(pitch), std::cos(yaw) * std::cos(pitch),
                   std::sin(pitch)};
    const Vec3 tip{rng.uniform(-0.1, 0.1), tip_y, rng.uniform(0.03, 0.22)};
    t.pose.position = {tip.x - dir.x * length / 2, tip.y - dir.y * length / 2,
                       tip.z - dir.z * length / 2};
    // Its long axis (y) turned up by the pitch, then about z by the yaw.
    t.pose.orientation =
        Quat::from_axis_angle({0, 0, 1}, -yaw) * Quat::from_axis_angle({1, 0, 0}, pitch);
    seen.objects.push_back(t);
  }
  const Observation obs = render(seen, camera);
  cv::Mat instance = obs.instance.clone();
  for (int extra = static_cast<int>(scene.objects.size());
       extra < static_cast<int>(seen.objects.size()); ++extra)
    instance.setTo(kInstanceHand, obs.instance == instance_value(extra));
  const bool stereo = c.stereo_probability > 0 && rng.uniform() < c.stereo_probability;
  rec.sensor = stereo ? "stereo" : "structured";
  SensorArtefacts a;
  if (rng.uniform() < c.shadow_probability && !stereo)
    a.shadow_baseline_m = rng.uniform(c.min_baseline_m, c.max_baseline_m);
  a.labels = static_cast<int>(rng.below(static_cast<std::uint64_t>(c.max_labels) + 1));
  a.dark_shelf = rng.uniform() < c.dark_shelf_probability;
  if (c.max_bands > 0)
    a.bands = static_cast<int>(rng.below(static_cast<std::uint64_t>(c.max_bands) + 1));
  if (c.max_marks > 0)
    a.marks = static_cast<int>(rng.below(static_cast<std::uint64_t>(c.max_marks) + 1));
  if (c.seam_probability > 0 && rng.uniform() < c.seam_probability)
    a.seam_px = 1 + static_cast<int>(rng.below(static_cast<std::uint64_t>(c.max_seam_px)));
  if (stereo) {
    a.stereo_baseline_m = rng.uniform(c.min_stereo_baseline_m, c.max_stereo_baseline_m);
    a.stereo_left = rng.uniform() < 0.5;
    a.flying_px = static_cast<int>(rng.below(static_cast<std::uint64_t>(c.max_flying_px) + 1));
  }
  rec.shadow_baseline_m = a.shadow_baseline_m;
  rec.labels = a.labels;
  rec.dark_shelf = a.dark_shelf;
  rec.artefacts = to_string(a);
  // The print and seams go on the objects only, not on a hand or tool; sets made before the
  // new artefacts drew their labels on the render's own instance map (hand included).
  const bool before_new = a.bands == 0 && a.marks == 0 && a.seam_px == 0 && !rec.tool &&
                          c.max_bands == 0 && c.max_marks == 0;
  cv::Mat depth = apply_artefacts(obs.depth, before_new ? obs.instance : instance,
                                  camera.intrinsics.fx, a, rng);
  const NoiseModel& most = stereo ? c.stereo_noise : c.noise;
  const NoiseModel noise = c.noise_from_zero ? noise_from_zero(most, rng) : most;
  rec.noise = to_string(noise);
  depth = apply_noise(depth, noise, rng);
  rec.eight_bit = rng.uniform() < c.eight_bit_probability;
  rec.jpeg = false;
  if (rec.eight_bit) {
    const double front_mm = -camera.position.y * 1000;  // the shelf's opening
    const bool legacy = c.min_range_mm == 0 && c.max_range_mm == 0;
    DepthRange range{front_mm - 20, front_mm + 400};
    if (!legacy) {
      // A sensor set for the pile: its range drawn, starting before the opening, and long
      // enough for the pile's boxes (as the real photos' range is).
      range.near_mm = front_mm - rng.uniform(0, c.near_margin_mm);
      range.far_mm =
          far_end_for_objects(range.near_mm + rng.uniform(c.min_range_mm, c.max_range_mm),
                              obs.depth, instance, kInstanceHand);
    }
    rec.near_mm = range.near_mm;
    rec.far_mm = range.far_mm;
    cv::Mat grey = depth_to_8bit(depth, range, true, !legacy);
    rec.jpeg = rng.uniform() < c.jpeg_probability;
    if (rec.jpeg) {
      std::vector<uchar> bytes;
      const int quality = 80 + static_cast<int>(rng.below(16));
      cv::imencode(".jpg", grey, bytes, {cv::IMWRITE_JPEG_QUALITY, quality});
      grey = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE);
      if (legacy) grey.setTo(0, grey < 8);  // what load_depth read as no return then
    }
    depth = legacy ? depth_from_8bit(grey, range) : read_8bit_depth(grey, range, rec.jpeg);
  }
  return {depth, instance};
}

SegPile make_seg_pile(const SegDataConfig& c, int index) {
  SegPile out;
  out.seed = derive_seed(c.seed, static_cast<std::uint64_t>(index), 0x736567ull);  // "seg"
  Rng rng(out.seed);
  // (No draw when random sets are off, so that such datasets stay as they were made.)
  ObjectSet drawn;
  if (c.random_set_probability > 0 && rng.uniform() < c.random_set_probability) {
    drawn = random_object_set(c.random_box_min_m, c.random_box_max_m, rng);
  }
  const ObjectSet& set = drawn.boxes.empty() ? c.sets[rng.below(c.sets.size())] : drawn;
  out.style = c.styles[rng.below(c.styles.size())];
  out.object_set = set.name;
  PileConfig pile;
  pile.style = out.style;
  // Flat and spread piles drop boxes at even intervals: 10 of the tallest do not fit
  // (make_corpus.sh).
  const int max_n =
      (out.style == "flat" || out.style == "spread") ? std::min(c.max_objects, 9) : c.max_objects;
  const int min_n = std::min(c.min_objects, max_n);
  pile.num_objects =
      min_n + static_cast<int>(rng.below(static_cast<std::uint64_t>(max_n - min_n + 1)));
  // A count that never comes to rest (ten tall boxes upright, say) is tried one box fewer.
  for (;;) {
    try {
      out.scene = sim::make_pile(set, Shelf{}, Material{}, pile, PhysicsSettings{},
                                 sim::PileSettleConfig{}, derive_seed(out.seed, 1))
                      .scene;
      break;
    } catch (const Error&) {
      if (pile.num_objects <= 1) throw;
      --pile.num_objects;
    }
  }
  out.objects = static_cast<int>(out.scene.objects.size());
  char folder[32];
  std::snprintf(folder, sizeof folder, "piles/%06d", index);
  for (int v = 0; v < c.views; ++v) {
    Rng view_rng(derive_seed(out.seed, 2, static_cast<std::uint64_t>(v)));
    Intrinsics k;
    k.width = 8 * static_cast<int>(std::lround(view_rng.uniform(c.min_width, c.max_width) / 8));
    k.height =
        8 * static_cast<int>(std::lround(k.width * (view_rng.uniform() < 0.5 ? 0.75 : 0.8) / 8));
    const double hfov = view_rng.uniform(c.min_hfov_deg, c.max_hfov_deg) * M_PI / 180;
    k.fx = k.fy = k.width / 2.0 / std::tan(hfov / 2);
    k.cx = (k.width - 1) / 2.0 + view_rng.uniform(-0.02, 0.02) * k.width;
    k.cy = (k.height - 1) / 2.0 + view_rng.uniform(-0.02, 0.02) * k.height;
    FrontPoseRange pose = c.pose;
    pose.height_m += view_rng.uniform(-c.height_jitter_m, c.height_jitter_m);
    SegImageRecord rec;
    rec.pile = index;
    rec.view = v;
    rec.camera = random_front_camera(k, pose, view_rng);
    rec.object_set = out.object_set;
    rec.style = out.style;
    rec.objects = out.objects;
    rec.depth = std::string(folder) + "/v" + std::to_string(v) + "-depth.png";
    rec.instance = std::string(folder) + "/v" + std::to_string(v) + "-instance.png";
    auto [depth, instance] = render_sensor_view(out.scene, rec.camera, c, view_rng, rec);
    out.depth.push_back(depth);
    out.instance.push_back(instance);
    out.records.push_back(std::move(rec));
  }
  return out;
}

SegDataSummary generate_segdata(const SegDataConfig& c, const fs::path& folder,
                                const SegDataOptions& opt) {
  validate(c);
  const auto t0 = std::chrono::steady_clock::now();
  Json config_json = to_json(c);
  config_json.erase("shard");  // shards of one dataset share the config
  config_json.erase("num_shards");
  const auto lock = open_dataset_folder(folder, config_json, "segdata.json", "a segdata run");
  const fs::path manifest_path = folder / "manifest.jsonl";
  const fs::path piles_path = folder / "piles.jsonl";

  // Resume: the piles in piles.jsonl are complete; manifest lines of others are dropped.
  bool partial_piles = false, partial_manifest = false;
  const std::vector<std::string> pile_lines = complete_lines(piles_path, &partial_piles);
  std::set<int> done;
  for (std::size_t i = 0; i < pile_lines.size(); ++i) {
    const std::string where = piles_path.string() + ":" + std::to_string(i + 1);
    const Json j = parse_json(pile_lines[i], where);
    if (!j.is_object() || !j.contains("pile") || !j.at("pile").is_number_integer())
      throw Error(where + ": not a pile record");
    done.insert(j.at("pile").get<int>());
  }
  std::vector<std::string> kept;
  for (const std::string& line : complete_lines(manifest_path, &partial_manifest)) {
    const SegImageRecord r =
        seg_image_from_json(parse_json(line, manifest_path.string()), manifest_path.string());
    if (done.count(r.pile)) kept.push_back(line);
  }
  write_file_atomic(manifest_path, join_lines(kept));
  if (partial_piles || !fs::exists(piles_path))
    write_file_atomic(piles_path, join_lines(pile_lines));

  SegDataSummary sum;
  sum.images = static_cast<long long>(kept.size());
  std::vector<int> todo;
  for (int i = c.shard; i < c.piles; i += c.num_shards) {
    ++sum.piles_total;
    if (!done.count(i)) todo.push_back(i);
  }
  sum.piles_before = sum.piles_total - static_cast<int>(todo.size());
  Appender manifest(manifest_path), piles(piles_path);
  const int workers =
      opt.workers > 0 ? opt.workers : static_cast<int>(std::thread::hardware_concurrency());
  const std::function<SegPile(std::size_t)> work = [&](std::size_t k) {
    SegPile p = make_seg_pile(c, todo[k]);
    if (!p.records.empty()) create_folder(folder / fs::path(p.records[0].depth).parent_path());
    for (std::size_t v = 0; v < p.records.size(); ++v) {
      write_png_atomic(folder / p.records[v].depth, p.depth[v]);
      write_png_atomic(folder / p.records[v].instance, p.instance[v]);
    }
    p.depth.clear();
    p.instance.clear();
    p.scene = {};
    return p;
  };
  const std::function<void(std::size_t, SegPile&)> commit = [&](std::size_t k, SegPile& p) {
    std::string lines;
    for (const auto& r : p.records) lines += to_json(r).dump() + "\n";
    manifest.append(lines);
    piles.append(Json{{"pile", todo[k]},
                      {"seed", p.seed},
                      {"object_set", p.object_set},
                      {"style", p.style},
                      {"objects", p.objects},
                      {"images", p.records.size()}}
                     .dump() +
                 "\n");
    sum.images += static_cast<long long>(p.records.size());
    ++sum.piles_new;
    if (opt.progress)
      opt.progress(sum.piles_before + sum.piles_new, sum.piles_total,
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  };
  run_in_order(todo.size(), workers, work, commit, opt.stop);
  sum.complete = sum.piles_before + sum.piles_new == sum.piles_total;
  sum.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return sum;
}

std::vector<SegImageRecord> read_segdata_manifest(const fs::path& folder) {
  const fs::path path = folder / "manifest.jsonl";
  if (!fs::exists(path)) throw Error(path.string() + ": no such file (not a segdata folder?)");
  bool partial = false;
  std::vector<SegImageRecord> out;
  const std::vector<std::string> lines = complete_lines(path, &partial);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::string where = path.string() + ":" + std::to_string(i + 1);
    out.push_back(seg_image_from_json(parse_json(lines[i], where), where));
  }
  return out;
}

}  // namespace shelfpick
