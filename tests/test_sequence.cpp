// Retrieve and empty modes (issue 20): virtual removal, the beam search over predicted states,
// the oracle's simulated sequences, whole episodes, and the CLI.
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
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "planner/sequence.hpp"
#include "scene/object_set.hpp"
#include "test_util.hpp"
#include "trial/sequence.hpp"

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
  expect_error(cli("plan --depth " + (dir / "depth.png").string() +
                   " --mode retrieve --target 0 --max-steps 0"),
               "max_steps");
}

}  // namespace
}  // namespace shelfpick
