#include "trial/sequence.hpp"

#include <algorithm>
#include <chrono>
#include <numeric>

#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/labels.hpp"
#include "planner/report.hpp"
#include "sim/pile.hpp"

namespace shelfpick::trial {

namespace {

/// The scene after an action: every object where the extraction left it, without the target
/// (taken out: the robot puts it away) and without objects that fell off the shelf. `kept`
/// receives, for each object of the new scene, its id in `before`.
Scene after_action(const Scene& before, const sim::ExtractionResult& r, std::vector<int>& kept) {
  Scene s = before;
  s.objects.clear();
  kept.clear();
  std::vector<bool> gone(before.objects.size(), false);
  if (r.target_removed) gone[r.target] = true;
  for (const auto& m : r.motions)
    if (m.left_shelf) gone[m.id] = true;
  for (std::size_t i = 0; i < before.objects.size(); ++i) {
    if (gone[i]) continue;
    SceneObject o = before.objects[i];
    o.pose = r.final_poses[i];
    s.objects.push_back(o);
    kept.push_back(static_cast<int>(i));
  }
  return s;
}

/// Retrieve mode with the network: the safest sequence of the beam search that takes the target
/// out; empty mode (no target): the safest sequence of the next removals. Its first action.
class SequencePolicy : public Policy {
 public:
  SequencePolicy(std::unique_ptr<planner::CandidateScorer> scorer, planner::PlannerConfig config,
                 planner::SequenceConfig sequence)
      : planner_(std::move(scorer), config), config_(std::move(config)), sequence_(sequence) {}

  Decision decide(const TrialContext& ctx) const override {
    Decision d;
    planner::PlanInput in;
    in.depth = ctx.obs.depth;
    in.camera = ctx.config.world.camera;
    if (ctx.target) {
      in.target_pixel = pixel_on_object(ctx.obs.instance, *ctx.target);
      if (!in.target_pixel) {
        d.reason = "target not visible";
        return d;
      }
    }
    // No longer than the episode allows: a sequence that cannot end in time is no plan.
    planner::SequenceConfig sequence = sequence_;
    sequence.max_steps = std::max(1, std::min(sequence.max_steps, ctx.actions_left));
    planner::SequencePlan sp;
    try {
      const planner::PlannerConfig config = with_exclusions(config_, ctx);
      sp = ctx.target ? planner::plan_retrieve(planner_, in, config, sequence)
                      : planner::plan_empty(planner_, in, config, sequence);
    } catch (const Error& e) {
      d.reason = e.what();
      return d;
    }
    if (!sp.found()) {
      d.reason = "no safe sequence: " + sp.no_action_reason;
      d.plan = sp.first;
      return d;
    }
    d.plan = sp.first;
    act_on_segments(d, sp.steps.front().pair, ctx.obs);
    d.planned_steps = static_cast<int>(sp.steps.size());
    return d;
  }

 private:
  planner::Planner planner_;
  planner::PlannerConfig config_;
  planner::SequenceConfig sequence_;
};

/// With the true state: a depth-first search of simulated collapse-free sequences, at most
/// `max_steps` long and `max_sims` simulations per decision; its first action. Retrieve: the
/// target first, then one other box out before it, ...; empty: any boxes, max_steps of them.
/// None found: the single action that collapses least (the single-action oracle).
class OracleSequencePolicy : public Policy {
 public:
  OracleSequencePolicy(int max_steps, int max_sims) : max_steps_(max_steps), max_sims_(max_sims) {}

  Decision decide(const TrialContext& ctx) const override {
    Decision d;
    int sims = 0;
    std::vector<Action> seq;
    int steps = std::max(1, std::min(max_steps_, ctx.actions_left));
    if (!ctx.target) steps = std::min(steps, static_cast<int>(ctx.scene.objects.size()));
    const bool found = search(ctx.scene, ctx.target, steps, ctx.config, sims, seq);
    d.any_collapse_free = found;
    if (!found) {
      // No collapse-free sequence found: the single action that collapses least.
      const auto single = make_policy("oracle", "", {}, model::Precision::fp32);
      d = single->decide(ctx);
      d.any_collapse_free = false;
      return d;
    }
    d.act = true;
    d.extract = seq.front().extract;
    d.support = seq.front().support;
    d.planned_steps = static_cast<int>(seq.size());
    return d;
  }

 private:
  struct Action {
    int extract;
    std::optional<int> support;
  };

