#include "trial/trial.hpp"

#include <chrono>
#include <map>

#include "common/error.hpp"
#include "common/rng.hpp"
#include "sim/pile.hpp"

namespace shelfpick::trial {

std::optional<int> object_of_segment(const cv::Mat& mask, const cv::Mat& instance) {
  std::map<int, int> votes;
  int total = 0;
  for (int v = 0; v < mask.rows; ++v)
    for (int u = 0; u < mask.cols; ++u) {
      if (!mask.at<std::uint8_t>(v, u)) continue;
      ++total;
      const int k = instance.at<std::uint8_t>(v, u);
      if (k > 0 && k != kInstanceShelf) ++votes[k - 1];
    }
  std::optional<int> best;
  int best_n = 0;
  for (const auto& [id, n] : votes)
    if (n > best_n) best = id, best_n = n;
  if (!best || 2 * best_n < total) return std::nullopt;
  return best;
}

NetworkPolicy::NetworkPolicy(std::unique_ptr<planner::Planner> planner)
    : planner_(std::move(planner)) {}

Decision NetworkPolicy::decide(const Observation& obs, const CameraConfig& camera) const {
  Decision d;
  planner::PlanInput in;
  in.depth = obs.depth;
  in.camera = camera;
  try {
    d.plan = planner_->plan(in);
  } catch (const Error& e) {
    d.reason = e.what();
    return d;
  }
  const planner::Candidate* c = d.plan->chosen_candidate();
  if (!c) {
    d.reason = "no safe action: " + d.plan->no_action_reason;
    return d;
  }
  // The planner's segments are mapped to scene objects only to execute the action.
  const auto e = object_of_segment(d.plan->segment(c->pair.extract).mask, obs.instance);
  if (!e) {
    d.reason = "the chosen target segment is not one object";
    return d;
  }
  d.extract = *e;
  if (c->pair.support) {
    const auto s = object_of_segment(d.plan->segment(*c->pair.support).mask, obs.instance);
    if (!s || *s == *e) {
      d.reason = "the chosen support segment is not one other object";
      return d;
    }
    d.support = s;
  }
  d.act = true;
  return d;
}

TrialOutcome run_trial(const TrialConfig& cfg, const NetworkPolicy& policy, std::uint64_t seed) {
  TrialOutcome t;
  t.seed = seed;
  const GeneratorConfig& w = cfg.world;
  t.before =
      sim::make_pile(w.objects, w.shelf, w.material, w.pile, w.physics, w.settle, seed).scene;
  t.observation = render(t.before, w.camera);
  if (cfg.noise.enabled()) {
    Rng rng(derive_seed(seed, 0x6e6f697365ULL));  // "noise"
    t.observation.depth = apply_noise(t.observation.depth, cfg.noise, rng);
  }
  const auto t0 = std::chrono::steady_clock::now();
  t.decision = policy.decide(t.observation, w.camera);
  t.decision_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  t.after = t.before;
  if (!t.decision.act) return t;
  sim::World world(t.before, w.physics);
  try {
    t.result = world.extract(t.decision.extract, t.decision.support, w.extraction);
  } catch (const sim::UnstableSimulation& e) {
    t.decision.reason = std::string("simulation became unstable: ") + e.what();
    return t;
  }
  for (std::size_t i = 0; i < t.after.objects.size(); ++i)
    t.after.objects[i].pose = t.result->final_poses[i];
  t.success = t.result->target_removed && t.result->collapsed.empty();
  return t;
}

}  // namespace shelfpick::trial
