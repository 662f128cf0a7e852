#include "planner/report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "dataset/labels.hpp"

namespace shelfpick::planner {

namespace fs = std::filesystem;

namespace {

constexpr int kScale = 2;  // pictures are drawn at twice the image size for legible text

Json tool_json(const ToolPoint& t, const CameraPose* pose) {
  Json j = {{"point_camera_m", vec3_json(t.point)},
            {"direction_camera", vec3_json(t.direction)},
            {"face", t.face},
            {"clear_diameter_m", t.clear_diameter}};
  if (pose) {
    j["point_shelf_m"] = vec3_json(pose->to_shelf(t.point));
    j["direction_shelf"] = vec3_json(pose->direction_to_shelf(t.direction));
  }
  return j;
}

/// The outcome heads' probabilities by name (model::kOutcomes).
Json outcome_json(const std::vector<double>& p) {
  static const char* const names[] = {"collapse", "blocked", "unreachable"};
  Json j = Json::object();
  for (std::size_t k = 0; k < p.size() && k < 3; ++k) j[names[k]] = p[k];
  return j;
}

/// `v` rounded to a multiple of 1 / scale (the replay's frames: 1e4, so 0.1 mm and 1e-4 of a
/// quaternion).
double rounded(double v, double scale) { return std::round(v * scale) / scale; }

/// A pose as [x, y, z (m), qw, qx, qy, qz], rounded to 1e-4 (a replay's frame entry).
Json pose7_json(const Pose& p) {
  return {rounded(p.position.x, 1e4),    rounded(p.position.y, 1e4),
          rounded(p.position.z, 1e4),    rounded(p.orientation.w, 1e4),
          rounded(p.orientation.x, 1e4), rounded(p.orientation.y, 1e4),
          rounded(p.orientation.z, 1e4)};
}

/// The replays of one candidate: per hypothesis its index, verdict, the collapsed objects, the
/// rate, and the frames: per object [x, y, z (m, shelf frame), qw, qx, qy, qz].
Json replay_json(const std::vector<SimReplay>& replays) {
  Json out = Json::array();
  for (const SimReplay& r : replays) {
    Json frames = Json::array();
    for (const auto& frame : r.trajectory.frames) {
      Json f = Json::array();
      for (const Pose& p : frame) f.push_back(pose7_json(p));
      frames.push_back(std::move(f));
    }
    out.push_back({{"hypothesis", r.hypothesis},
                   {"verdict", r.verdict},
                   {"collapsed", r.collapsed},
                   {"hz", r.trajectory.hz},
                   {"frames", std::move(frames)}});
  }
  return out;
}

Json candidate_json(const Candidate& c, std::size_t rank, const CameraPose* pose) {
  Json j = {{"rank", rank},
            {"extract", c.pair.extract},
            {"support", c.pair.support ? Json(*c.pair.support) : Json(nullptr)},
            {"risk", c.scored ? Json(c.risk) : Json(nullptr)},
            {"mean_p_collapse", c.scored ? Json(c.mean_pc) : Json(nullptr)},
            {"feasible", c.feasible},
            {"infeasible_reason", c.feasible ? Json(nullptr) : Json(c.infeasible_reason)}};
  j["suction"] = c.suction ? tool_json(*c.suction, pose) : Json(nullptr);
  j["support_tool"] = c.support ? tool_json(*c.support, pose) : Json(nullptr);
  if (!c.outcome.empty()) {
    j["outcome"] = outcome_json(c.outcome);
    j["outcome_risk"] = c.outcome_risk;
  }
  if (c.sim_risk) {
    j["sim_risk"] = *c.sim_risk;
    j["sim_verdicts"] = c.sim_verdicts;
  }
  if (!c.sim_replays.empty()) j["replay"] = replay_json(c.sim_replays);
  return j;
}

/// Where a camera point lies in the image (pixels, not rounded).
cv::Point2d image_point(const Vec3& p, const Intrinsics& k) {
  return {k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy};
}

/// Where a camera point is drawn in a picture `scale` times the image's size.
cv::Point to_pixel(const Vec3& p, const Intrinsics& k, double scale) {
  const cv::Point2d q = image_point(p, k) * scale;
  return {static_cast<int>(std::lround(q.x)), static_cast<int>(std::lround(q.y))};
}

cv::Mat scaled(const cv::Mat& img) {
  cv::Mat out;
  cv::resize(img, out, img.size() * kScale, 0, 0, cv::INTER_NEAREST);
  return out;
}

void caption(cv::Mat& img, const std::string& text, const cv::Scalar& colour, int line = 0) {
  const cv::Point at(6, 18 + 18 * line);
  cv::putText(img, text, at, cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0}, 3, cv::LINE_AA);
  cv::putText(img, text, at, cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv::LINE_AA);
}

std::string pair_text(const CandidatePair& p) {
  return "E" + std::to_string(p.extract) + (p.support ? " S" + std::to_string(*p.support) : " -");
}

}  // namespace

