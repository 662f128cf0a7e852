#include "planner/verify.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <thread>

#include "common/error.hpp"
#include "planner/planner.hpp"

namespace shelfpick::planner {

void VerifyConfig::validate(const std::string& context) const {
  auto bad = [&](const std::string& what) { throw Error(context + ": verify: " + what); };
  if (candidates < 0 || candidates > 100) bad("candidates (K) must be in [0, 100]");
  if (!(margin >= 0 && margin <= 1)) bad("margin must be in [0, 1]");
  if (!(time_budget_ms >= 0 && time_budget_ms <= 60000))
    bad("time_budget_ms must be in [0, 60000]");
  if (max_candidates < 0 || max_candidates > 200) bad("max_candidates must be in [0, 200]");
  if (!(settle_time_s >= 0 && settle_time_s <= 10)) bad("settle_time_s must be in [0, 10]");
  if (!(max_risk >= 0 && max_risk <= 1)) bad("max_risk must be in [0, 1]");
  if (!(max_settle_motion_m >= 0 && max_settle_motion_m <= 1))
    bad("max_settle_motion_m must be in [0, 1]");
  if (threads < 1 || threads > 64) bad("threads must be in [1, 64]");
  if (settle != "held" && settle != "free") bad("settle must be \"held\" or \"free\"");
  hypotheses.validate(context + ": verify");
  estimate.validate(context + ": verify");
}

SettledHypothesis settle_hypothesis(const perception::SceneEstimate& estimate,
                                    const VerifyConfig& config, int index) {
  SettledHypothesis h;
  const auto t0 = std::chrono::steady_clock::now();
  h.scene = perception::hypothesis(estimate, config.hypotheses, index, config.seed);
  if (config.settle_time_s <= 0 || h.scene.objects.empty()) return h;
  try {
    sim::World world(h.scene, config.physics);
    const bool held = config.settle == "held";
    const sim::SettleReport r = held ? world.settle_held(config.held)
                                     : world.settle(sim::RestCriteria{}, config.settle_time_s);
    h.at_rest = r.at_rest;
    const Scene settled = world.snapshot();
    for (std::size_t i = 0; i < settled.objects.size(); ++i) {
      h.moved.push_back(
          (settled.objects[i].pose.position - h.scene.objects[i].pose.position).norm());
      h.moved_m = std::max(h.moved_m, h.moved.back());
    }
    h.usable = !r.left_shelf && (!held || r.at_rest) &&
               (config.max_settle_motion_m <= 0 || h.moved_m <= config.max_settle_motion_m);
    h.scene = settled;
  } catch (const sim::UnstableSimulation&) {
    h.usable = false;
  }
  h.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return h;
}

SimulatedAction simulate_action(const Scene& scene, int extract, std::optional<int> support,
                                const VerifyConfig& config) {
  SimulatedAction a;
  try {
    sim::World world(scene, config.physics);
    const sim::ExtractionResult r = world.extract(extract, support, config.extraction);
    a.verdict = r.verdict();
    a.collapsed = r.collapsed;
  } catch (const sim::UnstableSimulation&) {
    a.verdict = "unstable";
  }
  return a;
}

void verify_plan(Plan& plan, const cv::Mat& depth_mm, const PlannerConfig& config) {
  const VerifyConfig& vc = config.verify;
  const auto t0 = std::chrono::steady_clock::now();
  PlanVerification v;
  perception::BoxEstimateConfig ec = vc.estimate;
  if (ec.box_sizes.empty()) ec.box_sizes = config.segmenter.box_sizes;
  v.estimate = perception::estimate_scene(plan.segments, depth_mm, plan.frame.camera, Shelf{}, ec);
  if (plan.chosen) v.network_choice = plan.candidates[*plan.chosen].pair;
  VerifyConfig run = vc;
  run.extraction.tools = tool_model(config.feasibility);

  // The hypotheses, settled in parallel.
  const int h_count = vc.hypotheses.count;
  std::vector<SettledHypothesis> hyps(static_cast<std::size_t>(h_count));
  auto parallel = [&](int jobs, const auto& work) {
    std::atomic<int> next{0};
    auto loop = [&] {
      for (int j; (j = next++) < jobs;) work(j);
    };
    const int n = std::min(vc.threads, jobs);
    std::vector<std::thread> pool;
    for (int t = 1; t < n; ++t) pool.emplace_back(loop);
    loop();
    for (auto& t : pool) t.join();
  };
  parallel(h_count, [&](int i) { hyps[std::size_t(i)] = settle_hypothesis(v.estimate, run, i); });
  std::vector<const Scene*> usable;
  for (const auto& h : hyps)
    if (h.usable) usable.push_back(&h.scene);
  v.hypotheses = static_cast<int>(usable.size());

  // The network's best feasible candidates (plan.candidates is ranked), K at a time.
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < plan.candidates.size(); ++i)
    if (plan.candidates[i].feasible && plan.candidates[i].scored &&
        plan.candidates[i].risk <= config.max_risk)
      order.push_back(i);
  const std::size_t limit = std::min(
      order.size(), std::size_t(vc.max_candidates > 0 ? vc.max_candidates : 2 * vc.candidates));
  // The first batch: the K best and every one tied with the best (within the margin).
  std::size_t tied = std::min(limit, std::size_t(vc.candidates));
  if (!order.empty() && vc.margin > 0)
    while (tied < limit &&
           plan.candidates[order[tied]].risk <= plan.candidates[order[0]].risk + vc.margin)
      ++tied;
  auto elapsed_ms = [&] {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  };
  std::size_t done = 0;
  while (done < limit && !usable.empty()) {
    if (done > 0 && vc.time_budget_ms > 0 && elapsed_ms() > vc.time_budget_ms) break;
    const std::size_t batch =
        done == 0 ? tied : std::min(limit, done + std::size_t(vc.candidates)) - done;
    // Every (candidate, hypothesis) pair is one job.
    const int jobs = static_cast<int>(batch * usable.size());
    std::vector<std::string> verdicts(static_cast<std::size_t>(jobs));
    parallel(jobs, [&](int j) {
      Candidate& c = plan.candidates[order[done + std::size_t(j) / usable.size()]];
      const Scene& scene = *usable[std::size_t(j) % usable.size()];
      const int e = v.estimate.object_of_segment(c.pair.extract);
      const int s = c.pair.support ? v.estimate.object_of_segment(*c.pair.support) : -1;
      if (e < 0 || (c.pair.support && s < 0)) {
        verdicts[std::size_t(j)] = "not estimated";
        return;
      }
      verdicts[std::size_t(j)] =
          simulate_action(scene, e, s >= 0 ? std::optional<int>(s) : std::nullopt, run).verdict;
    });
    bool any_safe = false;
    for (std::size_t k = 0; k < batch; ++k) {
      Candidate& c = plan.candidates[order[done + k]];
      c.sim_verdicts.assign(verdicts.begin() + std::ptrdiff_t(k * usable.size()),
                            verdicts.begin() + std::ptrdiff_t((k + 1) * usable.size()));
      // A candidate whose boxes were not estimated has no simulated risk: it keeps its place
      // among the unverified (the verdicts say why).
      if (c.sim_verdicts.front() == "not estimated") continue;
      const auto bad = std::count_if(c.sim_verdicts.begin(), c.sim_verdicts.end(),
                                     [](const std::string& x) { return x != "collapse-free"; });
      c.sim_risk = double(bad) / double(usable.size());
      any_safe = any_safe || *c.sim_risk == 0;
    }
    done += batch;
    v.simulated = static_cast<int>(done);
    if (any_safe) break;
  }

  // Re-rank: the verified first (simulated risk, then r_c), then the rest as they were.
  const bool any_verified = std::any_of(plan.candidates.begin(), plan.candidates.end(),
                                        [](const Candidate& c) { return c.sim_risk.has_value(); });
  if (any_verified) {
    std::stable_sort(plan.candidates.begin(), plan.candidates.end(),
                     [](const Candidate& a, const Candidate& b) {
                       if (a.sim_risk.has_value() != b.sim_risk.has_value())
                         return a.sim_risk.has_value();
                       if (!a.sim_risk) return false;
                       if (*a.sim_risk != *b.sim_risk) return *a.sim_risk < *b.sim_risk;
                       return a.risk < b.risk;
                     });
    plan.chosen.reset();
    if (*plan.candidates.front().sim_risk <= vc.max_risk) {
      plan.chosen = 0;
      plan.no_action_reason.clear();
    } else {
      plan.no_action_reason = "every verified candidate's simulated risk exceeds verify max_risk";
    }
  }
  v.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  plan.verification = std::move(v);
}

}  // namespace shelfpick::planner
