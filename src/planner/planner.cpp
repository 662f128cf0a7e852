#include "planner/planner.hpp"

#include <torch/torch.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

#include "common/error.hpp"
#include "model/inference.hpp"
#include "model/input.hpp"
#include "model/model_file.hpp"
#include "model/net.hpp"
#include "scene/scene.hpp"
#include "sim/world.hpp"

namespace shelfpick::planner {

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// A tool contact of the simulator's tool model (shelf frame) as the planner's ToolPoint.
ToolPoint tool_point_of(const sim::ToolContact& c, const CameraPose& pose, double diameter) {
  ToolPoint t;
  t.point = pose.to_camera(c.point);
  t.direction = (pose.to_camera(c.point + c.direction) - t.point).normalized();
  t.clear_diameter = diameter;
  t.face = c.face;
  return t;
}

/// FeasibilityConfig::by_estimate: the simulator's tool access and pull-path test on the
/// picture's estimate at rest, combined with the image rules' verdicts.
void feasibility_by_estimate(std::vector<Candidate>& cands, const ScenePicture& picture,
                             const CameraConfig& camera, const PlannerConfig& config) {
  const FeasibilityConfig& f = config.feasibility;
  const perception::SceneEstimate& est = picture.estimate;
  if (est.scene.objects.empty()) return;
  const Scene& scene = picture.at_rest();
  const sim::ToolConfig tools = tool_model(f);
  const CameraPose pose = camera_pose(camera);
  const double clearance = sim::ExtractionConfig{}.clearance;
  for (Candidate& c : cands) {
    if (c.infeasible_reason.rfind("excluded", 0) == 0) continue;
    const int e = est.object_of_segment(c.pair.extract);
    const int s = c.pair.support ? est.object_of_segment(*c.pair.support) : -1;
    if (e < 0 || (c.pair.support && s < 0)) continue;  // not estimated: the rules' verdict
    const sim::Access access =
        sim::tool_access(scene, e, s >= 0 ? std::optional<int>(s) : std::nullopt, tools);
    const bool blocked =
        s >= 0 && sim::pull_path_penetration(scene, e, s, clearance) > f.estimate_block_depth;
    const std::string est_reason = !access.reachable ? "estimate: " + access.why()
                                   : blocked         ? "estimate: support in the pull path"
                                                     : "";
    const bool image_ok = c.feasible, reach_ok = access.reachable, est_ok = est_reason.empty();
    bool ok = image_ok;
    if (f.by_estimate == "estimate")
      ok = est_ok;
    else if (f.by_estimate == "and")
      ok = image_ok && est_ok;
    else if (f.by_estimate == "or")
      ok = image_ok || est_ok;
    else if (f.by_estimate == "pull")
      ok = image_ok && !blocked;
    else if (f.by_estimate == "or-pull")
      ok = (image_ok || reach_ok) && !blocked;
    if (ok && !image_ok) {
      // Feasible by the estimate only: its tool contacts are where the tools go.
      if (access.cup) c.suction = tool_point_of(*access.cup, pose, f.suction_diameter);
      if (c.pair.support && access.rod)
        c.support = tool_point_of(*access.rod, pose, f.rod_diameter);
      if (!c.suction || (c.pair.support && !c.support)) continue;
      c.infeasible_reason.clear();
    } else if (!ok && image_ok) {
      c.infeasible_reason = blocked ? "estimate: support in the pull path" : est_reason;
    }
    c.feasible = c.infeasible_reason.empty();
    c.scored = c.feasible || config.score_infeasible;
  }
}

class NetworkScorer : public CandidateScorer {
 public:
  NetworkScorer(const std::string& path, const std::string& device, int batch, bool shared,
                model::Precision precision)
      : net_(loaded(path, model::parse_device(device))),
        batch_(batch),
        shared_(shared),
        precision_(precision),
        name_(path) {
    if (batch < 1) throw Error("scoring batch must be >= 1, got " + std::to_string(batch));
  }