  /// With a target: `steps` actions at most, the last the target's. Without: `steps` removals
  /// of any boxes (the scene's boxes when fewer). Collapse-free, each one.
  bool search(const Scene& scene, std::optional<int> target, int steps, const TrialConfig& cfg,
              int& sims, std::vector<Action>& out) const {
    if (!target && (steps <= 0 || scene.objects.empty())) {
      out.clear();
      return true;
    }
    const GeneratorConfig& w = cfg.world;
    const Observation obs = render(scene, w.camera);
    const std::vector<int> visible =
        visible_objects(obs, static_cast<int>(scene.objects.size()), w.min_visible_fraction);
    sim::World world(scene, w.physics);
    auto supports_for = [&](int e) {
      std::vector<std::optional<int>> s = {std::nullopt};
      for (int v : visible)
        if (v != e) s.push_back(v);
      return s;
    };
    auto simulate = [&](int e,
                        const std::optional<int>& s) -> std::optional<sim::ExtractionResult> {
      if (sims >= max_sims_) return std::nullopt;
      ++sims;
      try {
        return world.extract(e, s, w.extraction);
      } catch (const sim::UnstableSimulation&) {
        return std::nullopt;
      }
    };
    if (target && std::find(visible.begin(), visible.end(), *target) != visible.end())
      for (const auto& s : supports_for(*target)) {
        const auto r = simulate(*target, s);
        if (r && r->target_removed && r->collapsed.empty()) {
          out = {{*target, s}};
          return true;
        }
      }
    if (target && steps <= 1) return false;
    for (int e : visible) {
      if (target && e == *target) continue;
      for (const auto& s : supports_for(e)) {
        const auto r = simulate(e, s);
        if (!r || !r->target_removed || !r->collapsed.empty()) continue;
        std::vector<int> kept;
        const Scene next = after_action(scene, *r, kept);
        std::optional<int> next_target;
        if (target) {
          const auto it = std::find(kept.begin(), kept.end(), *target);
          if (it == kept.end()) break;  // the target fell off: not this way
          next_target = static_cast<int>(it - kept.begin());
        }
        std::vector<Action> rest;
        if (search(next, next_target, steps - 1, cfg, sims, rest)) {
          out = {{e, s}};
          // The rest in this scene's ids.
          for (Action a : rest) {
            a.extract = kept[a.extract];
            if (a.support) a.support = kept[*a.support];
            out.push_back(a);
          }
          return true;
        }
        break;  // other supports for `e` leave about the same state
      }
    }
    return false;
  }

