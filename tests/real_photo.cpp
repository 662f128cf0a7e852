#include "real_photo.hpp"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "perception/segment_count.hpp"
#include "planner/plan_config.hpp"
#include "planner/planner.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "trial/zero_scorer.hpp"

namespace shelfpick::test {

Photo real_like_photo(const std::string& set_name, const std::string& style, std::uint64_t seed,
                      bool dark_shelf, bool jpeg, bool hand) {
  const ObjectSet set = load_object_set(std::filesystem::path(SHELFPICK_SOURCE_DIR) /
                                        "configs/objects" / (set_name + ".json"));
  PileConfig p;
  p.style = style;
  p.num_objects = 6;
  Photo ph;
  ph.scene =
      sim::make_pile(set, Shelf{}, Material{}, p, PhysicsSettings{}, sim::PileSettleConfig{}, seed)
          .scene;
  Rng rng(seed * 7919 + 17);
  ph.truth = random_front_camera({1280, 1024, 1100, 1100, 639.5, 511.5}, FrontPoseRange{}, rng);
  Scene seen = ph.scene;
  if (hand) {  // a gripper-sized block 6-12 cm in front of the opening, before the pile
    SceneObject h;
    h.type = "hand";
    h.size = {0.07, 0.05, 0.10};
    h.pose.position = {rng.uniform(-0.08, 0.08), -rng.uniform(0.06, 0.12) - 0.025,
                       rng.uniform(0.06, 0.2)};
    seen.objects.push_back(h);
    ph.hand = instance_value(static_cast<int>(seen.objects.size()) - 1);
  }
  const Observation obs = render(seen, ph.truth);
  ph.instance = obs.instance;
  SensorArtefacts a;
  a.shadow_baseline_m = 0.08;
  a.labels = 2;
  a.dark_shelf = dark_shelf;
  Rng noise_rng(seed);
  cv::Mat depth = apply_artefacts(obs.depth, obs.instance, ph.truth.intrinsics.fx, a, noise_rng);
  depth = apply_noise(depth, parse_noise("default", "noise"), noise_rng);
  // The sensor's range is set for the shelf: from 2 cm before its opening to 40 cm behind.
  const double front_mm = -ph.truth.position.y * 1000;
  ph.range = {front_mm - 20, front_mm + 400};
  cv::Mat grey = perception::depth_to_8bit(depth, ph.range, true);
  if (jpeg) {
    std::vector<uchar> bytes;
    cv::imencode(".jpg", grey, bytes, {cv::IMWRITE_JPEG_QUALITY, 90});
    grey = cv::imdecode(bytes, cv::IMREAD_GRAYSCALE);
    grey.setTo(0, grey < 8);  // what load_depth reads as no return
  }
  ph.depth = perception::depth_from_8bit(grey, ph.range);
  ph.grey = grey;
  if (const char* dir = std::getenv("SHELFPICK_PHOTO_DIR")) {  // to look at them
    cv::imwrite(std::string(dir) + "/photo" + std::to_string(seed) + (dark_shelf ? "d" : "") +
                    (jpeg ? ".jpg" : ".png"),
                grey);
    cv::imwrite(std::string(dir) + "/instance" + std::to_string(seed) + ".png", obs.instance * 20);
    std::FILE* f = std::fopen((std::string(dir) + "/range" + std::to_string(seed)).c_str(), "w");
    if (f) std::fprintf(f, "%.0f,%.0f\n", ph.range.near_mm, ph.range.far_mm), std::fclose(f);
  }
  return ph;
}

std::vector<MarkedPhoto> real_development_set(const std::string& only) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(SHELFPICK_SOURCE_DIR) / "tests/data/real";
  const Json marks = read_json_file(dir / "marks.json");
  const auto polygon = [](const Json& b, const cv::Mat& like) {
    std::vector<cv::Point> poly;
    for (const auto& p : b["polygon"]) poly.emplace_back(p[0].get<int>(), p[1].get<int>());
    return perception::polygon_mask(poly, like);
  };
  std::vector<MarkedPhoto> out;
  for (const auto& [name, photo] : marks["photos"].items()) {
    if (!only.empty() && name != only) continue;
    MarkedPhoto m;
    m.name = name;
    Intrinsics& k = m.intrinsics;
    k.width = photo["width"], k.height = photo["height"];
    k.fx = k.fy = 2000.0 * k.width / 1280;
    k.cx = (k.width - 1) / 2.0, k.cy = (k.height - 1) / 2.0;
    m.depth = perception::load_depth(dir / name, m.range, k);
    for (const auto& b : photo["boxes"]) {
      m.boxes.push_back(polygon(b, m.depth));
      m.outlines.push_back(polygon(b, cv::Mat(m.depth.size(), CV_16UC1, cv::Scalar(1))));
      m.notes.push_back(b.value("note", ""));
    }
    if (photo.contains("not_boxes"))
      for (const auto& b : photo["not_boxes"]) m.not_boxes.push_back(polygon(b, m.depth));
    out.push_back(std::move(m));
  }
  return out;
}

std::vector<perception::Segment> plan_segments(
    const MarkedPhoto& photo, perception::SegmenterBackend backend,
    const std::shared_ptr<const perception::LearnedSegmenter>& learned, const Json& settings,
    double* ms) {
  planner::PlanInput in;
  in.camera.intrinsics = photo.intrinsics;
  in.pose_known = false;
  in.depth = photo.depth;
  planner::PlannerConfig pc;
  pc.segmenter = perception::settings_for_8bit(pc.segmenter, photo.range);
  pc.segmenter.backend = backend;
  pc.segmenter.learned = learned;
  pc.keep_probabilities = false;
  pc.score_infeasible = false;
  if (!settings.is_null()) pc = planner::planner_config_from_json(settings, "settings", pc);
  const planner::Plan plan = planner::Planner(trial::zero_scorer(), pc).plan(in);
  if (ms) *ms = plan.timing.segmentation;
  return plan.segments;
}

}  // namespace shelfpick::test