Json picture_json(const ScenePicture& pic) {
  const perception::SceneEstimate& est = pic.estimate;
  Json boxes = Json::array();
  for (const auto& b : est.boxes)
    boxes.push_back({{"segment", b.segment},
                     {"hidden", b.hidden},
                     {"size_m", vec3_json(b.object.size)},
                     {"centre_shelf_m", vec3_json(b.object.pose.position)},
                     {"quat_wxyz",
                      {b.object.pose.orientation.w, b.object.pose.orientation.x,
                       b.object.pose.orientation.y, b.object.pose.orientation.z}},
                     {"size_source", b.size_source},
                     {"hidden_depth_m", {b.depth_min, b.depth_max}},
                     {"residual_mm", b.residual_mm},
                     {"residual_pixels", b.residual_pixels},
                     {"sigma_position_m", vec3_json(b.sigma_position_m)},
                     {"sigma_rotation_deg", vec3_json(b.sigma_rotation_deg)}});
  Json completions = Json::array();
  for (const Completion& c : pic.completions)
    completions.push_back({{"hidden_boxes", c.hidden},
                           {"weight", c.weight},
                           {"at_rest", c.rest.usable},
                           {"seen_motion_m", c.seen_motion_m}});
  Json hypotheses = Json::array();
  for (std::size_t k = 0; k < pic.hypotheses.size(); ++k) {
    // Its boxes (what a replay's frames move, by object id): size, and the segment seen.
    Json objects = Json::array();
    const auto& objs = pic.hypotheses[k].scene.objects;
    for (std::size_t i = 0; i < objs.size(); ++i)
      objects.push_back({{"size_m", vec3_json(objs[i].size)},
                         {"pose", pose7_json(objs[i].pose)},
                         {"segment", i < est.boxes.size() ? est.boxes[i].segment : -1}});
    hypotheses.push_back({{"completion", pic.completion_of.at(k)},
                          {"usable", pic.hypotheses[k].usable},
                          {"weight", pic.weights.at(k)},
                          {"moved_m", pic.hypotheses[k].moved_m},
                          {"objects", std::move(objects)}});
  }
  const Shelf& shelf = est.scene.shelf;
  return {{"shelf_m",
           {{"width", shelf.width},
            {"depth", shelf.depth},
            {"height", shelf.height},
            {"wall", shelf.wall}}},
          {"residual_mm", est.residual_mm},
          {"residual_before_fit_mm", est.residual_before_mm},
          {"depth_scale", est.depth_scale},
          {"unsupported", pic.unsupported},
          {"boxes", boxes},
          {"completions", completions},
          {"hypotheses", hypotheses},
          {"ms",
           {{"total", pic.ms},
            {"fit", pic.fit_ms},
            {"rest", pic.rest_ms},
            {"completions", pic.completion_ms},
            {"hypotheses", pic.hypotheses_ms}}}};
}

