// Retrieve and empty modes (issue 20): virtual removal, the beam search over predicted states,
// the oracle's simulated sequences, whole episodes, and the CLI. Issue 32 on the same known
// situation: the scene estimated from its depth image, physics verification of a plan, and the
// look-ahead by simulation.
//
// The known situation: a long box T lies on the floor and two boxes A and B stand side by side
// on it. Pulling T out drops whatever rests on it that the rod does not hold, and the rod holds
// one box: no single action takes T out without a collapse (the physics decides this for the
// oracle). Taking A out first (nothing rests on A) and then T while holding B is safe.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <opencv2/imgproc.hpp>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "common/rng.hpp"
#include "perception/box_estimate.hpp"
#include "planner/sequence.hpp"
#include "scene/box_geometry.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "test_util.hpp"
#include "trial/sequence.hpp"
#include "trial/zero_scorer.hpp"

namespace shelfpick {
namespace {

namespace fs = std::filesystem;
using test::cli;
using test::expect_error;

constexpr int kT = 0, kA = 1, kB = 2;

Scene two_on_one() {
  Scene s;
  s.objects.push_back({"t", {0.20, 0.10, 0.04}, {{0.0, 0.20, 0.02}, Quat{}}});
  // Of different depths and heights, so that the segmenter does not join their fronts.
  s.objects.push_back({"a", {0.06, 0.08, 0.05}, {{-0.055, 0.20, 0.065}, Quat{}}});
  s.objects.push_back({"b", {0.05, 0.06, 0.07}, {{0.055, 0.21, 0.075}, Quat{}}});
  return s;
}

/// A stand-in for the network with the rule of the situation above: everything whose mask
/// rests on E's (it rises above E's highest row and its lowest row is within E's rows, the
/// columns overlapping) falls, unless it is S.
class RestingOnScorer : public planner::CandidateScorer {
 public:
  std::vector<cv::Mat> score(const cv::Mat& depth, const std::vector<cv::Mat>& masks,
                             const std::vector<std::pair<int, int>>& pairs,
                             planner::Timing&) override {
    std::vector<cv::Mat> out;
    for (const auto& [e, s] : pairs) {
      cv::Mat pc = cv::Mat::zeros(depth.size(), CV_32FC1);
      const cv::Rect be = cv::boundingRect(masks[e]);
      for (int x = 0; x < static_cast<int>(masks.size()); ++x) {
        if (x == e || x == s) continue;
        const cv::Rect bx = cv::boundingRect(masks[x]);
        const int bottom = bx.y + bx.height - 1;
        const bool overlap = std::min(bx.x + bx.width, be.x + be.width) > std::max(bx.x, be.x);
        const bool rests = bx.y < be.y && bottom >= be.y - 4 && bottom < be.y + be.height;
        if (overlap && rests) pc.setTo(1.0f, masks[x]);
      }
      out.push_back(pc);
    }
    return out;
  }
  std::string name() const override { return "resting-on"; }
};

/// The segment of the planner's plan that covers object `id` of the render.
int segment_of(const planner::Plan& plan, const Observation& obs, int id) {
  for (const auto& s : plan.segments)
    if (trial::object_of_segment(s.mask, obs.instance) == std::optional<int>(id)) return s.id;
  ADD_FAILURE() << "no segment for object " << id;
  return -1;
}

TEST(Sequence, RemovingASegmentShowsTheEmptyShelfBehindIt) {
  // Where nothing else is behind A, its pixels become what the camera sees of the scene
  // without A; where T's top is behind it, the empty shelf (what is behind a box is unknown
  // until the camera looks again); every other pixel stays.
  const Scene s = two_on_one();
  const CameraConfig cam;
  const Observation o = render(s, cam);
  Scene without = s;
  without.objects.erase(without.objects.begin() + kA);
  const Observation w = render(without, cam);
  const cv::Mat shelf = render(Scene{}, cam).depth;
  const cv::Mat mask = o.instance == instance_value(kA);
  const cv::Mat out = planner::remove_segment(o.depth, mask, shelf);
  ASSERT_GT(cv::countNonZero(mask), 200);
  const cv::Mat open = mask & (w.instance == kInstanceShelf);  // only the shelf behind A
  ASSERT_GT(cv::countNonZero(open), 100);
  cv::Mat diff;
  cv::absdiff(out, w.depth, diff);
  EXPECT_EQ(cv::countNonZero((diff > 0) & open), 0);
  cv::absdiff(out, shelf, diff);
  EXPECT_EQ(cv::countNonZero((diff > 0) & mask), 0);
  cv::absdiff(out, o.depth, diff);
  EXPECT_EQ(cv::countNonZero((diff > 0) & ~mask), 0);
}

TEST(Sequence, BeamSearchTakesATopBoxOutBeforeTheTarget) {
  const Observation o = render(two_on_one(), CameraConfig{});
  planner::PlannerConfig pc;
  const planner::Planner planner(std::make_unique<RestingOnScorer>(), pc);
  planner::PlanInput in;
  in.depth = o.depth;
  in.target_pixel = trial::pixel_on_object(o.instance, kT);
  ASSERT_TRUE(in.target_pixel);
  planner::SequenceConfig sc;
  const planner::SequencePlan sp = planner::plan_retrieve(planner, in, pc, sc);
  ASSERT_TRUE(sp.found()) << sp.no_action_reason;
  const int t = segment_of(sp.first, o, kT), a = segment_of(sp.first, o, kA),
            b = segment_of(sp.first, o, kB);
  EXPECT_EQ(sp.target, std::optional<int>(t));
  ASSERT_EQ(sp.steps.size(), 2u);  // one of the top boxes, then T holding the other
  const int first = sp.steps[0].pair.extract;
  EXPECT_TRUE(first == a || first == b);
  EXPECT_EQ(sp.steps[1].pair.extract, t);
  EXPECT_EQ(sp.steps[1].pair.support, std::optional<int>(first == a ? b : a));
  EXPECT_DOUBLE_EQ(sp.total_risk, 0.0);
  EXPECT_GE(sp.states_planned, 2);
  // The first plan's chosen action is the sequence's first.
  ASSERT_TRUE(sp.first.chosen_candidate());
  EXPECT_EQ(sp.first.chosen_candidate()->pair, sp.steps[0].pair);

  // One action only: T at once, holding one top box; the other one's pixels are its r_c.
  sc.max_steps = 1;
  const planner::SequencePlan one = planner::plan_retrieve(planner, in, pc, sc);
  ASSERT_TRUE(one.found());
  ASSERT_EQ(one.steps.size(), 1u);
  EXPECT_EQ(one.steps[0].pair.extract, t);
  const double top_area = double(cv::countNonZero(o.instance == instance_value(kB))) /
                          static_cast<double>(o.instance.total());
  EXPECT_GT(one.total_risk, 0.5 * top_area);
  // ... and over a budget below it, no sequence, said why.
  sc.risk_budget = 0.25 * top_area;
  const planner::SequencePlan none = planner::plan_retrieve(planner, in, pc, sc);
  EXPECT_FALSE(none.found());
  EXPECT_NE(none.no_action_reason.find("risk budget"), std::string::npos);
  EXPECT_FALSE(none.first.chosen);

  // Bad requests: no target, a pixel on no object, bad settings.
  in.target_pixel.reset();
  EXPECT_THROW(planner::plan_retrieve(planner, in, pc, planner::SequenceConfig{}), Error);
  in.target_pixel = cv::Point(2, 2);
  EXPECT_THROW(planner::plan_retrieve(planner, in, pc, planner::SequenceConfig{}), Error);
  in.target_pixel = trial::pixel_on_object(o.instance, kT);
  planner::SequenceConfig bad;
  bad.max_steps = 0;
  EXPECT_THROW(planner::plan_retrieve(planner, in, pc, bad), Error);
}

/// The pixel deepest inside a segment (its distance transform's maximum).
cv::Point inside(const cv::Mat& mask) {
  cv::Mat dist;
  cv::distanceTransform(mask, dist, cv::DIST_L2, 3);
  cv::Point at;
  cv::minMaxLoc(dist, nullptr, nullptr, nullptr, &at);
  return at;
}

TEST(Sequence, AnExcludedActionIsNotPlannedAgain) {
  // An action the robot tried and felt blocked, given by a pixel on each of its objects, is
  // infeasible in the next plan, and in the predicted states of a sequence search.
  const Observation o = render(two_on_one(), CameraConfig{});
  planner::PlannerConfig pc;
  const planner::Planner planner(std::make_unique<RestingOnScorer>(), pc);
  planner::PlanInput in;
  in.depth = o.depth;
  const planner::Plan p0 = planner.plan(in);
  ASSERT_TRUE(p0.chosen_candidate());
  const planner::CandidatePair chosen = p0.chosen_candidate()->pair;
  planner::PlannerConfig ex = pc;
  planner::ExcludedAction x;
  x.extract = inside(p0.segment(chosen.extract).mask);
  if (chosen.support) x.support = inside(p0.segment(*chosen.support).mask);
  ex.excluded = {x};
  const planner::Plan p1 = planner.plan(in, ex);
  ASSERT_EQ(p1.candidates.size(), p0.candidates.size());
  ASSERT_TRUE(p1.chosen_candidate());
  EXPECT_FALSE(p1.chosen_candidate()->pair == chosen);
  int excluded = 0;
  for (const auto& c : p1.candidates) {
    if (c.pair == chosen) {
      EXPECT_FALSE(c.feasible);
      EXPECT_NE(c.infeasible_reason.find("excluded"), std::string::npos) << c.infeasible_reason;
      ++excluded;
    } else {
      // Every other candidate as before.
      for (const auto& b : p0.candidates)
        if (b.pair == c.pair) {
          EXPECT_EQ(b.feasible, c.feasible);
        }
    }
  }
  EXPECT_EQ(excluded, 1);
  // A pixel on no object excludes nothing.
  ex.excluded = {{cv::Point(2, 2), std::nullopt}};
  const planner::Plan p2 = planner.plan(in, ex);
  ASSERT_TRUE(p2.chosen_candidate());
  EXPECT_EQ(p2.chosen_candidate()->pair, chosen);

  // Retrieve T with "T holding B" excluded: the only safe 2-step sequence left by the rule is
  // B out first, then T holding A.
  in.target_pixel = trial::pixel_on_object(o.instance, kT);
  const int t = segment_of(p0, o, kT), a = segment_of(p0, o, kA), b = segment_of(p0, o, kB);
  ex.excluded = {{inside(p0.segment(t).mask), inside(p0.segment(b).mask)}};
  const planner::SequencePlan sp = planner::plan_retrieve(planner, in, ex, {});
  ASSERT_TRUE(sp.found()) << sp.no_action_reason;
  ASSERT_EQ(sp.steps.size(), 2u);
  EXPECT_EQ(sp.steps[0].pair.extract, b);
  EXPECT_EQ(sp.steps[1].pair, (planner::CandidatePair{t, a}));
}

TEST(Sequence, EmptyModeLookAheadPlansTheNextRemovals) {
  // The same rule: T is the one box whose removal drops another (unless held, and only one is
  // held); the safest sequence of 3 removals takes A or B out first, has no risk, and takes out
  // every box.
  const Observation o = render(two_on_one(), CameraConfig{});
  planner::PlannerConfig pc;
  const planner::Planner planner(std::make_unique<RestingOnScorer>(), pc);
  planner::PlanInput in;
  in.depth = o.depth;
  const planner::SequencePlan sp = planner::plan_empty(planner, in, pc, {});
  ASSERT_TRUE(sp.found()) << sp.no_action_reason;
  ASSERT_EQ(sp.steps.size(), 3u);
  const int t = segment_of(sp.first, o, kT), a = segment_of(sp.first, o, kA),
            b = segment_of(sp.first, o, kB);
  EXPECT_NE(sp.steps[0].pair.extract, t);
  std::vector<int> out;
  for (const auto& step : sp.steps) out.push_back(step.pair.extract);
  std::sort(out.begin(), out.end());
  std::vector<int> all = {t, a, b};
  std::sort(all.begin(), all.end());
  EXPECT_EQ(out, all);
  EXPECT_DOUBLE_EQ(sp.total_risk, 0.0);
  EXPECT_EQ(sp.first.chosen_candidate()->pair, sp.steps[0].pair);
}

trial::TrialConfig various_world() {
  trial::TrialConfig tc;
  tc.world.objects =
      load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json");
  return tc;
}

TEST(Trial, OracleRetrievesByASequenceWhenNoSingleActionIsSafe) {
  const trial::TrialConfig tc = various_world();
  const Scene s = two_on_one();
  const Observation obs = render(s, tc.world.camera);
  planner::SequenceConfig one;
  one.max_steps = 1;
  const auto single = trial::make_sequence_policy("oracle", trial::Task::kRetrieve, "", {}, one,
                                                  model::Precision::fp32);
  const trial::Decision d1 = single->decide({s, obs, tc, std::optional<int>(kT), 1});
  ASSERT_TRUE(d1.any_collapse_free);
  EXPECT_FALSE(*d1.any_collapse_free);  // physics: a box on T falls whichever is held
  planner::SequenceConfig two;
  two.max_steps = 2;
  const auto seq = trial::make_sequence_policy("oracle", trial::Task::kRetrieve, "", {}, two,
                                               model::Precision::fp32);
  const trial::Decision d2 = seq->decide({s, obs, tc, std::optional<int>(kT), 1});
  ASSERT_TRUE(d2.act) << d2.reason;
  EXPECT_TRUE(*d2.any_collapse_free);
  EXPECT_EQ(d2.planned_steps, 2);
  EXPECT_TRUE(d2.extract == kA || d2.extract == kB);
  // Empty mode (no target): a collapse-free order of all three exists (a top box, then T
  // holding the other, or both top boxes first); it never begins with T.
  const auto empty = trial::make_sequence_policy("oracle", trial::Task::kEmpty, "", {}, {},
                                                 model::Precision::fp32);
  const trial::Decision d3 = empty->decide({s, obs, tc, std::nullopt, 1});
  ASSERT_TRUE(d3.act) << d3.reason;
  EXPECT_TRUE(*d3.any_collapse_free);
  EXPECT_EQ(d3.planned_steps, 3);
  EXPECT_NE(d3.extract, kT);
}

TEST(Trial, RetrieveAndEmptyEpisodesKeepTheirBooks) {
  trial::SequenceTrialConfig sc;
  sc.trial = various_world();
  sc.trial.world.pile.num_objects = 4;
  const auto heuristic = trial::make_sequence_policy(
      "heuristic", trial::Task::kEmpty, "", {}, planner::SequenceConfig{}, model::Precision::fp32);
  for (const trial::Task task : {trial::Task::kRetrieve, trial::Task::kEmpty}) {
    sc.task = task;
    sc.max_actions = task == trial::Task::kRetrieve ? 3 : 2;
    for (std::uint64_t seed = 41; seed < 44; ++seed) {
      const trial::SequenceOutcome t = trial::run_sequence_trial(sc, *heuristic, seed);
      const int limit = task == trial::Task::kRetrieve ? 3 : 4 + 2;
      EXPECT_LE(static_cast<int>(t.steps.size()), limit);
      EXPECT_LE(t.removed_before_collapse, t.removed);
      EXPECT_LE(t.removed, 4);
      EXPECT_FALSE(t.end.empty());
      int collapses = 0;
      for (const auto& s : t.steps)
        if (s.result && !s.result->collapsed.empty()) ++collapses;
      EXPECT_EQ(collapses, t.collapses);
      if (task == trial::Task::kRetrieve) {
        ASSERT_TRUE(t.target);
        if (t.success) {
          EXPECT_EQ(t.collapses, 0);
          EXPECT_EQ(t.steps.back().extract_original, t.target);
        }
      } else if (t.success) {
        EXPECT_EQ(t.removed, 4);
        EXPECT_EQ(t.collapses, 0);
      }
      if (t.collapses == 0) {
        EXPECT_EQ(t.removed_before_collapse, t.removed);
      }
    }
  }
  // The same pile and target as target mode's trial of the same seed.
  sc.task = trial::Task::kRetrieve;
  sc.trial.mode = planner::Mode::kTarget;
  const trial::TrialOutcome single = trial::run_trial(sc.trial, *heuristic, 42);
  EXPECT_EQ(trial::run_sequence_trial(sc, *heuristic, 42).target, single.target);
}

/// Pulls, first, a box whose held support stands in its pull path (the geometry of the boxes
/// says so; the simulator then refuses the pull); once anything is excluded, stops.
class BlockedFirstPolicy : public trial::Policy {
 public:
  mutable std::vector<std::vector<std::pair<int, std::optional<int>>>> seen;
  trial::Decision decide(const trial::TrialContext& ctx) const override {
    seen.push_back(ctx.excluded);
    trial::Decision d;
    d.reason = "stop";
    if (!ctx.excluded.empty()) return d;
    const auto& objects = ctx.scene.objects;
    for (std::size_t e = 0; e < objects.size(); ++e)
      for (std::size_t s = 0; s < objects.size(); ++s) {
        if (s == e || swept_penetration(oriented_box(objects[e]), oriented_box(objects[s]),
                                        {0, -1, 0}, 0.5) < 0.002)
          continue;
        sim::World w(ctx.scene, ctx.config.world.physics);
        const sim::ExtractionResult r =
            w.extract(static_cast<int>(e), static_cast<int>(s), ctx.config.world.extraction);
        if (r.blocked != sim::Blocked::by_support) continue;
        d.act = true;
        d.extract = static_cast<int>(e);
        d.support = static_cast<int>(s);
        d.simulated = r;
        return d;
      }
    d.reason = "no blocked pair";
    return d;
  }
};

TEST(Trial, ABlockedPullIsPlannedAgainWithoutIt) {
  // A held support in the target's pull path blocks the pull and moves nothing (geometry
  // decides it before any simulation). The episode goes on: the next decision sees that
  // (extract, support) excluded, in the ids of the same, unchanged scene. With
  // replan_after_block off it ends there, as it did before.
  trial::SequenceTrialConfig sc;
  sc.trial = various_world();
  sc.trial.world.pile.num_objects = 5;
  sc.task = trial::Task::kEmpty;
  const BlockedFirstPolicy policy;
  bool found = false;
  for (std::uint64_t seed = 1; seed < 60 && !found; ++seed) {
    policy.seen.clear();
    const trial::SequenceOutcome t = trial::run_sequence_trial(sc, policy, seed);
    if (t.steps.empty() || !t.steps[0].result) continue;
    found = true;
    const trial::StepRecord& first = t.steps[0];
    EXPECT_EQ(first.result->blocked, sim::Blocked::by_support);
    EXPECT_EQ(t.blocked, 1);
    EXPECT_EQ(t.removed, 0);
    EXPECT_EQ(t.collapses, 0);
    ASSERT_EQ(t.steps.size(), 2u);
    ASSERT_EQ(policy.seen.size(), 2u);
    EXPECT_TRUE(policy.seen[0].empty());
    ASSERT_EQ(policy.seen[1].size(), 1u);
    EXPECT_EQ(policy.seen[1][0].first, first.decision.extract);
    EXPECT_EQ(policy.seen[1][0].second, first.decision.support);
    EXPECT_EQ(t.end, "no action: stop");
    for (std::size_t i = 0; i < t.initial.objects.size(); ++i)  // nothing moved
      EXPECT_LT(
          (t.steps[1].before.objects[i].pose.position - t.initial.objects[i].pose.position).norm(),
          1e-9);

    sc.replan_after_block = false;
    policy.seen.clear();
    const trial::SequenceOutcome stop = trial::run_sequence_trial(sc, policy, seed);
    EXPECT_EQ(stop.steps.size(), 1u);
    EXPECT_EQ(stop.end, "blocked: support in the pull path");
    sc.replan_after_block = true;
  }
  EXPECT_TRUE(found) << "no pile of seeds 1..59 has a support in a pull path";
}

TEST(TrialCli, RetrieveAndEmptyModes) {
  const fs::path dir = test::work_dir("trial_sequences");
  const std::string objects = std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json";
  const fs::path json = dir / "retrieve.json";
  const test::CliResult r = cli(
      "trial --objects " + objects + " --count 4 --mode retrieve --trials 2 --seed 9 " + "--json " +
      json.string() + " --report " + (dir / "report").string() + " --examples 1 --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  const Json j = read_json_file(json);
  EXPECT_EQ(j["mode"], "retrieve");
  EXPECT_EQ(j["trials"], 2);
  EXPECT_LE(j["success_rate"].get<double>(), 1.0);
  EXPECT_GT(j["mean_decision_ms_per_step"].get<double>(), 0.0);
  EXPECT_TRUE(fs::exists(dir / "report" / "trial0_strip.png"));
  const fs::path empty = dir / "empty.json";
  const test::CliResult re = cli("trial --objects " + objects +
                                 " --count 3 --mode empty --policy greedy --trials 2 --seed 9 " +
                                 "--json " + empty.string() + " --quiet");
  ASSERT_EQ(re.code, 0) << re.out;
  const Json e = read_json_file(empty);
  EXPECT_LE(e["removed_before_first_collapse"].get<double>(), 3.0);
  EXPECT_LE(e["removed_before_first_collapse"].get<double>(), e["removed_per_pile"].get<double>());
  expect_error(cli("trial --objects " + objects + " --mode retrieve --max-steps 0 --trials 1"),
               "max_steps");
  expect_error(cli("trial --objects " + objects + " --mode empty --max-actions 0 --trials 1"),
               "--max-actions");
  expect_error(cli("trial --objects " + objects + " --mode retrieve --policy lookahead --trials 1"),
               "lookahead");
  const fs::path stop = dir / "stop.json";
  ASSERT_EQ(cli("trial --objects " + objects +
                " --count 3 --mode empty --policy random --trials 2 --seed 9 --stop-on-block " +
                "--json " + stop.string() + " --quiet")
                .code,
            0);
  EXPECT_EQ(read_json_file(stop)["replan_after_block"], false);
}

/// The judge on the true scene: candidate `c` of `plan` (its segments mapped to the objects
/// of the render `obs`) is collapse-free and the target comes out.
void expect_judge_frees(const planner::Plan& plan, const planner::Candidate& c,
                        const Observation& obs, const Scene& truth) {
  const auto e = trial::object_of_segment(plan.segment(c.pair.extract).mask, obs.instance);
  ASSERT_TRUE(e);
  std::optional<int> s;
  if (c.pair.support) {
    s = trial::object_of_segment(plan.segment(*c.pair.support).mask, obs.instance);
    ASSERT_TRUE(s);
  }
  sim::World world(truth, PhysicsSettings{});
  EXPECT_TRUE(world.extract(*e, s, sim::ExtractionConfig{}).success());
}

/// The planner's settings for issue 32's tests: the catalogue (the three boxes' sizes) known.
planner::PlannerConfig known_sizes_config() {
  planner::PlannerConfig pc;
  for (const auto& o : two_on_one().objects) pc.verify.estimate.box_sizes.push_back(o.size);
  return pc;
}

TEST(Estimate, ARenderedPileIsEstimatedWithinTheStatedErrors) {
  // The three boxes seen by the simulator's camera with the default depth noise, segmented by
  // the planner: each estimated box within 10 mm of its true centre and 5 degrees of its yaw
  // (issue 32's targets), its size the catalogue's, and the estimate at rest in the simulator
  // (it settles by less than 5 mm: the scene the camera saw was at rest).
  const Scene truth = two_on_one();
  const Observation o = render(truth, CameraConfig{});
  Rng rng(7);
  planner::PlanInput in;
  in.depth = apply_noise(o.depth, parse_noise("default", "noise"), rng);
  const planner::PlannerConfig pc = known_sizes_config();
  const planner::Planner planner(trial::zero_scorer(), pc);
  const planner::Plan plan = planner.plan(in);
  ASSERT_EQ(plan.segments.size(), 3u);
  const perception::SceneEstimate est = perception::estimate_scene(
      plan.segments, in.depth, plan.frame.camera, Shelf{}, pc.verify.estimate);
  const auto errors = perception::estimate_errors(est, truth, plan.segments, o.instance);
  ASSERT_EQ(errors.size(), 3u);
  for (const auto& e : errors) {
    EXPECT_LE(e.centre_mm, 10) << "object " << e.object;
    EXPECT_LE(e.yaw_deg, 5) << "object " << e.object;
    EXPECT_LE(e.extent_mm, 1) << "object " << e.object;
  }
  const planner::SettledHypothesis h = planner::settle_hypothesis(est, pc.verify, 0);
  EXPECT_TRUE(h.usable);
  EXPECT_LT(h.moved_m, 0.005);
  // Its render covers what the camera saw.
  cv::Mat objects = cv::Mat::zeros(in.depth.size(), CV_8UC1);
  for (const auto& s : plan.segments) objects.setTo(255, s.mask);
  EXPECT_GT(perception::depth_iou(in.depth, objects, render(est.scene, CameraConfig{})), 0.8);
}

TEST(Verify, APlanRejectsWhatTheSimulationShowsCollapsingThoughRcIsZero) {
  // Every r_c is 0 (the zero scorer), so r_c alone cannot tell T out from A out. Mechanics:
  // pulling T drops the top box the rod does not hold; nothing rests on A or B. Verified on
  // the estimated scene, every T candidate collapses in every hypothesis and one of the top
  // boxes is chosen.
  const Observation o = render(two_on_one(), CameraConfig{});
  planner::PlannerConfig pc = known_sizes_config();
  pc.verify.candidates = 20;  // all of them
  const planner::Planner planner(trial::zero_scorer(), pc);
  planner::PlanInput in;
  in.depth = o.depth;
  const planner::Plan plan = planner.plan(in);
  ASSERT_TRUE(plan.verification);
  ASSERT_GE(plan.verification->hypotheses, 1);
  const int t = segment_of(plan, o, kT);
  int t_checked = 0;
  for (const auto& c : plan.candidates) {
    if (!c.sim_risk || c.pair.extract != t) continue;
    ++t_checked;
    EXPECT_EQ(c.risk, 0.0);
    EXPECT_EQ(*c.sim_risk, 1.0) << "T with support " << c.pair.support.value_or(-1);
  }
  EXPECT_GE(t_checked, 1);
  const planner::Candidate* chosen = plan.chosen_candidate();
  ASSERT_TRUE(chosen);
  EXPECT_NE(chosen->pair.extract, t);
  EXPECT_EQ(chosen->sim_risk, std::optional<double>(0.0));
  // The judge agrees: the chosen action is collapse-free in the true scene.
  expect_judge_frees(plan, *chosen, o, two_on_one());
}

TEST(Estimate, AnEstimatedPileAtRestStaysWithinTheStatedMotionWhenReleased) {
  // Issue 39: fresh piles seen with the default depth noise, boxes estimated from the true
  // instance mask with the object set known, then brought to rest by the held settling. A scene
  // at rest has nothing to move it: released for 0.5 s, every box moves less than 2 mm (the
  // stated motion: median <= 2 mm, p95 <= 10 mm on visible boxes; asserted for every box).
  const ObjectSet set =
      load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json");
  planner::PlannerConfig pc;
  for (const BoxType& b : set.boxes) pc.verify.estimate.box_sizes.push_back(b.size);
  const planner::Planner planner(trial::zero_scorer(), pc);
  PileConfig pile;
  pile.num_objects = 5;
  planner::VerifyConfig released = pc.verify;
  released.settle = "free";
  int checked = 0, not_at_rest = 0;
  for (std::uint64_t seed : {39001u, 39002u, 39003u}) {
    const Scene truth = sim::make_pile(set, Shelf{}, Material{}, pile, PhysicsSettings{},
                                       sim::PileSettleConfig{}, seed)
                            .scene;
    const Observation o = render(truth, CameraConfig{});
    Rng rng(seed);
    planner::PlanInput in;
    in.depth = apply_noise(o.depth, parse_noise("default", "noise"), rng);
    in.instance = o.instance.clone();
    in.instance.setTo(0, o.instance == kInstanceShelf);
    const planner::Plan plan = planner.plan(in);
    const perception::SceneEstimate est = perception::estimate_scene(
        plan.segments, in.depth, plan.frame.camera, Shelf{}, pc.verify.estimate);
    ASSERT_GE(est.scene.objects.size(), 3u) << "seed " << seed;
    const planner::SettledHypothesis rest = planner::settle_hypothesis(est, pc.verify, 0);
    // (4-10 of 10 piles come to rest in the time allowed, docs/benchmarks.md; these three do
    // on this project's machine, and at least two must)
    if (!(rest.usable && rest.at_rest)) {
      ++not_at_rest;
      continue;
    }
    perception::SceneEstimate at_rest = est;
    at_rest.scene = rest.scene;
    const planner::SettledHypothesis again = planner::settle_hypothesis(at_rest, released, 0);
    ASSERT_EQ(again.moved.size(), est.scene.objects.size());
    for (std::size_t i = 0; i < again.moved.size(); ++i, ++checked)
      EXPECT_LT(again.moved[i], 0.002) << "seed " << seed << " box " << i;
  }
  EXPECT_LE(not_at_rest, 1);
  EXPECT_GE(checked, 7);
}

TEST(Verify, AVerifiedPlanRejectsATiedCandidateWhosePullIsBlocked) {
  // A tall box E stands behind a low box S, F stands apart. Every r_c is 0 (the zero scorer),
  // and the image rule for a support in the pull path is switched off, so E held by S is
  // feasible and tied with the safe candidates. Mechanics: pulling E toward the camera sweeps
  // it into S, which the rod holds: the pull is blocked. Simulated on the estimate, every
  // hypothesis says "blocked"; a safe candidate is chosen, and the judge agrees.
  Scene truth;
  truth.objects.push_back({"e", {0.08, 0.10, 0.12}, {{-0.06, 0.15, 0.06}, Quat{}}});
  truth.objects.push_back({"s", {0.07, 0.05, 0.035}, {{-0.06, 0.0745, 0.0175}, Quat{}}});
  truth.objects.push_back({"f", {0.07, 0.08, 0.05}, {{0.08, 0.16, 0.025}, Quat{}}});
  const Observation o = render(truth, CameraConfig{});
  planner::PlannerConfig pc;
  for (const auto& b : truth.objects) pc.verify.estimate.box_sizes.push_back(b.size);
  pc.feasibility.block_min_points = 10000000;  // the image rule (a) off
  pc.feasibility.block_min_wedge_points = 10000000;
  pc.verify.candidates = 1;
  pc.verify.max_candidates = 20;
  planner::PlanInput in;
  in.depth = o.depth;
  const planner::Planner unverified(trial::zero_scorer(), pc);
  const planner::Plan before = unverified.plan(in);
  const int e = segment_of(before, o, 0), s = segment_of(before, o, 1);
  const planner::CandidatePair blocked{e, s};
  bool tied = false;
  for (const auto& c : before.candidates)
    if (c.pair == blocked) tied = c.feasible && c.risk == 0.0;
  ASSERT_TRUE(tied) << "E held by S must be a feasible candidate at r_c 0";
  // The physics of the true scene: blocked.
  sim::World world(truth, PhysicsSettings{});
  EXPECT_STREQ(world.extract(0, 1, sim::ExtractionConfig{}).verdict(), "blocked");

  pc.verify.candidates = 1;  // the margin brings in every tied candidate
  const planner::Planner verifying(trial::zero_scorer(), pc);
  const planner::Plan plan = verifying.plan(in);
  ASSERT_TRUE(plan.verification);
  ASSERT_GE(plan.verification->hypotheses, 1);
  bool seen = false;
  for (const auto& c : plan.candidates) {
    if (!(c.pair == blocked) || !c.sim_risk) continue;
    seen = true;
    EXPECT_EQ(*c.sim_risk, 1.0);
    for (const auto& v : c.sim_verdicts) EXPECT_EQ(v, "blocked");
  }
  EXPECT_TRUE(seen) << "the tied blocked candidate was not simulated";
  const planner::Candidate* chosen = plan.chosen_candidate();
  ASSERT_TRUE(chosen);
  EXPECT_FALSE(chosen->pair == blocked);
  EXPECT_EQ(chosen->sim_risk, std::optional<double>(0.0));
  expect_judge_frees(plan, *chosen, o, truth);
}

TEST(Verify, ASupportOnlyTheEstimateReachesIsChosenWhenItIsTheOnlyFreeOne) {
  // A thin board B lies across the target E and a pillar P, its top above the camera (which
  // stands lower than the default, at 12 cm): the camera sees only B's 7 mm front edge, which
  // holds no 10 mm rod disk, so the image rules reject B as a support. Mechanics: pulling E
  // out takes away one of B's two supports, and B falls unless the rod holds it; holding P
  // does not hold B. So E held by B is the only free candidate. The simulator's tool model on
  // the estimated boxes (the object set known) finds B's top face open to the rod, and the
  // verification tells the tied candidates apart (every r_c is 0).
  Scene truth;
  truth.objects.push_back({"e", {0.08, 0.08, 0.13}, {{-0.06, 0.12, 0.065}, Quat{}}});
  truth.objects.push_back({"p", {0.06, 0.08, 0.13}, {{0.06, 0.12, 0.065}, Quat{}}});
  truth.objects.push_back({"b", {0.22, 0.06, 0.007}, {{0.0, 0.135, 0.1335}, Quat{}}});
  CameraConfig camera;
  camera.position.z = 0.12;
  const Observation o = render(truth, camera);
  planner::PlannerConfig pc;
  for (const auto& b : truth.objects) pc.verify.estimate.box_sizes.push_back(b.size);
  pc.verify.candidates = 3;
  planner::PlanInput in;
  in.depth = o.depth;
  in.camera = camera;
  in.target_pixel = trial::pixel_on_object(o.instance, 0);
  ASSERT_TRUE(in.target_pixel);
  // The judge on the true scene: only (E, B) is free.
  sim::World world(truth, PhysicsSettings{});
  EXPECT_TRUE(world.extract(0, 2, sim::ExtractionConfig{}).success());
  EXPECT_FALSE(world.extract(0, 1, sim::ExtractionConfig{}).success());
  EXPECT_FALSE(world.extract(0, std::nullopt, sim::ExtractionConfig{}).success());

  pc.feasibility.by_estimate = "image";
  const planner::Plan rules = planner::Planner(trial::zero_scorer(), pc).plan(in);
  const int e = segment_of(rules, o, 0), b = segment_of(rules, o, 2);
  for (const auto& c : rules.candidates) {
    if (c.pair == planner::CandidatePair{e, b}) {
      EXPECT_FALSE(c.feasible) << "the image rules reach B: the situation is not the one tested"
                               << (c.support ? " face " + c.support->face + " disk " +
                                                   std::to_string(c.support->clear_diameter)
                                             : std::string());
    }
  }
  ASSERT_FALSE(rules.chosen_candidate() &&
               rules.chosen_candidate()->pair == (planner::CandidatePair{e, b}));

  pc.feasibility.by_estimate = "or-pull";
  const planner::Plan plan = planner::Planner(trial::zero_scorer(), pc).plan(in);
  const planner::Candidate* chosen = plan.chosen_candidate();
  ASSERT_TRUE(chosen) << plan.no_action_reason;
  EXPECT_TRUE(chosen->pair == (planner::CandidatePair{e, b}))
      << "chose E " << chosen->pair.extract << " S " << chosen->pair.support.value_or(-1);
  EXPECT_EQ(chosen->sim_risk, std::optional<double>(0.0));
  ASSERT_TRUE(chosen->support);
  EXPECT_EQ(chosen->support->face, "top");
}

TEST(Sequence, SimulatedLookAheadPredictsTheKnownTwoStepSequence) {
  // Retrieve T with every r_c 0: virtual removal sees nothing wrong with taking T at once (one
  // step, the cheapest), while the simulation of the estimated scene shows the unheld top box
  // falling; it predicts the known safe sequence: one top box out, then T holding the other.
  const Observation o = render(two_on_one(), CameraConfig{});
  const planner::PlannerConfig pc = known_sizes_config();
  const planner::Planner planner(trial::zero_scorer(), pc);
  planner::PlanInput in;
  in.depth = o.depth;
  in.target_pixel = trial::pixel_on_object(o.instance, kT);
  planner::SequenceConfig sc;
  const planner::SequencePlan virt = planner::plan_retrieve(planner, in, pc, sc);
  ASSERT_TRUE(virt.found());
  EXPECT_EQ(virt.steps.size(), 1u);
  sc.predict = "simulate";
  const planner::SequencePlan sp = planner::plan_retrieve(planner, in, pc, sc);
  ASSERT_TRUE(sp.found()) << sp.no_action_reason;
  const int t = segment_of(sp.first, o, kT), a = segment_of(sp.first, o, kA),
            b = segment_of(sp.first, o, kB);
  ASSERT_EQ(sp.steps.size(), 2u);
  const int first = sp.steps[0].pair.extract;
  EXPECT_TRUE(first == a || first == b);
  EXPECT_EQ(sp.steps[1].pair.extract, t);
  EXPECT_EQ(sp.steps[1].pair.support, std::optional<int>(first == a ? b : a));
  for (const auto& step : sp.steps) EXPECT_EQ(step.sim_verdict, "collapse-free");
  EXPECT_GT(sp.simulated, 1);
  // The state the simulation predicts after the first step: the other top box still on T.
  Scene scene = two_on_one();
  std::vector<int> ids = {0, 1, 2};
  const sim::ExtractionResult r =
      planner::simulate_removal(scene, ids, kA, std::nullopt, planner::VerifyConfig{});
  EXPECT_TRUE(r.success());
  ASSERT_EQ(ids, (std::vector<int>{0, 2}));
  EXPECT_NEAR(scene.objects[1].pose.position.z, two_on_one().objects[kB].pose.position.z, 0.002);
}

TEST(PlanCli, RetrieveModePlansASequence) {
  const fs::path dir = test::work_dir("plan_retrieve");
  const Scene s = two_on_one();
  save_scene(s, dir / "scene.json");
  const Observation o = render(s, CameraConfig{});
  ASSERT_EQ(cli("render --scene " + (dir / "scene.json").string() + " --depth " +
                (dir / "depth.png").string())
                .code,
            0);
  const cv::Point p = *trial::pixel_on_object(o.instance, kT);
  const std::string pixel = std::to_string(p.x) + "," + std::to_string(p.y);
  const fs::path out = dir / "plan.json";
  const test::CliResult r =
      cli("plan --depth " + (dir / "depth.png").string() + " --mode retrieve --target-pixel " +
          pixel + " --out " + out.string());
  ASSERT_TRUE(r.code == 0 || r.code == 4) << r.out;  // an action, or no safe sequence (exit 4)
  const Json j = read_json_file(out);
  EXPECT_EQ(j["mode"], "retrieve");
  ASSERT_TRUE(j.contains("sequence"));
  const Json& q = j["sequence"];
  if (q["found"].get<bool>()) {
    EXPECT_EQ(q["steps"].back()["extract"], j["target"]);
    EXPECT_EQ(q["steps"][0]["extract"], j["action"]["extract"]);
  }
  EXPECT_EQ(std::system(("/usr/bin/python3 -m jsonschema -i " + out.string() + " " +
                         SHELFPICK_SOURCE_DIR + "/docs/plan.schema.json")
                            .c_str()),
            0);
  expect_error(cli("plan --depth " + (dir / "depth.png").string() + " --mode retrieve"),
               "--target");
  expect_error(cli("plan --depth " + (dir / "depth.png").string() + " --exclude 5"),
               "--exclude 5: expected U,V");
  expect_error(cli("plan --depth " + (dir / "depth.png").string() + " --exclude 10,10:9999,1"),
               "--exclude 10,10:9999,1: outside");
  expect_error(cli("plan --depth " + (dir / "depth.png").string() +
                   " --mode retrieve --target 0 --max-steps 0"),
               "max_steps");

  // plan --verify K: the verification in the JSON (valid), the estimated scene and its MJCF.
  const fs::path verified = dir / "verified.json", est = dir / "estimate.json";
  const test::CliResult v =
      cli("plan --depth " + (dir / "depth.png").string() + " --verify 2 --hypotheses 2 --out " +
          verified.string() + " --scene-out " + est.string());
  ASSERT_TRUE(v.code == 0 || v.code == 4) << v.out;
  const Json jv = read_json_file(verified);
  ASSERT_TRUE(jv.contains("verification"));
  ASSERT_TRUE(jv.contains("picture"));
  int seen_boxes = 0;
  for (const Json& b : jv["picture"]["boxes"]) seen_boxes += !b["hidden"].get<bool>();
  EXPECT_EQ(seen_boxes, 3);
  EXPECT_EQ(jv["verification"]["hypotheses"], 2);
  EXPECT_TRUE(jv["candidates"][0].contains("sim_risk"));
  EXPECT_EQ(load_scene(est).objects.size(), 3u);
  EXPECT_TRUE(fs::exists(dir / "estimate.xml"));
  EXPECT_EQ(std::system(("/usr/bin/python3 -m jsonschema -i " + verified.string() + " " +
                         SHELFPICK_SOURCE_DIR + "/docs/plan.schema.json")
                            .c_str()),
            0);
  expect_error(cli("plan --depth " + (dir / "depth.png").string() + " --verify 0 --hypotheses 3"),
               "--verify");
  expect_error(cli("plan --depth " + (dir / "depth.png").string() + " --verify 500"), "candidates");
  expect_error(cli("plan --depth " + (dir / "depth.png").string() + " --replay 0"),
               "--replay: the rate must be in (0, 1000] Hz");
  expect_error(cli("plan --depth " + (dir / "depth.png").string() + " --verify 0 --replay 30"),
               "--replay needs verification");
}

}  // namespace
}  // namespace shelfpick
