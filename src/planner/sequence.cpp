#include "planner/sequence.hpp"

#include <algorithm>
#include <chrono>
#include <limits>
#include <set>

#include "camera/camera.hpp"
#include "common/error.hpp"
#include "perception/box_estimate.hpp"

namespace shelfpick::planner {

namespace {

using Clock = std::chrono::steady_clock;
constexpr int kTargetReachPx = 8;

/// A predicted state: the observation with the segments of `removed` taken away.
struct Node {
  cv::Mat depth;
  /// predict "simulate": the predicted scene and, per object, its segment id in the observation.
  Scene scene;
  std::vector<int> segment_of;
  std::vector<int> removed;  ///< in the order taken out
  std::vector<SequenceStep> steps;
  double risk = 0;  ///< sum of the steps' r_c
  double cost = 0;  ///< risk + step_cost per step
  std::optional<Plan> plan;
};

SequenceStep step_of(const Candidate& c) { return {c.pair, c.risk, "", c.suction, c.support}; }

int index_of(const std::vector<int>& ids, int id) {
  const auto it = std::find(ids.begin(), ids.end(), id);
  return it == ids.end() ? -1 : static_cast<int>(it - ids.begin());
}

/// Plans the observation itself into out.first in safest mode, every candidate (taking out
/// another box first is a candidate too); returns the input it planned (no target pixel).
PlanInput plan_observation(const Planner& planner, const PlanInput& input,
                           const PlannerConfig& config, const SequenceConfig& seq,
                           SequencePlan& out) {
  PlannerConfig root = config;
  // The simulated look-ahead starts from the observation's picture (its estimate at rest).
  root.build_picture = root.build_picture || seq.predict == "simulate";
  root.mode = Mode::kSafest;
  root.target.reset();
  root.target_pixel.reset();
  PlanInput in = input;
  in.target_pixel.reset();
  out.first = planner.plan(in, root);
  ++out.states_planned;
  return in;
}

/// The beam search from out.first: sequences that end with out.target out, or (no target)
/// sequences of min(max_steps, segments) removals; the safest into out.steps.
void search(const Planner& planner, const PlanInput& in, const PlannerConfig& config,
            const SequenceConfig& seq, SequencePlan& out);

}  // namespace

void SequenceConfig::validate(const std::string& context) const {
  if (max_steps < 1 || max_steps > 10)
    throw Error(context + ": max_steps must be in 1..10, got " + std::to_string(max_steps));
  if (beam < 1 || beam > 50)
    throw Error(context + ": beam must be in 1..50, got " + std::to_string(beam));
  if (!(risk_budget >= 0 && risk_budget <= 10))
    throw Error(context + ": risk_budget must be in [0, 10], got " + number_text(risk_budget));
  if (!(step_cost >= 0 && step_cost <= 1))
    throw Error(context + ": step_cost must be in [0, 1], got " + number_text(step_cost));
  if (predict != "virtual" && predict != "simulate")
    throw Error(context + ": predict must be \"virtual\" or \"simulate\", got \"" + predict + "\"");
  if (!(sim_penalty >= 0 && sim_penalty <= 10))
    throw Error(context + ": sim_penalty must be in [0, 10], got " + number_text(sim_penalty));
  if (simulate_per_state < 1 || simulate_per_state > 50)
    throw Error(context + ": simulate_per_state must be in 1..50");
}

cv::Mat remove_segment(const cv::Mat& depth, const cv::Mat& segment_mask,
                       const cv::Mat& empty_shelf) {
  if (depth.size() != segment_mask.size() || depth.size() != empty_shelf.size())
    throw Error("remove_segment: depth, mask and shelf images differ in size");
  cv::Mat out = depth.clone();
  empty_shelf.copyTo(out, segment_mask);
  return out;
}

sim::ExtractionResult simulate_removal(Scene& scene, std::vector<int>& ids, int extract,
                                       std::optional<int> support, const VerifyConfig& config) {
  sim::World world(scene, config.physics);
  sim::ExtractionResult r = world.extract(extract, support, config.extraction);
  if (r.simulated)
    for (std::size_t i = 0; i < scene.objects.size(); ++i) scene.objects[i].pose = r.final_poses[i];
  if (r.target_removed || !r.simulated) {
    if (r.target_removed) {
      scene.objects.erase(scene.objects.begin() + extract);
      ids.erase(ids.begin() + extract);
    }
  }
  // Boxes that fell out of the shelf leave the state (as in the closed-loop sequences).
  for (std::size_t i = scene.objects.size(); i-- > 0;) {
    const Vec3 p = scene.objects[i].pose.position;
    if (!scene.shelf.contains(p.x, p.y, p.z)) {
      scene.objects.erase(scene.objects.begin() + static_cast<std::ptrdiff_t>(i));
      ids.erase(ids.begin() + static_cast<std::ptrdiff_t>(i));
    }
  }
  return r;
}

SequencePlan plan_retrieve(const Planner& planner, const PlanInput& input,
                           const PlannerConfig& config, const SequenceConfig& seq) {
  const auto t0 = Clock::now();
  seq.validate("retrieve");
  SequencePlan out;
  const PlanInput in = plan_observation(planner, input, config, seq, out);
  const std::optional<cv::Point> pixel =
      input.target_pixel ? input.target_pixel : config.target_pixel;
  if (pixel) {
    const cv::Point p = *pixel;
    const std::string where = std::to_string(p.x) + "," + std::to_string(p.y);
    if (p.x < 0 || p.y < 0 || p.x >= in.depth.cols || p.y >= in.depth.rows)
      throw Error("--target-pixel " + where + ": outside the " + std::to_string(in.depth.cols) +
                  " x " + std::to_string(in.depth.rows) + " image");
    // The segment under the pixel, else the nearest within kTargetReachPx (a click on an edge
    // the segmentation left out, or on a seam between two faces).
    int best_d2 = kTargetReachPx * kTargetReachPx + 1;
    for (const auto& s : out.first.segments)
      for (int dv = -kTargetReachPx; dv <= kTargetReachPx; ++dv)
        for (int du = -kTargetReachPx; du <= kTargetReachPx; ++du) {
          const cv::Point q(p.x + du, p.y + dv);
          const int d2 = du * du + dv * dv;
          if (d2 >= best_d2 || q.x < 0 || q.y < 0 || q.x >= in.depth.cols || q.y >= in.depth.rows)
            continue;
          if (s.mask.at<std::uint8_t>(q)) best_d2 = d2, out.target = s.id;
        }
    if (!out.target)
      throw Error("--target-pixel " + where + ": no object at this pixel or within " +
                  std::to_string(kTargetReachPx) + " px of it");
  } else if (config.target) {
    for (const auto& s : out.first.segments)
      if (s.id == *config.target) out.target = s.id;
    if (!out.target)
      throw Error("--target " + std::to_string(*config.target) + ": no such object among the " +
                  std::to_string(out.first.segments.size()) + " segments");
  } else {
    throw Error("retrieve mode needs --target ID or --target-pixel U,V");
  }
  out.first.target = *out.target;
  search(planner, in, config, seq, out);
  out.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return out;
}

SequencePlan plan_empty(const Planner& planner, const PlanInput& input, const PlannerConfig& config,
                        const SequenceConfig& seq) {
  const auto t0 = Clock::now();
  seq.validate("empty");
  SequencePlan out;
  const PlanInput in = plan_observation(planner, input, config, seq, out);
  search(planner, in, config, seq, out);
  out.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return out;
}

namespace {

void search(const Planner& planner, const PlanInput& in, const PlannerConfig& config,
            const SequenceConfig& seq, SequencePlan& out) {
  const std::optional<int> target = out.target;
  // Without a target: sequences of this many removals (all boxes when fewer).
  const int length =
      target ? seq.max_steps
             : std::min<int>(seq.max_steps, static_cast<int>(out.first.segments.size()));

  // Predicted states are planned from the camera the observation was planned with, on the
  // remaining segments (an instance mask, so the segments keep their ids).
  const CameraConfig& camera = out.first.frame.camera;
  const cv::Mat shelf = render(Scene{}, camera).depth;
  const auto mask_of = [&](int id) -> const cv::Mat& { return out.first.segment(id).mask; };

  // predict "simulate": the scene estimated from the observation, settled, is the root state.
  const bool simulate = seq.predict == "simulate";
  VerifyConfig vcfg = config.verify;
  vcfg.extraction.tools = tool_model(config.feasibility);
  std::vector<Node> level(1);
  level[0].depth = in.depth;
  level[0].plan = out.first;
  if (simulate) {
    // The plan's picture: the estimate at rest, with the hidden boxes it proposed (segment -1:
    // never a step of the sequence).
    const ScenePicture& pic = out.first.picture.value();
    level[0].scene = pic.at_rest();
    for (const auto& b : pic.estimate.boxes) level[0].segment_of.push_back(b.segment);
  }
  // Simulates c in node n's scene: the verdict, and (when `after`) the state it leaves.
  const auto simulate_step = [&](const Node& n, const Candidate& c, Node* after) {
    Scene scene = n.scene;
    std::vector<int> ids = n.segment_of;
    const int e = index_of(ids, c.pair.extract);
    const int s = c.pair.support ? index_of(ids, *c.pair.support) : -1;
    if (e < 0 || (c.pair.support && s < 0)) return std::string("not estimated");
    std::string verdict;
    try {
      verdict = simulate_removal(scene, ids, e, s >= 0 ? std::optional<int>(s) : std::nullopt, vcfg)
                    .verdict();
    } catch (const sim::UnstableSimulation&) {
      verdict = "unstable";
    }
    ++out.simulated;
    if (after) after->scene = std::move(scene), after->segment_of = std::move(ids);
    return verdict;
  };

  double best_cost = std::numeric_limits<double>::infinity();
  std::vector<SequenceStep> best;
  double best_risk = 0;
  for (int step = 1; step <= length && !level.empty(); ++step) {
    std::vector<Node> children;
    for (const Node& n : level) {
      for (const Candidate& c : n.plan->candidates) {
        if (!c.feasible || !c.scored || c.risk > config.max_risk) continue;
        const double risk = n.risk + c.risk;
        double cost = n.cost + c.risk + seq.step_cost;
        if (risk > seq.risk_budget || cost >= best_cost) continue;
        if (target ? c.pair.extract == *target : step == length) {
          SequenceStep last = step_of(c);
          if (simulate) {
            last.sim_verdict = simulate_step(n, c, nullptr);
            if (last.sim_verdict != "collapse-free") cost += seq.sim_penalty;
            if (cost >= best_cost) continue;
          }
          best_cost = cost, best_risk = risk;
          best = n.steps;
          best.push_back(last);
        } else if (step < length) {
          Node child;
          child.removed = n.removed;
          child.removed.push_back(c.pair.extract);
          child.steps = n.steps;
          child.steps.push_back(step_of(c));
          child.risk = risk, child.cost = cost;
          if (simulate)
            child.scene = n.scene, child.segment_of = n.segment_of;  // simulated when kept
          else
            child.depth = remove_segment(n.depth, mask_of(c.pair.extract), shelf);
          children.push_back(std::move(child));
        }
      }
    }
    if (step == length) break;
    // The `beam` cheapest states; one per set of removed boxes (the cheaper order).
    std::sort(children.begin(), children.end(),
              [](const Node& a, const Node& b) { return a.cost < b.cost; });
    if (simulate) {
      // The cheapest by r_c are simulated (beam x simulate_per_state of them), a step the
      // simulation shows failing pays sim_penalty, and they are ranked again.
      std::vector<Node> simulated;
      std::set<std::vector<int>> tried;
      for (Node& c : children) {
        if (static_cast<int>(simulated.size()) >= seq.beam * seq.simulate_per_state) break;
        if (c.cost >= best_cost) break;
        std::vector<int> key = c.removed;
        std::sort(key.begin(), key.end());
        if (!tried.insert(key).second) continue;
        Candidate action;
        action.pair = c.steps.back().pair;
        Node parent;
        parent.scene = c.scene, parent.segment_of = c.segment_of;
        c.steps.back().sim_verdict = simulate_step(parent, action, &c);
        if (c.steps.back().sim_verdict != "collapse-free") c.cost += seq.sim_penalty;
        simulated.push_back(std::move(c));
      }
      std::sort(simulated.begin(), simulated.end(),
                [](const Node& a, const Node& b) { return a.cost < b.cost; });
      children = std::move(simulated);
    }
    std::vector<Node> kept;
    std::set<std::vector<int>> seen;
    for (Node& c : children) {
      if (static_cast<int>(kept.size()) >= seq.beam) break;
      if (c.cost >= best_cost) break;  // cannot end cheaper than the best found
      std::vector<int> key = c.removed;
      std::sort(key.begin(), key.end());
      if (!seen.insert(key).second) continue;
      PlanInput vin;
      vin.camera = camera;
      vin.pose_known = true;
      vin.instance = cv::Mat::zeros(in.depth.size(), CV_8UC1);
      if (simulate) {
        // The predicted scene as the camera would see it, each box under its observation id.
        const Observation o = render(c.scene, camera);
        vin.depth = o.depth;
        for (std::size_t k = 0; k < c.segment_of.size(); ++k)
          vin.instance.setTo(c.segment_of[k] + 1, o.instance == instance_value(int(k)));
      } else {
        vin.depth = c.depth;
        for (const auto& s : out.first.segments)
          if (std::find(c.removed.begin(), c.removed.end(), s.id) == c.removed.end())
            vin.instance.setTo(s.id + 1, s.mask);
      }
      PlannerConfig vc = config;
      vc.keep_probabilities = false;
      vc.verify.candidates = 0;  // the search itself is the look-ahead
      vc.target_pixel.reset();
      if (target && step + 1 == length) {  // the last step can only be the target's
        vc.mode = Mode::kTarget;
        vc.target = target;
      } else {
        vc.mode = Mode::kSafest;
        vc.target.reset();
      }
      try {
        c.plan = planner.plan(vin, vc);
      } catch (const Error&) {
        continue;  // the predicted state cannot be planned on (the target lost, say)
      }
      ++out.states_planned;
      kept.push_back(std::move(c));
    }
    level = std::move(kept);
  }
  // Without a target and no sequence within the budget: the safest single action (as the
  // planner chose it), so that an empty-mode robot is never worse off than without look-ahead.
  if (!target && best.empty() && out.first.chosen) {
    best = {step_of(*out.first.chosen_candidate())};
    best_risk = best.front().risk;
  }
  out.steps = best;
  out.total_risk = best_risk;
  if (best.empty())
    out.no_action_reason =
        target
            ? "no sequence of at most " + std::to_string(seq.max_steps) +
                  " feasible actions takes the target out within the risk budget " +
                  number_text(seq.risk_budget)
            : "no sequence of " + std::to_string(length) +
                  " feasible actions stays within the risk budget " + number_text(seq.risk_budget);
  // The first plan's chosen action is the sequence's first (for its JSON and pictures).
  out.first.chosen.reset();
  for (std::size_t i = 0; i < out.first.candidates.size() && !best.empty(); ++i)
    if (out.first.candidates[i].pair == best.front().pair) out.first.chosen = i;
  if (!out.first.chosen) out.first.no_action_reason = out.no_action_reason;
}

}  // namespace

Json sequence_to_json(const SequencePlan& sp, const SequenceConfig& c) {
  Json steps = Json::array();
  for (const SequenceStep& s : sp.steps) {
    Json j = {{"extract", s.pair.extract},
              {"support", s.pair.support ? Json(*s.pair.support) : Json(nullptr)},
              {"risk", s.risk}};
    if (!s.sim_verdict.empty()) j["sim_verdict"] = s.sim_verdict;
    steps.push_back(j);
  }
  return {{"found", sp.found()},
          {"max_steps", c.max_steps},
          {"beam", c.beam},
          {"risk_budget", c.risk_budget},
          {"total_risk", sp.total_risk},
          {"states_planned", sp.states_planned},
          {"predict", c.predict},
          {"simulated", sp.simulated},
          {"ms", sp.ms},
          {"steps", steps}};
}

}  // namespace shelfpick::planner