Json plan_to_json(const Plan& plan, const PlanInput& in, const PlannerConfig& config,
                  const ReportInfo& info) {
  // The pose planned with: given, or estimated from the image (Plan::frame).
  const CameraPose pose_value = camera_pose(plan.frame.camera);
  const CameraPose* pose = &pose_value;
  Json j;
  j["format"] = "shelfpick-plan";
  j["version"] = kPlanFormatVersion;
  j["model"] = info.model;
  j["mode"] = config.mode == Mode::kSafest ? "safest" : "target";
  j["target"] = plan.target ? Json(*plan.target) : Json(nullptr);
  j["threshold"] = config.threshold;
  j["max_risk"] = config.max_risk;
  j["ranking"] = to_string(plan.ranking);
  j["score_infeasible"] = config.score_infeasible;
  j["image"] = {{"width", in.depth.cols},
                {"height", in.depth.rows},
                {"depth_noise_mm", plan.smoothing.noise_mm},
                {"smooth_radius_px", plan.smoothing.radius_px},
                {"working_scale", plan.smoothing.scale_factor}};
  j["shelf_frame"] = pose != nullptr;
  j["pose"] = perception::frame_json(plan.frame);
  const ViewWarp& view = plan.scoring_view;
  j["scoring_view"] = {{"camera", view.identity ? "photo" : "training"},
                       {"moved_px", view.moved},
                       {"filled_px", view.hole_filled},
                       {"background_px", view.background}};
  const Candidate* chosen = plan.chosen_candidate();
  j["status"] = chosen ? "action" : "no_safe_action";
  j["no_action_reason"] = chosen ? Json(nullptr) : Json(plan.no_action_reason);
  if (chosen) {
    Json a = {{"extract", chosen->pair.extract},
              {"support", chosen->pair.support ? Json(*chosen->pair.support) : Json(nullptr)},
              {"risk", chosen->risk},
              {"mean_p_collapse", chosen->mean_pc}};
    if (!chosen->outcome.empty()) {
      a["outcome"] = outcome_json(chosen->outcome);
      a["outcome_risk"] = chosen->outcome_risk;
    }
    if (chosen->sim_risk) a["sim_risk"] = *chosen->sim_risk;
    a["suction"] = tool_json(*chosen->suction, pose);
    a["support_tool"] = chosen->support ? tool_json(*chosen->support, pose) : Json(nullptr);
    j["action"] = a;
  } else {
    j["action"] = nullptr;
  }
  Json segs = Json::array();
  for (const auto& s : plan.segments) {
    const cv::Rect box = cv::boundingRect(s.mask);
    Json js = {{"id", s.id},
               {"area_px", s.area},
               {"bbox_px", {box.x, box.y, box.width, box.height}},
               {"centroid_camera_m", vec3_json(s.centroid)},
               {"front_normal_camera", vec3_json(s.front_normal)},
               {"faces", s.faces.size()}};
    if (pose) {
      js["centroid_shelf_m"] = vec3_json(pose->to_shelf(s.centroid));
      js["front_normal_shelf"] = vec3_json(pose->direction_to_shelf(s.front_normal));
    }
    segs.push_back(js);
  }
  j["segments"] = segs;
  Json cands = Json::array();
  for (std::size_t i = 0; i < plan.candidates.size(); ++i)
    cands.push_back(candidate_json(plan.candidates[i], i + 1, pose));
  j["candidates"] = cands;
  if (plan.picture) j["picture"] = picture_json(*plan.picture);
  if (plan.verification) {
    const PlanVerification& v = *plan.verification;
    j["verification"] = {
        {"candidates", config.verify.candidates},
        {"hypotheses", config.verify.hypotheses.count},
        {"hypotheses_usable", v.hypotheses},
        {"simulated", v.simulated},
        {"considered", v.considered},
        {"deadline_ms", config.verify.deadline_ms},
        {"deadline_hit", v.deadline_hit},
        {"network_choice",
         v.network_choice
             ? Json({{"extract", v.network_choice->extract},
                     {"support", v.network_choice->support ? Json(*v.network_choice->support)
                                                           : Json(nullptr)}})
             : Json(nullptr)},
        {"ms", v.ms}};
  }
  if (info.with_timing) {
    const Timing& t = plan.timing;
    j["timing_ms"] = {{"load", t.load},       {"segmentation", t.segmentation},
                      {"picture", t.picture}, {"encoding", t.encoding},
                      {"scoring", t.scoring}, {"verify", t.verify},
                      {"total", t.total}};
  }
  return j;
}

PlanPainter::PlanPainter(const Plan& plan, const PlanInput& input, double threshold)
    : plan_(plan), in_(input), threshold_(threshold), preview_(input.depth) {}

cv::Mat PlanPainter::collapse_mask(const Candidate& c) const {
  const cv::Size size = in_.depth.size();
  cv::Mat mask = cv::Mat::zeros(size, CV_8UC1);
  if (c.p_collapse.empty()) return mask;
  cv::Mat p = unwarp_image(c.p_collapse, plan_.scoring_view);
  if (p.size() != size) cv::resize(p, p, size, 0, 0, cv::INTER_LINEAR);
  return p > threshold_;
}

cv::Mat PlanPainter::segmentation() const {
  const cv::Size size = in_.depth.size() * kScale;
  std::vector<perception::Segment> segs = plan_.segments;
  for (auto& s : segs) cv::resize(s.mask, s.mask, size, 0, 0, cv::INTER_NEAREST);
  cv::Mat img = perception::segments_preview(scaled(in_.depth), segs);
  caption(img, std::to_string(plan_.segments.size()) + " objects", {255, 255, 255});
  return img;
}

cv::Mat PlanPainter::candidate(const Candidate& c) const {
  return candidate(c, in_.depth.size() * kScale);
}