  int max_steps_, max_sims_;
};

}  // namespace

std::unique_ptr<Policy> make_sequence_policy(const std::string& name, Task task,
                                             const std::string& model,
                                             const planner::PlannerConfig& pc,
                                             const planner::SequenceConfig& sequence,
                                             model::Precision precision) {
  sequence.validate(task == Task::kRetrieve ? "retrieve" : "empty");
  // Empty mode: the network one safe action at a time; the look-ahead (a sequence search over
  // the next removals) measured worse on the tuning seeds and is "lookahead" (docs/trials.md).
  if (name == "lookahead" && task == Task::kRetrieve)
    throw Error("--policy lookahead: empty mode only (in retrieve mode network searches ahead)");
  if ((name == "network" && task == Task::kRetrieve) || name == "lookahead") {
    planner::PlannerConfig plain = pc;  // the search is the look-ahead: no verification
    plain.verify.candidates = 0;
    return std::make_unique<SequencePolicy>(
        planner::network_scorer(model, "cpu", pc.batch, true, precision), plain, sequence);
  }
  if (name == "oracle") return std::make_unique<OracleSequencePolicy>(sequence.max_steps, 300);
  if (name == "greedy" || name == "network") return make_policy("network", model, pc, precision);
  return make_policy(name, model, pc, precision);
}

SequenceOutcome run_sequence_trial(const SequenceTrialConfig& cfg, const Policy& policy,
                                   std::uint64_t seed) {
  if (cfg.max_actions < 1)
    throw Error("trial: max actions must be >= 1, got " + std::to_string(cfg.max_actions));
  SequenceOutcome t;
  t.seed = seed;
  const GeneratorConfig& w = cfg.trial.world;
  Scene scene =
      sim::make_pile(w.objects, w.shelf, w.material, w.pile, w.physics, w.settle, seed).scene;
  t.initial = scene;
  std::vector<int> original(scene.objects.size());  // current id -> first scene's id
  std::iota(original.begin(), original.end(), 0);
  if (cfg.task == Task::kRetrieve) {
    // The target as run_trial draws it in target mode (the same pile, the same target).
    const Observation first = render(scene, w.camera);
    const std::vector<int> visible =
        visible_objects(first, static_cast<int>(scene.objects.size()), w.min_visible_fraction);
    if (visible.empty()) throw Error("trial: no visible object in pile " + std::to_string(seed));
    Rng rng(derive_seed(seed, 0x746172676574ULL));  // "target"
    t.target = visible[rng.below(visible.size())];
  }
  const int limit = cfg.task == Task::kRetrieve
                        ? cfg.max_actions
                        : static_cast<int>(scene.objects.size()) + cfg.max_actions;
  bool collapsed_yet = false;
  std::vector<std::pair<int, std::optional<int>>> blocked_original;  // in the first scene's ids
  for (int k = 0; k < limit && !scene.objects.empty(); ++k) {
    StepRecord r;
    r.before = scene;
    r.ids = original;
    r.observation = render(scene, w.camera);
    if (cfg.trial.noise.enabled()) {
      Rng rng(derive_seed(derive_seed(seed, 0x6e6f697365ULL), k));  // "noise", per step
      r.observation.depth = apply_noise(r.observation.depth, cfg.trial.noise, rng);
    }
    if (t.target) {
      const auto it = std::find(original.begin(), original.end(), *t.target);
      r.target = static_cast<int>(it - original.begin());
    }
    // Actions blocked before, in this scene's ids (both objects still on the shelf).
    std::vector<std::pair<int, std::optional<int>>> excluded;
    const auto now = [&](int id) -> std::optional<int> {
      const auto it = std::find(original.begin(), original.end(), id);
      if (it == original.end()) return std::nullopt;
      return static_cast<int>(it - original.begin());
    };
    for (const auto& [e, sup] : blocked_original) {
      const std::optional<int> ne = now(e), ns = sup ? now(*sup) : std::nullopt;
      if (ne && (!sup || ns)) excluded.emplace_back(*ne, ns);
    }
    const TrialContext ctx{scene,     r.observation, cfg.trial, r.target, derive_seed(seed, k),
                           limit - k, excluded};
    const auto t0 = std::chrono::steady_clock::now();
    r.decision = policy.decide(ctx);
    r.decision_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (!r.decision.act) {
      t.end = "no action: " + r.decision.reason;
      t.steps.push_back(std::move(r));
      break;
    }
    try {
      if (r.decision.simulated) {
        r.result = r.decision.simulated;
      } else {
        sim::World world(scene, w.physics);
        r.result = world.extract(r.decision.extract, r.decision.support, w.extraction);
      }
    } catch (const sim::UnstableSimulation& e) {
      t.end = std::string("simulation became unstable: ") + e.what();
      t.steps.push_back(std::move(r));
      break;
    }
    const sim::ExtractionResult& res = *r.result;
    r.extract_original = original[res.target];
    if (res.support) r.support_original = original[*res.support];
    for (int c : res.collapsed) r.collapsed_original.push_back(original[c]);
    const bool took_target = t.target && res.target_removed && res.target == *r.target;
    if (!res.simulated) {  // the cup or the rod cannot get there: a failure, never executed
      ++t.unreachable;
      t.end = "unreachable: " + res.access.why();
      t.steps.push_back(std::move(r));
      break;
    }
    if (!res.target_removed) {
      ++t.blocked;
      // The robot feels the blocked pull. With nothing fallen it plans again without that
      // action (when the config says so); a blocked pull that toppled something is a collapse.
      if (!cfg.replan_after_block || (res.collapsed.empty() && k + 1 == limit)) {
        t.end = std::string("blocked: ") + sim::to_string(res.blocked);
        if (!res.collapsed.empty()) ++t.collapses;
        t.steps.push_back(std::move(r));
        break;
      }
      blocked_original.emplace_back(*r.extract_original, r.support_original);
    } else {
      ++t.removed;
    }
    if (!res.collapsed.empty()) {
      ++t.collapses;
      collapsed_yet = true;
    } else if (!collapsed_yet && res.target_removed) {
      ++t.removed_before_collapse;
    }
    std::vector<int> kept;
    scene = after_action(scene, res, kept);
    std::vector<int> next(kept.size());
    for (std::size_t i = 0; i < kept.size(); ++i) next[i] = original[kept[i]];
    original = std::move(next);
    t.steps.push_back(std::move(r));
    if (cfg.task == Task::kRetrieve) {
      if (collapsed_yet) {
        t.end = took_target ? "target out, with a collapse"
                : res.target_removed
                    ? "collapse"
                    : std::string("collapse in a blocked pull: ") + sim::to_string(res.blocked);
        break;
      }
      if (took_target) {
        t.success = true;
        t.end = "target out";
        break;
      }
    }
  }
  if (cfg.task == Task::kEmpty) {
    t.success = scene.objects.empty() && t.collapses == 0;
    if (t.end.empty()) t.end = scene.objects.empty() ? "shelf empty" : "action limit";
  } else if (t.end.empty()) {
    t.end = "action limit";
  }
  return t;
}

cv::Mat sequence_strip(const SequenceOutcome& t, const CameraConfig& camera, double threshold) {
  constexpr int kSide = 256, kCaption = 22;
  std::vector<cv::Mat> frames;
  for (std::size_t k = 0; k < t.steps.size(); ++k) {
    const StepRecord& s = t.steps[k];
    cv::Mat above;
    if (s.decision.plan) {
      planner::PlanInput in;
      in.depth = s.observation.depth;
      in.camera = camera;
      above = planner::PlanPainter(*s.decision.plan, in, threshold).chosen();
      // Its label names the planner's segments; the strip names the pile's objects.
      if (const planner::Candidate* c = s.decision.plan->chosen_candidate();
          c && s.extract_original) {
        cv::rectangle(above, {0, 0, above.cols, 42}, cv::Scalar(255, 255, 255), cv::FILLED);
        char label[96];
        std::snprintf(label, sizeof label, "object %d, support %s: r_c %.4f", *s.extract_original,
                      s.support_original ? std::to_string(*s.support_original).c_str() : "none",
                      c->risk);
        cv::putText(above, label, {6, 26}, cv::FONT_HERSHEY_SIMPLEX, 0.8, cv::Scalar(0, 0, 0), 2,
                    cv::LINE_AA);
      }
    } else {
      cv::cvtColor(depth_to_grey(s.observation.depth), above, cv::COLOR_GRAY2BGR);
    }
    Scene after = s.before;
    if (s.result) {
      for (std::size_t i = 0; i < after.objects.size(); ++i)
        after.objects[i].pose = s.result->final_poses[i];
      if (s.result->target_removed)
        after.objects[s.result->target].pose.position = {0, -10, 0};  // carried away
    }
    // Objects in the colours of their first-scene ids, the same in every frame.
    cv::Mat instance = render(after, camera).instance;
    cv::Mat stable = instance.clone();
    for (std::size_t i = 0; i < s.ids.size(); ++i)
      stable.setTo(instance_value(s.ids[i]), instance == instance_value(static_cast<int>(i)));
    cv::Mat below = instance_preview(stable);
    cv::resize(above, above, {kSide, kSide}, 0, 0, cv::INTER_AREA);
    cv::resize(below, below, {kSide, kSide}, 0, 0, cv::INTER_NEAREST);
    cv::Mat caption(kCaption, kSide, CV_8UC3, cv::Scalar(255, 255, 255));
    std::string text = std::to_string(k + 1) + ". ";
    if (!s.result) {
      text += "no action";
    } else {
      text += "E " + std::to_string(*s.extract_original) + " S " +
              (s.support_original ? std::to_string(*s.support_original) : std::string("-")) + ": " +
              s.result->verdict();
    }
    const bool bad = !s.result || !s.result->collapse_free() || !s.result->target_removed;
    cv::putText(caption, text, {4, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                bad ? cv::Scalar(0, 0, 200) : cv::Scalar(0, 120, 0), 1, cv::LINE_AA);
    cv::Mat frame;
    cv::vconcat(std::vector<cv::Mat>{caption, above, below}, frame);
    if (!frames.empty())
      frames.push_back(cv::Mat(frame.rows, 6, CV_8UC3, cv::Scalar(255, 255, 255)));
    frames.push_back(frame);
  }
  if (frames.empty()) return cv::Mat(kSide, kSide, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::Mat strip;
  cv::hconcat(frames, strip);
  return strip;
}

std::string sequence_caption(const SequenceOutcome& t) {
  std::string out;
  if (t.target) out += "Target: object " + std::to_string(*t.target) + ".\n";
  for (std::size_t k = 0; k < t.steps.size(); ++k) {
    const StepRecord& s = t.steps[k];
    char ms[32];
    std::snprintf(ms, sizeof ms, "%.0f ms", s.decision_ms);
    out += std::to_string(k + 1) + ". ";
    if (!s.result) {
      out += "no action: " + s.decision.reason;
    } else {
      out += "extract " + std::to_string(*s.extract_original) + ", support " +
             (s.support_original ? std::to_string(*s.support_original) : std::string("none")) +
             ": " + s.result->verdict();
      if (!s.collapsed_original.empty()) {
        out += " (";
        for (std::size_t i = 0; i < s.collapsed_original.size(); ++i)
          out += (i ? ", " : "") + std::to_string(s.collapsed_original[i]);
        out += ")";
      }
      if (s.decision.planned_steps > 1)
        out += "; planned as step 1 of " + std::to_string(s.decision.planned_steps);
    }
    out += " (" + std::string(ms) + ")\n";
  }
  return out;
}

}  // namespace shelfpick::trial