  std::vector<cv::Mat> score(const cv::Mat& depth, const std::vector<cv::Mat>& masks,
                             const std::vector<std::pair<int, int>>& pairs,
                             Timing& timing) override {
    return score_all(depth, masks, pairs, timing).p_collapse;
  }

  Scores score_all(const cv::Mat& depth, const std::vector<cv::Mat>& masks,
                   const std::vector<std::pair<int, int>>& pairs, Timing& timing) override {
    const model::ModelConfig& mc = net_.config();
    Scores scores;
    std::vector<cv::Mat>& out = scores.p_collapse;
    if (pairs.empty()) return scores;
    c10::InferenceMode inference;
    const model::PrecisionGuard autocast(precision_, net_.device());
    const auto t0 = Clock::now();
    const torch::Tensor depth3 = model::depth_input(depth, mc, "depth").to(net_.device());
    std::vector<torch::Tensor> m;
    for (const cv::Mat& mask : masks) m.push_back(model::mask_input(mask, mc, "mask"));
    const torch::Tensor all = torch::cat(m).to(net_.device());
    timing.encoding += ms_since(t0);
    torch::Tensor probs, heads;
    if (shared_) {
      probs = model::score_pairs(net_, depth3, all, pairs, batch_, true, &timing.encoding,
                                 &timing.scoring, &heads)
                  .to(torch::kCPU, torch::kFloat32);
    } else {
      const auto t1 = Clock::now();
      const torch::Tensor none = torch::zeros_like(all[0]).unsqueeze(0);
      std::vector<torch::Tensor> parts;
      for (const auto& [e, s] : pairs)
        parts.push_back(
            net_.predict(depth3, all[e].unsqueeze(0), s < 0 ? none : all[s].unsqueeze(0))
                .select(1, 3));
      probs = torch::cat(parts).to(torch::kCPU, torch::kFloat32);
      timing.scoring += ms_since(t1);
    }
    for (std::int64_t i = 0; i < probs.size(0); ++i)
      out.push_back(model::probability_image(
          probs[i], {static_cast<int>(probs.size(2)), static_cast<int>(probs.size(1))}));
    if (heads.defined()) {
      const torch::Tensor h = heads.to(torch::kCPU, torch::kDouble).contiguous();
      for (std::int64_t i = 0; i < h.size(0); ++i)
        scores.outcomes.emplace_back(h[i].data_ptr<double>(), h[i].data_ptr<double>() + h.size(1));
    }
    return scores;
  }

  std::string name() const override { return name_; }

 private:
  static model::InferenceNet loaded(const std::string& path, torch::Device device) {
    model::CollapseNet net = model::load_model(path);
    net->to(device);
    return model::InferenceNet(*net);
  }

  model::InferenceNet net_;
  int batch_;
  bool shared_;
  model::Precision precision_;
  std::string name_;
};

}  // namespace

std::unique_ptr<CandidateScorer> network_scorer(const std::string& model_path,
                                                const std::string& device, int batch,
                                                bool shared_encoder, model::Precision precision) {
  return std::make_unique<NetworkScorer>(model_path, device, batch, shared_encoder, precision);
}