cv::Mat PlanPainter::candidate(const Candidate& c, cv::Size size) const {
  cv::Mat label = cv::Mat::zeros(in_.depth.size(), CV_8UC1);
  label.setTo(kCollapse, collapse_mask(c));
  if (c.pair.support) label.setTo(kSupport, plan_.segment(*c.pair.support).mask);
  label.setTo(kExtract, plan_.segment(c.pair.extract).mask);
  cv::Mat img;
  cv::resize(preview_(label), img, size, 0, 0, cv::INTER_NEAREST);
  const double scale = double(size.width) / in_.depth.cols;
  const Intrinsics& k = in_.camera.intrinsics;
  if (c.suction) {
    cv::circle(img, to_pixel(c.suction->point, k, scale), 6, {255, 255, 255}, 2, cv::LINE_AA);
    cv::circle(img, to_pixel(c.suction->point, k, scale), 2, {0, 255, 0}, -1, cv::LINE_AA);
  }
  if (c.support) {
    const cv::Point p = to_pixel(c.support->point, k, scale);
    cv::drawMarker(img, p, {255, 255, 255}, cv::MARKER_TILTED_CROSS, 12, 2, cv::LINE_AA);
  }
  char buf[96];
  if (c.scored)
    std::snprintf(buf, sizeof buf, "%s  r_c %.4f", pair_text(c.pair).c_str(), c.risk);
  else
    std::snprintf(buf, sizeof buf, "%s  not scored", pair_text(c.pair).c_str());
  caption(img, buf, {255, 255, 255});
  if (!c.feasible) {
    cv::line(img, {0, 0}, {img.cols - 1, img.rows - 1}, {0, 0, 255}, 2, cv::LINE_AA);
    cv::line(img, {img.cols - 1, 0}, {0, img.rows - 1}, {0, 0, 255}, 2, cv::LINE_AA);
    caption(img, "infeasible", {0, 0, 255}, 1);
  }
  return img;
}

cv::Mat PlanPainter::chosen() const {
  if (const Candidate* c = plan_.chosen_candidate()) {
    cv::Mat img = candidate(*c);
    caption(img, "chosen (green E, blue S, red predicted C)", {0, 255, 255}, 1);
    return img;
  }
  cv::Mat img;
  cv::cvtColor(scaled(preview_.grey()), img, cv::COLOR_GRAY2BGR);
  caption(img, "no safe action", {0, 0, 255});
  caption(img, plan_.no_action_reason, {0, 0, 255}, 1);
  return img;
}

cv::Mat PlanPainter::grid() const {
  const int n = static_cast<int>(plan_.candidates.size());
  if (n == 0) return chosen();
  const int cols = static_cast<int>(std::ceil(std::sqrt(double(n))));
  const int rows = (n + cols - 1) / cols;
  // Tiles at the pictures' scale, smaller where the grid would be wider than 2400 pixels (so
  // the file stays easy to open): each is drawn at its own size, in its place.
  const cv::Size full = in_.depth.size() * kScale;
  const double shrink = std::min(1.0, 2400.0 / (cols * full.width));
  const cv::Size tile(static_cast<int>(std::lround(full.width * shrink)),
                      static_cast<int>(std::lround(full.height * shrink)));
  cv::Mat grid(rows * tile.height, cols * tile.width, CV_8UC3, cv::Scalar(40, 40, 40));
  cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) {
      cv::Mat t = candidate(plan_.candidates[i], tile);
      if (plan_.chosen && static_cast<int>(*plan_.chosen) == i)
        cv::rectangle(t, {0, 0}, {t.cols - 1, t.rows - 1}, {0, 255, 255}, 4);
      caption(t, "#" + std::to_string(i + 1), {200, 200, 200}, 2);
      t.copyTo(grid(
          cv::Rect((i % cols) * tile.width, (i / cols) * tile.height, tile.width, tile.height)));
    }
  });
  return grid;
}

cv::Mat PlanPainter::scoring_view() const {
  const ViewWarp& view = plan_.scoring_view;
  cv::Mat label = cv::Mat::zeros(view.depth.size(), CV_8UC1);
  std::string text = "scored view: no action";
  if (const Candidate* c = plan_.chosen_candidate()) {
    if (!c->p_collapse.empty()) {
      cv::Mat p;
      cv::resize(c->p_collapse, p, view.depth.size(), 0, 0, cv::INTER_LINEAR);
      label.setTo(kCollapse, p > threshold_);
    }
    if (c->pair.support)
      label.setTo(kSupport, warp_mask(plan_.segment(*c->pair.support).mask, view));
    label.setTo(kExtract, warp_mask(plan_.segment(c->pair.extract).mask, view));
    text = "scored view: " + pair_text(c->pair);
  }
  cv::Mat img = scaled(label_preview(view.depth, label));
  caption(img, text, {255, 255, 255});
  caption(img, "the training camera's view", {0, 255, 255}, 1);
  return img;
}

