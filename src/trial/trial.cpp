#include "trial/trial.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/imgproc.hpp>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/labels.hpp"
#include "perception/input.hpp"
#include "perception/segmenter.hpp"
#include "sim/pile.hpp"
#include "trial/zero_scorer.hpp"

namespace shelfpick::trial {

const std::vector<std::string> kPolicies = {"network",   "verify",    "random",
                                            "nosupport", "heuristic", "oracle"};

namespace {

class ZeroScorer : public planner::CandidateScorer {
 public:
  std::vector<cv::Mat> score(const cv::Mat& depth, const std::vector<cv::Mat>&,
                             const std::vector<std::pair<int, int>>& pairs,
                             planner::Timing&) override {
    return std::vector<cv::Mat>(pairs.size(), cv::Mat::zeros(depth.size(), CV_32FC1));
  }
  std::string name() const override { return "none"; }
};

/// Base of the policies that plan on the observation: segmentation, candidates, feasibility.
class PlannerPolicy : public Policy {
 public:
  PlannerPolicy(std::unique_ptr<planner::CandidateScorer> scorer, planner::PlannerConfig config)
      : planner_(std::move(scorer), std::move(config)) {}

  Decision decide(const TrialContext& ctx) const override {
    Decision d;
    planner::PlanInput in;
    in.depth = ctx.obs.depth;
    in.camera = ctx.camera ? *ctx.camera : ctx.config.world.camera;
    in.pose_known = ctx.camera == nullptr;
    if (ctx.target) {
      in.target_pixel = pixel_on_object(ctx.obs.instance, *ctx.target);
      if (!in.target_pixel) {
        d.reason = "target not visible";
        return d;
      }
    }
    try {
      if (ctx.range) {  // as plan --depth-range reads an 8-bit image
        planner::PlannerConfig pc =
            ctx.excluded.empty() ? planner_.config() : with_exclusions(planner_.config(), ctx);
        pc.segmenter = perception::settings_for_8bit(pc.segmenter, *ctx.range);
        d.plan = planner_.plan(in, pc);
      } else {
        d.plan = ctx.excluded.empty() ? planner_.plan(in)
                                      : planner_.plan(in, with_exclusions(planner_.config(), ctx));
      }
    } catch (const Error& e) {
      d.reason = e.what();
      return d;
    }
    const std::optional<std::size_t> pick = choose(*d.plan, ctx);
    if (!pick) {
      d.reason = "no safe action: " + (d.plan->no_action_reason.empty()
                                           ? std::string("no feasible candidate")
                                           : d.plan->no_action_reason);
      return d;
    }
    const planner::Candidate& c = d.plan->candidates[*pick];
    d.plan->chosen = *pick;
    act_on_segments(d, c.pair, ctx.obs);
    return d;
  }

 protected:
  /// Index into the plan's ranked candidates, or nullopt for no action.
  virtual std::optional<std::size_t> choose(const planner::Plan& plan,
                                            const TrialContext& ctx) const = 0;
  planner::Planner planner_;
};

/// The planner as it is: the safest feasible candidate by the network.
class NetworkPolicy : public PlannerPolicy {
 public:
  using PlannerPolicy::PlannerPolicy;

 protected:
  std::optional<std::size_t> choose(const planner::Plan& plan, const TrialContext&) const override {
    return plan.chosen;
  }
};

/// The network's safest feasible candidate without a support (the support arm left out).
class NoSupportPolicy : public PlannerPolicy {
 public:
  using PlannerPolicy::PlannerPolicy;

 protected:
  std::optional<std::size_t> choose(const planner::Plan& plan, const TrialContext&) const override {
    for (std::size_t i = 0; i < plan.candidates.size(); ++i) {
      const auto& c = plan.candidates[i];
      if (c.feasible && !c.pair.support && c.risk <= planner_.config().max_risk) return i;
    }
    return std::nullopt;
  }
};

/// A random feasible candidate (seeded per trial).
class RandomPolicy : public PlannerPolicy {
 public:
  using PlannerPolicy::PlannerPolicy;

 protected:
  std::optional<std::size_t> choose(const planner::Plan& plan,
                                    const TrialContext& ctx) const override {
    std::vector<std::size_t> feasible;
    for (std::size_t i = 0; i < plan.candidates.size(); ++i)
      if (plan.candidates[i].feasible) feasible.push_back(i);
    if (feasible.empty()) return std::nullopt;
    Rng rng(derive_seed(ctx.seed, 0x72616e64ULL));  // "rand"
    return feasible[rng.below(feasible.size())];
  }
};

/// Geometry only: support the segment that rests most on the target (largest footprint
/// overlap above it, shelf frame), else none; in safest mode the target with the least resting
/// on it.
class HeuristicPolicy : public PlannerPolicy {
 public:
  using PlannerPolicy::PlannerPolicy;