void PlannerConfig::validate(const std::string& context) const {
  segmenter.validate(context);
  verify.validate(context);
  if (!(threshold > 0 && threshold < 1))
    throw Error(context + ": threshold must be in (0, 1), got " + number_text(threshold));
  if (!(max_risk >= 0 && max_risk <= 1))
    throw Error(context + ": max r_c must be in [0, 1], got " + number_text(max_risk));
  if (batch < 1) throw Error(context + ": batch must be >= 1");
  {
    const std::string& b = feasibility.by_estimate;
    if (b != "image" && b != "estimate" && b != "and" && b != "or" && b != "pull" && b != "or-pull")
      throw Error(context +
                  ": feasibility by_estimate must be image, estimate, and, or, pull or or-pull, "
                  "got '" +
                  b + "'");
  }
  if (ranking != "auto" && ranking != "rc" && ranking != "outcome")
    throw Error(context + ": ranking must be auto, rc or outcome, got '" + ranking + "'");
  if (!(outcome_risk.rc_weight >= 0 && std::isfinite(outcome_risk.rc_weight)))
    throw Error(context + ": outcome_risk.rc_weight must be >= 0");
  if (mode == Mode::kTarget && !target && !target_pixel)
    throw Error(context + ": target mode needs --target ID or --target-pixel U,V");
  if (mode == Mode::kSafest && (target || target_pixel))
    throw Error(context + ": --target/--target-pixel need --mode target");
  if (!(feasibility.suction_diameter > 0))
    throw Error(context +
                ": the suction cup diameter (--suction-mm, suction_diameter_m) must be > 0");
  if (!(feasibility.rod_diameter > 0 && feasibility.min_tool_distance >= 0))
    throw Error(context + ": rod_diameter_m must be > 0 and min_tool_distance_m >= 0");
  if (!(feasibility.block_margin >= 0 && feasibility.block_contact >= 0 &&
        feasibility.block_rise >= 0 && feasibility.block_min_points >= 1 &&
        feasibility.block_min_wedge_points >= 1))
    throw Error(context +
                ": block_margin_m, block_contact_m and block_rise_m must be >= 0, "
                "block_min_points and block_min_wedge_points >= 1");
}

VerifyConfig picture_settings(const PlannerConfig& config) {
  VerifyConfig v = config.verify;
  if (v.estimate.box_sizes.empty()) v.estimate.box_sizes = config.segmenter.box_sizes;
  return v;
}

const perception::Segment& Plan::segment(int id) const {
  for (const auto& s : segments)
    if (s.id == id) return s;
  throw Error("plan: no segment " + std::to_string(id));
}

Planner::Planner(std::unique_ptr<CandidateScorer> scorer, PlannerConfig config)
    : scorer_(std::move(scorer)), config_(std::move(config)) {
  if (!scorer_) throw Error("planner: no scorer");
  config_.validate("planner");
  Scene empty;  // the default shelf, as in the generator
  background_ = render(empty, config_.training_camera).depth;
}