std::vector<std::pair<std::string, cv::Mat>> PlanPainter::all(bool with_grid) const {
  std::vector<std::pair<std::string, cv::Mat>> out;
  out.emplace_back("segmentation.png", segmentation());
  out.emplace_back("chosen.png", chosen());
  if (with_grid) out.emplace_back("candidates.png", grid());
  if (!plan_.scoring_view.identity) out.emplace_back("scoring_view.png", scoring_view());
  if (plan_.picture)
    out.emplace_back("estimate.png",
                     scaled(perception::estimate_preview(in_.depth, plan_.picture->estimate,
                                                         plan_.segments, plan_.frame.camera)));
  return out;
}

std::vector<int> mask_runs(const cv::Mat& mask) {
  if (mask.type() != CV_8UC1) throw Error("mask runs: the mask must be 8-bit, 1 channel");
  std::vector<int> runs;
  bool inside = false;
  int run = 0;
  for (int v = 0; v < mask.rows; ++v) {
    const auto* m = mask.ptr<std::uint8_t>(v);
    for (int u = 0; u < mask.cols; ++u) {
      if ((m[u] != 0) != inside) {
        runs.push_back(run);
        inside = !inside;
        run = 0;
      }
      ++run;
    }
  }
  runs.push_back(run);
  return runs;
}

Json PlanPainter::regions() const {
  const Intrinsics& k = in_.camera.intrinsics;
  auto pixel = [&](const std::optional<ToolPoint>& t) -> Json {
    if (!t) return nullptr;
    const cv::Point2d q = image_point(t->point, k);
    return {q.x, q.y};
  };
  Json segs = Json::array();
  for (const auto& s : plan_.segments) segs.push_back({{"id", s.id}, {"runs", mask_runs(s.mask)}});
  Json cands = Json::array();
  for (std::size_t i = 0; i < plan_.candidates.size(); ++i) {
    const Candidate& c = plan_.candidates[i];
    cands.push_back({{"rank", i + 1},
                     {"collapse_runs",
                      c.p_collapse.empty() ? Json(nullptr) : Json(mask_runs(collapse_mask(c)))},
                     {"suction_px", pixel(c.suction)},
                     {"support_px", pixel(c.support)}});
  }
  return {{"width", in_.depth.cols},
          {"height", in_.depth.rows},
          {"threshold", threshold_},
          {"segments", segs},
          {"candidates", cands}};
}

Json PlanPainter::cloud(int max_points) const {
  const cv::Mat& depth = in_.depth;
  const Intrinsics& k = in_.camera.intrinsics;
  const CameraPose pose = camera_pose(plan_.frame.camera);
  cv::Mat label(depth.size(), CV_32SC1, cv::Scalar(-1));
  for (const auto& s : plan_.segments) label.setTo(s.id, s.mask);
  const double returns = cv::countNonZero(depth);
  const int step =
      std::max(1, static_cast<int>(std::ceil(std::sqrt(returns / std::max(1, max_points)))));
  Json points = Json::array(), segment = Json::array();
  for (int v = 0; v < depth.rows; v += step)
    for (int u = 0; u < depth.cols; u += step) {
      const std::uint16_t d = depth.at<std::uint16_t>(v, u);
      if (d == 0) continue;
      const double z = d * 1e-3;
      const Vec3 p = pose.to_shelf({(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z});
      for (const double c : {p.x, p.y, p.z}) points.push_back(std::lround(c * 1000));
      segment.push_back(label.at<int>(v, u));
    }
  return {{"step_px", step}, {"points_mm", std::move(points)}, {"segment", std::move(segment)}};
}

std::vector<std::pair<std::string, cv::Mat>> plan_pictures(const Plan& plan, const PlanInput& in,
                                                           double threshold) {
  return PlanPainter(plan, in, threshold).all();
}

void add_plan_pictures(FileBatch& files, const fs::path& dir, const Plan& plan, const PlanInput& in,
                       double threshold) {
  for (const auto& [name, image] : plan_pictures(plan, in, threshold))
    files.add_png(dir / name, image);
}

void write_plan_pictures(const fs::path& dir, const Plan& plan, const PlanInput& in,
                         double threshold) {
  FileBatch files;
  add_plan_pictures(files, dir, plan, in, threshold);
  files.commit();
}

}  // namespace shelfpick::planner
