#include "planner/verify.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <functional>
#include <thread>

#include "common/error.hpp"
#include "planner/picture.hpp"
#include "planner/planner.hpp"

namespace shelfpick::planner {

void parallel_jobs(int threads, int jobs, const std::function<void(int)>& work) {
  std::atomic<int> next{0};
  auto loop = [&] {
    for (int j; (j = next++) < jobs;) work(j);
  };
  const int n = std::min(threads, jobs);
  std::vector<std::thread> pool;
  for (int t = 1; t < n; ++t) pool.emplace_back(loop);
  loop();
  for (auto& t : pool) t.join();
}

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
  if (!(deadline_ms >= 0 && deadline_ms <= 600000)) bad("deadline_ms must be in [0, 600000]");
  hypotheses.validate(context + ": verify");
  estimate.validate(context + ": verify");
  fit.validate(context + ": verify");
  completion.validate(context + ": verify");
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
    sim::ExtractionResult r = world.extract(extract, support, config.extraction);
    a.verdict = r.verdict();
    a.collapsed = r.collapsed;
    a.trajectory = std::move(r.trajectory);
  } catch (const sim::UnstableSimulation&) {
    a.verdict = "unstable";
  }
  return a;
}

void verify_plan(Plan& plan, const cv::Mat& depth_mm, const PlannerConfig& config) {
  const VerifyConfig& vc = config.verify;
  const auto t0 = std::chrono::steady_clock::now();
  if (!plan.picture || int(plan.picture->hypotheses.size()) < vc.hypotheses.count) {
    plan.picture = build_picture(plan.segments, depth_mm, plan.frame.camera,
                                 picture_settings(config), vc.hypotheses.count);
  }
  const ScenePicture& pic = *plan.picture;
  PlanVerification v;
  if (plan.chosen) v.network_choice = plan.candidates[*plan.chosen].pair;
  VerifyConfig run = vc;
  run.extraction.tools = tool_model(config.feasibility);
  // The deadline counts from the start of the picture.
  const double spent_before = pic.hypotheses.empty() ? 0 : pic.ms;
  auto elapsed_ms = [&] {
    return spent_before +
           std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  };
  const auto past_deadline = [&] { return vc.deadline_ms > 0 && elapsed_ms() > vc.deadline_ms; };

  std::vector<const Scene*> usable;
  std::vector<int> usable_index;
  std::vector<double> weight;
  for (std::size_t k = 0; k < pic.hypotheses.size(); ++k)
    if (pic.hypotheses[k].usable) {
      usable.push_back(&pic.hypotheses[k].scene);
      usable_index.push_back(static_cast<int>(k));
      weight.push_back(pic.weights.at(k));
    }
  v.hypotheses = static_cast<int>(usable.size());
  const perception::SceneEstimate& est = pic.estimate;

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
  std::size_t done = 0;
  while (done < limit && !usable.empty()) {
    if (done > 0 && vc.time_budget_ms > 0 && elapsed_ms() > vc.time_budget_ms) break;
    if (past_deadline()) {
      v.deadline_hit = true;
      break;
    }
    const std::size_t batch =
        done == 0 ? tied : std::min(limit, done + std::size_t(vc.candidates)) - done;
    // Every (candidate, hypothesis) pair is one job; none starts after the deadline.
    const int jobs = static_cast<int>(batch * usable.size());
    std::vector<SimulatedAction> runs(static_cast<std::size_t>(jobs));
    parallel_jobs(vc.threads, jobs, [&](int j) {
      Candidate& c = plan.candidates[order[done + std::size_t(j) / usable.size()]];
      const Scene& scene = *usable[std::size_t(j) % usable.size()];
      const int e = est.object_of_segment(c.pair.extract);
      const int s = c.pair.support ? est.object_of_segment(*c.pair.support) : -1;
      if (e < 0 || (c.pair.support && s < 0)) {
        runs[std::size_t(j)].verdict = "not estimated";
        return;
      }
      if (past_deadline()) {
        runs[std::size_t(j)].verdict = "deadline";
        return;
      }
      runs[std::size_t(j)] =
          simulate_action(scene, e, s >= 0 ? std::optional<int>(s) : std::nullopt, run);
    });
    bool any_safe = false;
    for (std::size_t k = 0; k < batch; ++k) {
      Candidate& c = plan.candidates[order[done + k]];
      c.sim_verdicts.clear();
      c.sim_replays.clear();
      for (std::size_t h = 0; h < usable.size(); ++h) {
        SimulatedAction& a = runs[k * usable.size() + h];
        c.sim_verdicts.push_back(a.verdict);
        // The replay (ExtractionConfig::record_hz) of each hypothesis simulated.
        if (!a.trajectory.empty())
          c.sim_replays.push_back(
              {usable_index[h], a.verdict, a.collapsed, std::move(a.trajectory)});
      }
      // A candidate whose boxes were not estimated, or which the deadline cut short, has no
      // simulated risk: it keeps its place among the unverified (the verdicts say why).
      if (c.sim_verdicts.front() == "not estimated") continue;
      if (std::count(c.sim_verdicts.begin(), c.sim_verdicts.end(), "deadline") > 0) {
        v.deadline_hit = true;
        continue;
      }
      double bad = 0;
      for (std::size_t h = 0; h < usable.size(); ++h)
        if (c.sim_verdicts[h] != "collapse-free") bad += weight[h];
      c.sim_risk = std::min(1.0, std::max(0.0, bad));
      // (a risk within rounding of 0 is 0: the weights sum to 1)
      if (*c.sim_risk < 1e-9) c.sim_risk = 0.0;
      ++v.simulated;
      any_safe = any_safe || *c.sim_risk == 0;
    }
    done += batch;
    v.considered = static_cast<int>(done);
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