Plan Planner::plan(const PlanInput& in, const PlannerConfig& config) const {
  const auto t0 = Clock::now();
  if (&config != &config_) config.validate("planner");
  const cv::Mat background = same_view(config.training_camera, config_.training_camera)
                                 ? background_
                                 : render(Scene{}, config.training_camera).depth;
  Plan plan;
  // Segmentation (built-in region growing, or the external mask's objects).
  const auto ts = Clock::now();
  // The shelf frame: the pose given, or estimated from the image (intrinsics only).
  plan.frame = in.pose_known ? perception::given_frame(in.camera)
                             : perception::estimate_shelf_frame(in.depth, in.camera.intrinsics,
                                                                Shelf{}, "depth image");
  const CameraConfig& camera = plan.frame.camera;
  perception::SegmenterConfig segmenter = config.segmenter;
  segmenter.workspace = perception::workspace_for(segmenter.workspace, plan.frame);
  plan.segments =
      in.instance.empty()
          ? perception::segment_depth(in.depth, camera, segmenter, "depth image", &plan.smoothing)
          : perception::segments_from_mask(in.depth, in.instance, camera, segmenter, "depth image",
                                           &plan.smoothing);
  plan.timing.segmentation = ms_since(ts);
  if (plan.segments.empty()) throw Error("depth image: no object found in the workspace");

  // Perceive: the picture of the pile (the estimate fitted to the photo, at rest, completed
  // with hidden boxes, and its hypotheses), once; feasibility by estimate, verification and
  // the simulated look-ahead all read it.
  if (config.verify.enabled() || config.feasibility.by_estimate != "image" ||
      config.build_picture) {
    const auto tp = Clock::now();
    plan.picture = build_picture(plan.segments, in.depth, camera, picture_settings(config),
                                 config.verify.enabled() ? config.verify.hypotheses.count : 0);
    plan.timing.picture = ms_since(tp);
  }
  std::vector<int> ids;
  for (const auto& s : plan.segments) ids.push_back(s.id);

  // The target (target mode).
  const Mode mode = in.target_pixel ? Mode::kTarget : config.mode;
  std::optional<int> target = config.target;
  const std::optional<cv::Point> pixel = in.target_pixel ? in.target_pixel : config.target_pixel;
  if (mode == Mode::kTarget && pixel) {
    target.reset();
    const cv::Point p = *pixel;
    if (p.x < 0 || p.y < 0 || p.x >= in.depth.cols || p.y >= in.depth.rows)
      throw Error("--target-pixel " + std::to_string(p.x) + "," + std::to_string(p.y) +
                  ": outside the " + std::to_string(in.depth.cols) + " x " +
                  std::to_string(in.depth.rows) + " image");
    for (const auto& s : plan.segments)
      if (s.mask.at<std::uint8_t>(p)) target = s.id;
    if (!target)
      throw Error("--target-pixel " + std::to_string(p.x) + "," + std::to_string(p.y) +
                  ": no object at this pixel");
  }
  plan.target = mode == Mode::kTarget ? target : std::nullopt;
  const std::vector<CandidatePair> pairs =
      enumerate_candidates(ids, mode, target, config.no_support);

  // Judge: tool points and feasibility (the image rules, then the picture), the network's
  // scores, the choice, then the physics on the picture's hypotheses.
  // Each segment's suction and support points (computed once, used by many candidates).
  std::map<int, std::optional<ToolPoint>> suction_of, support_of;
  std::map<int, SegmentExtent> extent_of;
  const cv::Mat points = perception::depth_to_points(in.depth, camera.intrinsics);
  for (const auto& s : plan.segments) {
    suction_of[s.id] = suction_point(s, points, camera.intrinsics, config.feasibility);
    support_of[s.id] = support_point(s, points, camera, config.feasibility);
    extent_of[s.id] = segment_extent(s, points, camera, config.feasibility);
  }
  // Excluded actions, in segment ids (a pixel outside the image or on no segment: none).
  const auto segment_at = [&](const cv::Point& p) -> std::optional<int> {
    if (p.x < 0 || p.y < 0 || p.x >= in.depth.cols || p.y >= in.depth.rows) return std::nullopt;
    for (const auto& s : plan.segments)
      if (s.mask.at<std::uint8_t>(p)) return s.id;
    return std::nullopt;
  };
  std::vector<CandidatePair> excluded;
  for (const ExcludedAction& x : config.excluded) {
    const std::optional<int> e = segment_at(x.extract);
    const std::optional<int> s = x.support ? segment_at(*x.support) : std::nullopt;
    if (e && (!x.support || s)) excluded.push_back({*e, s});
  }
  const auto is_excluded = [&](const CandidatePair& p) {
    return std::find(excluded.begin(), excluded.end(), p) != excluded.end();
  };
  std::map<int, std::optional<std::string>> cup_path_of;
  std::vector<Candidate> cands;
  for (const CandidatePair& pair : pairs) {
    Candidate c;
    c.pair = pair;
    c.suction = suction_of[pair.extract];
    if (pair.support) c.support = support_of[*pair.support];
    c.infeasible_reason =
        infeasibility(c.suction, c.support, pair.support.has_value(), camera, config.feasibility);
    if (c.infeasible_reason.empty() && pair.support &&
        support_in_pull_path(extent_of.at(pair.extract), extent_of.at(*pair.support),
                             config.feasibility))
      c.infeasible_reason = "support stands in the target's pull path";
    if (c.infeasible_reason.empty()) {
      auto& cup = cup_path_of[pair.extract];  // per target, computed once (may move the point)
      if (!cup)
        cup = cup_path_obstruction(*suction_of[pair.extract], pair.extract, extent_of, camera,
                                   config.feasibility);
      c.suction = suction_of[pair.extract];
      c.infeasible_reason = *cup;
    }
    if (c.infeasible_reason.empty() && pair.support)
      c.infeasible_reason = rod_path_obstruction(*c.support, *pair.support, *c.suction, extent_of,
                                                 camera, config.feasibility);
    if (c.infeasible_reason.empty() && is_excluded(pair))
      c.infeasible_reason = "excluded: tried before and blocked";
    c.feasible = c.infeasible_reason.empty();
    c.scored = c.feasible || config.score_infeasible;
    cands.push_back(std::move(c));
  }
  if (config.feasibility.by_estimate != "image")
    feasibility_by_estimate(cands, *plan.picture, camera, config);

  // Scoring (shared encoder): one mask per segment, candidates index them, in the training
  // camera's view (the photo's returns moved there) unless the photo was taken from it.
  const auto tw = Clock::now();
  cv::Mat objects = cv::Mat::zeros(in.depth.size(), CV_8UC1);
  for (const auto& s : plan.segments) objects.setTo(255, s.mask);
  plan.scoring_view =
      config.score_in_training_view
          ? warp_depth(in.depth, camera, config.training_camera, background, objects)
          : warp_depth(in.depth, camera, camera);
  std::vector<cv::Mat> masks;
  std::map<int, int> index_of;
  std::map<int, bool> in_view;
  for (const auto& s : plan.segments) {
    index_of[s.id] = static_cast<int>(masks.size());
    masks.push_back(warp_mask(s.mask, plan.scoring_view));
    in_view[s.id] = cv::countNonZero(masks.back()) > 0;
  }
  plan.timing.encoding += ms_since(tw);
  std::vector<std::pair<int, int>> indices;
  std::vector<std::size_t> scored;
  for (std::size_t i = 0; i < cands.size(); ++i) {
    const CandidatePair& p = cands[i].pair;
    if (!in_view[p.extract] || (p.support && !in_view[*p.support])) {
      cands[i].scored = cands[i].feasible = false;
      cands[i].infeasible_reason = "not in the view the network was trained on";
    }
    if (!cands[i].scored) continue;
    const CandidatePair& c = cands[i].pair;
    indices.emplace_back(index_of.at(c.extract), c.support ? index_of.at(*c.support) : -1);
    scored.push_back(i);
  }
  const CandidateScorer::Scores scores =
      scorer_->score_all(plan.scoring_view.depth, masks, indices, plan.timing);
  const std::vector<cv::Mat>& p_c = scores.p_collapse;
  if (p_c.size() != indices.size()) throw Error("scorer returned a wrong number of images");
  const bool heads = !scores.outcomes.empty();
  if (heads && scores.outcomes.size() != indices.size())
    throw Error("scorer returned a wrong number of outcomes");
  if (config.ranking == "outcome" && !heads && !indices.empty())
    throw Error("ranking outcome: the model " + scorer_->name() +
                " has no outcome heads (use ranking rc or auto)");
  plan.ranking = config.ranking == "rc" || !heads ? Ranking::kRc : Ranking::kOutcome;
  for (std::size_t k = 0; k < scored.size(); ++k) {
    Candidate& c = cands[scored[k]];
    c.risk = risk_index(p_c[k], config.threshold);
    c.mean_pc = mean_probability(p_c[k]);
    if (heads) {
      c.outcome = scores.outcomes[k];
      c.outcome_risk = config.outcome_risk(c.outcome, c.risk);
    }
    // Kept for pictures at the scorer's size: resizing every candidate's p_C to a 1280 x 1024
    // input would cost more than scoring it; pictures resize the few they draw.
    if (config.keep_probabilities) c.p_collapse = p_c[k];
  }
  std::vector<RankedCandidate> ranked;
  for (const Candidate& c : cands)
    ranked.push_back(
        {c.pair, c.risk, c.mean_pc, c.outcome_risk, c.feasible, c.infeasible_reason, c.scored});
  const Choice choice = choose(ranked, config.max_risk, plan.ranking);
  for (std::size_t i : choice.order) plan.candidates.push_back(std::move(cands[i]));
  if (choice.chosen)
    for (std::size_t k = 0; k < choice.order.size(); ++k)
      if (choice.order[k] == *choice.chosen) plan.chosen = k;
  plan.no_action_reason = choice.no_action_reason;
  if (config.verify.enabled()) {
    const auto tv = Clock::now();
    verify_plan(plan, in.depth, config);
    plan.timing.verify = ms_since(tv);
  }
  plan.timing.total = ms_since(t0);
  return plan;
}

}  // namespace shelfpick::planner