 protected:
  struct Extent {
    Vec3 lo{1e9, 1e9, 1e9}, hi{-1e9, -1e9, -1e9};
  };

  std::optional<std::size_t> choose(const planner::Plan& plan,
                                    const TrialContext& ctx) const override {
    if (ctx.camera)
      throw Error(
          "policy heuristic: needs the camera's pose, which the real-sensor trials do "
          "not give (use network, verify, nosupport, random or oracle)");
    const CameraConfig& camera = ctx.config.world.camera;
    const CameraPose pose = camera_pose(camera);
    const cv::Mat points = perception::depth_to_points(ctx.obs.depth, camera.intrinsics);
    std::map<int, Extent> ext;
    for (const auto& s : plan.segments) {
      Extent& e = ext[s.id];
      for (int v = 0; v < s.mask.rows; ++v)
        for (int u = 0; u < s.mask.cols; ++u) {
          if (!s.mask.at<std::uint8_t>(v, u)) continue;
          const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
          if (!std::isfinite(p[2])) continue;
          const Vec3 q = pose.to_shelf({p[0], p[1], p[2]});
          e.lo = {std::min(e.lo.x, q.x), std::min(e.lo.y, q.y), std::min(e.lo.z, q.z)};
          e.hi = {std::max(e.hi.x, q.x), std::max(e.hi.y, q.y), std::max(e.hi.z, q.z)};
        }
    }
    // Footprint overlap (m^2) of `s` above `e`: s's bottom at most 1 cm below e's top.
    auto above = [&](int s, int e) {
      const Extent &a = ext[s], &b = ext[e];
      if (a.lo.z < b.hi.z - 0.01 || a.hi.z <= b.hi.z) return 0.0;
      const double ox = std::min(a.hi.x, b.hi.x) - std::max(a.lo.x, b.lo.x);
      const double oy = std::min(a.hi.y, b.hi.y) - std::max(a.lo.y, b.lo.y);
      return ox > 0 && oy > 0 ? ox * oy : 0.0;
    };
    std::optional<std::size_t> best;
    double best_load = std::numeric_limits<double>::max();
    for (const auto& e : plan.segments) {
      if (plan.target && e.id != *plan.target) continue;
      double load = 0, most = 0;
      std::optional<int> support;
      for (const auto& s : plan.segments) {
        if (s.id == e.id) continue;
        const double a = above(s.id, e.id);
        load += a;
        if (a > most) most = a, support = s.id;
      }
      // The candidate (e, support) if feasible.
      for (std::size_t i = 0; i < plan.candidates.size(); ++i) {
        const auto& c = plan.candidates[i];
        if (c.pair.extract != e.id || c.pair.support != support || !c.feasible) continue;
        if (load < best_load) best_load = load, best = i;
      }
    }
    return best;
  }
};

/// With the true state: simulates every candidate over the visible objects and picks a
/// collapse-free one (else the one that collapses least).
class OraclePolicy : public Policy {
 public:
  Decision decide(const TrialContext& ctx) const override {
    Decision d;
    const GeneratorConfig& w = ctx.config.world;
    const std::vector<int> visible = visible_objects(
        ctx.obs, static_cast<int>(ctx.scene.objects.size()), w.min_visible_fraction);
    std::vector<int> extracts = visible;
    if (ctx.target) extracts = {*ctx.target};
    sim::World world(ctx.scene, w.physics);
    std::optional<sim::ExtractionResult> best;
    auto worse = [](const sim::ExtractionResult& a, const sim::ExtractionResult& b) {
      // a worse than b: out of the tools' reach, not removed, or more collapsed objects. An
      // unreachable candidate is never simulated (extraction.require_access), so the oracle
      // chooses among what the cup and the rod can reach.
      if (a.simulated != b.simulated) return !a.simulated;
      if (a.target_removed != b.target_removed) return !a.target_removed;
      return a.collapsed.size() > b.collapsed.size();
    };
    bool any_free = false;
    for (int e : extracts) {
      std::vector<std::optional<int>> supports = {std::nullopt};
      for (int s : visible)
        if (s != e) supports.push_back(s);
      for (const auto& s : supports) {
        sim::ExtractionResult r;
        try {
          r = world.extract(e, s, w.extraction);
        } catch (const sim::UnstableSimulation&) {
          continue;
        }
        const bool ok = r.success();
        if (!best || worse(*best, r)) best = r;
        if (ok) {
          any_free = true;
          break;
        }
      }
      if (any_free) break;
    }
    d.any_collapse_free = any_free;
    if (!best) {
      d.reason = "no candidate could be simulated";
      return d;
    }
    d.act = true;
    d.extract = best->target;
    d.support = best->support;
    d.simulated = best;
    return d;
  }
};

}  // namespace

std::unique_ptr<planner::CandidateScorer> zero_scorer() { return std::make_unique<ZeroScorer>(); }

std::unique_ptr<Policy> make_policy(const std::string& name, const std::string& model,
                                    const planner::PlannerConfig& pc, model::Precision precision) {
  // Every policy but "verify" plans without the physics verification (the front ends' settings
  // turn it on by default, planner::front_end_config): "network" is the network's ranking alone.
  planner::PlannerConfig plain = pc;
  plain.verify.candidates = 0;
  if (name == "network")
    return std::make_unique<NetworkPolicy>(
        planner::network_scorer(model, "cpu", 16, true, precision), plain);
  if (name == "verify") {
    // The network's best candidates simulated on the scene estimated from the observation.
    planner::PlannerConfig c = pc;
    if (!c.verify.enabled()) c.verify.candidates = 3;
    return std::make_unique<NetworkPolicy>(
        planner::network_scorer(model, "cpu", 16, true, precision), c);
  }
  if (name == "nosupport")
    return std::make_unique<NoSupportPolicy>(
        planner::network_scorer(model, "cpu", 16, true, precision), plain);
  if (name == "random") return std::make_unique<RandomPolicy>(zero_scorer(), plain);
  if (name == "heuristic") return std::make_unique<HeuristicPolicy>(zero_scorer(), plain);
  if (name == "oracle") return std::make_unique<OraclePolicy>();
  throw Error("--policy: unknown policy '" + name +
              "' (network, verify, random, nosupport, heuristic, oracle)");
}

void use_trial_world(planner::PlannerConfig& pc, const TrialConfig& config) {
  pc.verify.physics = config.world.physics;
  const int access = pc.verify.extraction.require_access;  // the planner's settings decide
  pc.verify.extraction = config.world.extraction;
  pc.verify.extraction.require_access = access;
  pc.verify.threads = 1;  // parallelism is across trials
  if (pc.verify.estimate.box_sizes.empty())
    for (const BoxType& b : config.world.objects.boxes)
      pc.verify.estimate.box_sizes.push_back(b.size);
}

std::optional<cv::Point> pixel_on_object(const cv::Mat& instance, int id) {
  const cv::Mat m = instance == instance_value(id);
  const cv::Moments mo = cv::moments(m, true);
  if (mo.m00 == 0) return std::nullopt;
  const double cu = mo.m10 / mo.m00, cv_ = mo.m01 / mo.m00;
  std::optional<cv::Point> best;
  double best_d = std::numeric_limits<double>::max();
  for (int v = 0; v < m.rows; ++v)
    for (int u = 0; u < m.cols; ++u)
      if (m.at<std::uint8_t>(v, u)) {
        const double d = (u - cu) * (u - cu) + (v - cv_) * (v - cv_);
        if (d < best_d) best_d = d, best = cv::Point(u, v);
      }
  return best;
}

void use_planner_tools(TrialConfig& config, const planner::PlannerConfig& planner) {
  config.world.extraction.tools.cup_diameter = planner.feasibility.suction_diameter;
  config.world.extraction.tools.rod_diameter = planner.feasibility.rod_diameter;
}

planner::PlannerConfig with_exclusions(planner::PlannerConfig config, const TrialContext& ctx) {
  // The pixel deepest inside the object's visible region: on its segment even when the
  // segmentation trims the object's edges.
  const auto inside = [&](int id) -> std::optional<cv::Point> {
    const cv::Mat m = ctx.obs.instance == instance_value(id);
    if (cv::countNonZero(m) == 0) return std::nullopt;
    cv::Mat dist;
    cv::distanceTransform(m, dist, cv::DIST_L2, 3);
    cv::Point at;
    cv::minMaxLoc(dist, nullptr, nullptr, nullptr, &at);
    return at;
  };
  for (const auto& [e, s] : ctx.excluded) {
    const std::optional<cv::Point> pe = inside(e);
    const std::optional<cv::Point> ps = s ? inside(*s) : std::nullopt;
    if (pe && (!s || ps)) config.excluded.push_back({*pe, ps});
  }
  return config;
}

void act_on_segments(Decision& d, const planner::CandidatePair& pair, const Observation& obs) {
  // Segments are mapped to scene objects only to execute the action.
  const auto e = object_of_segment(d.plan->segment(pair.extract).mask, obs.instance);
  if (!e) {
    d.reason = "the chosen target segment is not one object";
    return;
  }
  d.extract = *e;
  if (pair.support) {
    const auto s = object_of_segment(d.plan->segment(*pair.support).mask, obs.instance);
    if (!s || *s == *e) {
      d.reason = "the chosen support segment is not one other object";
      return;
    }
    d.support = s;
  }
  d.act = true;
}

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

std::vector<int> visible_objects(const Observation& obs, int num_objects, double min_fraction) {
  const std::vector<int> px = visible_pixels(obs.instance, num_objects);
  std::vector<int> out;
  for (int i = 0; i < num_objects; ++i)
    if (px[i] >= min_fraction * obs.instance.total()) out.push_back(i);
  return out;
}

TrialOutcome run_trial(const TrialConfig& cfg, const Policy& policy, std::uint64_t seed) {
  TrialOutcome t;
  t.seed = seed;
  const GeneratorConfig& w = cfg.world;
  t.before =
      sim::make_pile(w.objects, w.shelf, w.material, w.pile, w.physics, w.settle, seed).scene;
  if (cfg.sensor) {
    // The file the sensor writes, read as plan reads it (--depth-range, the intrinsics).
    Rng rng(derive_seed(seed, 0x73656e736f72ULL));  // "sensor"
    const SensedImage image = sense(t.before, *cfg.sensor, rng);
    t.camera = image.camera;
    t.range = image.range;
    t.sensed = image.grey;
    t.artefacts = image.artefacts;
    t.observation.intrinsics = image.camera.intrinsics;
    t.observation.instance = image.instance;
    t.observation.depth = perception::decode_depth(image.encoded, image.range,
                                                   image.camera.intrinsics, "sensor image");
  } else {
    t.camera = w.camera;
    t.observation = render(t.before, w.camera);
    if (cfg.noise.enabled()) {
      Rng rng(derive_seed(seed, 0x6e6f697365ULL));  // "noise"
      t.observation.depth = apply_noise(t.observation.depth, cfg.noise, rng);
    }
  }
  if (cfg.mode == planner::Mode::kTarget) {
    const std::vector<int> visible = visible_objects(
        t.observation, static_cast<int>(t.before.objects.size()), w.min_visible_fraction);
    if (visible.empty()) throw Error("trial: no visible object in pile " + std::to_string(seed));
    Rng rng(derive_seed(seed, 0x746172676574ULL));  // "target"
    t.target = visible[rng.below(visible.size())];
  }
  TrialContext ctx{t.before, t.observation, cfg, t.target, seed};
  CameraConfig intrinsics_only;  // what a user of the sensor knows
  if (cfg.sensor) {
    intrinsics_only.intrinsics = t.camera.intrinsics;
    ctx.camera = &intrinsics_only;
    ctx.range = t.range;
  }
  const auto t0 = std::chrono::steady_clock::now();
  t.decision = policy.decide(ctx);
  t.decision_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  t.after = t.before;
  if (!t.decision.act) return t;
  if (t.decision.simulated) {
    t.result = t.decision.simulated;
  } else {
    sim::World world(t.before, w.physics);
    try {
      t.result = world.extract(t.decision.extract, t.decision.support, w.extraction);
    } catch (const sim::UnstableSimulation& e) {
      t.decision.reason = std::string("simulation became unstable: ") + e.what();
      return t;
    }
  }
  for (std::size_t i = 0; i < t.after.objects.size(); ++i)
    t.after.objects[i].pose = t.result->final_poses[i];
  t.success = t.result->success();
  return t;
}

void write_trial_pictures(const std::filesystem::path& dir, const std::string& prefix,
                          const TrialOutcome& t, const CameraConfig& camera) {
  write_png_atomic(dir / (prefix + "observation.png"), depth_to_grey(t.observation.depth));
  write_png_atomic(dir / (prefix + "before.png"), instance_preview(t.observation.instance));
  Scene after = t.after;
  if (t.result && t.result->target_removed)
    after.objects[t.result->target].pose.position = {0, -10, 0};  // carried away
  write_png_atomic(dir / (prefix + "after.png"), instance_preview(render(after, camera).instance));
}

std::pair<double, double> wilson_interval(int k, int n, double z) {
  if (n <= 0) return {0, 1};
  const double p = double(k) / n, z2 = z * z;
  const double centre = (p + z2 / (2 * n)) / (1 + z2 / n);
  const double half = z * std::sqrt(p * (1 - p) / n + z2 / (4.0 * n * n)) / (1 + z2 / n);
  return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

}  // namespace shelfpick::trial
