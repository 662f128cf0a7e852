// Closed-loop trials: the Wilson interval, the policies on known situations, the CLI and its
// bad inputs.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include "camera/camera.hpp"
#include "common/atomic_file.hpp"
#include "common/json_util.hpp"
#include "scene/object_set.hpp"
#include "test_util.hpp"
#include "trial/decisions.hpp"
#include "trial/trial.hpp"

namespace shelfpick {
namespace {

namespace fs = std::filesystem;
using test::cli;
using test::expect_error;

TEST(Trial, WilsonIntervalKnownValues) {
  // Wilson (1927) score interval, z = 1.96: 5/10 -> [0.2366, 0.7634]; 0/10 -> [0, 0.2775];
  // 10/10 -> [0.7225, 1].
  auto [lo, hi] = trial::wilson_interval(5, 10);
  EXPECT_NEAR(lo, 0.2366, 1e-3);
  EXPECT_NEAR(hi, 0.7634, 1e-3);
  std::tie(lo, hi) = trial::wilson_interval(0, 10);
  EXPECT_NEAR(lo, 0.0, 1e-9);
  EXPECT_NEAR(hi, 0.2775, 1e-3);
  std::tie(lo, hi) = trial::wilson_interval(10, 10);
  EXPECT_NEAR(lo, 0.7225, 1e-3);
  EXPECT_NEAR(hi, 1.0, 1e-9);
}

TEST(Trial, SegmentsMapToTheObjectTheyCover) {
  cv::Mat instance(10, 10, CV_8UC1, cv::Scalar(0));
  instance(cv::Rect(0, 0, 5, 10)).setTo(instance_value(2));
  instance(cv::Rect(5, 0, 5, 10)).setTo(instance_value(4));
  cv::Mat seg = cv::Mat::zeros(10, 10, CV_8UC1);
  seg(cv::Rect(0, 0, 6, 10)).setTo(255);  // 50 px of object 2, 10 of object 4
  EXPECT_EQ(trial::object_of_segment(seg, instance), std::optional<int>(2));
  seg.setTo(0);
  seg(cv::Rect(3, 0, 4, 10)).setTo(255);  // half and half: not one object
  seg(cv::Rect(3, 0, 1, 10)).setTo(0);    // 10 px of 2, 20 of 4 ... of 30
  EXPECT_EQ(trial::object_of_segment(seg, instance), std::optional<int>(4));
}

TEST(Trial, OracleFindsTheSafeActionOfABridge) {
  // Box A lies across B and C: pulling B alone drops A; an oracle must find a collapse-free
  // action (e.g. A itself, or B with A supported), and report that one exists.
  trial::TrialConfig tc;
  tc.world.objects =
      load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json");
  Scene s;
  s.objects.push_back({"a", {0.20, 0.10, 0.02}, {{0.0, 0.20, 0.05}, Quat{}}});
  s.objects.push_back({"b", {0.06, 0.10, 0.04}, {{-0.06, 0.20, 0.02}, Quat{}}});
  s.objects.push_back({"c", {0.06, 0.10, 0.04}, {{0.06, 0.20, 0.02}, Quat{}}});
  const Observation obs = render(s, tc.world.camera);
  const auto oracle = trial::make_policy("oracle", "", {});
  const trial::Decision d = oracle->decide({s, obs, tc, std::optional<int>(1), 7});
  ASSERT_TRUE(d.act) << d.reason;
  ASSERT_TRUE(d.any_collapse_free);
  EXPECT_TRUE(*d.any_collapse_free);
  EXPECT_EQ(d.extract, 1);                      // target mode: B
  EXPECT_EQ(d.support, std::optional<int>(0));  // the only safe support is A
  ASSERT_TRUE(d.simulated);
  EXPECT_TRUE(d.simulated->collapsed.empty());
}

// T (0), 12 mm high, beside a 30 mm box: its front face cannot hold the 15 mm cup, so no action
// on it is reachable and the oracle's choice in target mode is "unreachable", not simulated, a
// failure. With the planner's cup at 10 mm (one tool model: use_planner_tools) the judge's cup
// fits, and T, which nothing rests on, comes out alone.
TEST(Trial, TheOracleChoosesOnlyWhatTheToolsReach) {
  trial::TrialConfig tc;
  tc.world.objects =
      load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json");
  Scene s;
  s.objects.push_back({"t", {0.10, 0.10, 0.012}, {{-0.06, 0.20, 0.006}, Quat{}}});
  s.objects.push_back({"n", {0.10, 0.10, 0.03}, {{0.06, 0.20, 0.015}, Quat{}}});
  const Observation obs = render(s, tc.world.camera);
  const auto oracle = trial::make_policy("oracle", "", {});
  const trial::Decision d = oracle->decide({s, obs, tc, std::optional<int>(0), 7});
  ASSERT_TRUE(d.simulated);
  EXPECT_FALSE(d.simulated->simulated);
  EXPECT_STREQ(d.simulated->verdict(), "unreachable");
  EXPECT_EQ(d.simulated->access.tool, sim::Tool::cup);
  EXPECT_FALSE(d.simulated->success());
  EXPECT_FALSE(*d.any_collapse_free);
  planner::PlannerConfig small;
  small.feasibility.suction_diameter = 0.010;
  trial::use_planner_tools(tc, small);
  EXPECT_DOUBLE_EQ(tc.world.extraction.tools.cup_diameter, 0.010);
  const trial::Decision e = oracle->decide({s, obs, tc, std::optional<int>(0), 7});
  ASSERT_TRUE(e.simulated);
  EXPECT_TRUE(e.simulated->success()) << e.simulated->verdict();
  EXPECT_EQ(e.extract, 0);
}

// The decision benchmark's classification (trial/decisions.hpp) on piles whose answers are
// known. A plan is built by hand over the true objects' segments, so that the choice and the
// rules' verdicts are set and the classification alone is under test.
planner::Plan plan_over_objects(const Observation& obs, int objects,
                                const std::vector<planner::CandidatePair>& ranked,
                                std::optional<std::size_t> chosen,
                                const std::vector<bool>& feasible = {}) {
  planner::Plan plan;
  for (int id = 0; id < objects; ++id) {
    perception::Segment seg;
    seg.id = id;
    seg.mask = obs.instance == instance_value(id);
    plan.segments.push_back(seg);
  }
  for (std::size_t i = 0; i < ranked.size(); ++i) {
    planner::Candidate c;
    c.pair = ranked[i];
    c.risk = 0.01 * static_cast<double>(i);  // ranked as given
    c.feasible = feasible.empty() || feasible[i];
    plan.candidates.push_back(c);
  }
  plan.chosen = chosen;
  return plan;
}

// A lies across B and C: pulling B drops A unless A is held (holding C does not keep A up), so
// in target mode B's only collapse-free action is (B, A).
TEST(Decisions, ABridgeHasOneFreeCandidateAndTheLossesAreNamed) {
  trial::TrialConfig tc;
  Scene s;
  s.objects.push_back({"a", {0.20, 0.10, 0.02}, {{0.0, 0.20, 0.05}, Quat{}}});
  s.objects.push_back({"b", {0.06, 0.10, 0.04}, {{-0.06, 0.20, 0.02}, Quat{}}});
  s.objects.push_back({"c", {0.06, 0.10, 0.04}, {{0.06, 0.20, 0.02}, Quat{}}});
  const Observation obs = render(s, tc.world.camera);
  const auto truth = trial::simulate_candidates(s, {1}, {0, 1, 2}, tc);
  ASSERT_EQ(truth.size(), 3u);  // (B, -), (B, A), (B, C)
  int free = 0;
  for (const auto& t : truth) {
    free += t.free();
    if (t.free()) EXPECT_EQ(t.support, std::optional<int>(0));
  }
  EXPECT_EQ(free, 1);
  const planner::CandidatePair bare{1, std::nullopt}, held_a{1, 0}, held_c{1, 2};
  // Chosen (B, A): free.
  auto r =
      trial::classify_decision(plan_over_objects(obs, 3, {held_a, bare, held_c}, 0), obs, truth);
  EXPECT_TRUE(r.any_free);
  EXPECT_EQ(r.outcome, "free");
  EXPECT_EQ(r.chosen, "free");
  // (B, -) ranked above a feasible (B, A): a ranking loss, and the choice collapses.
  r = trial::classify_decision(plan_over_objects(obs, 3, {bare, held_a, held_c}, 0), obs, truth);
  EXPECT_EQ(r.outcome, "ranking");
  EXPECT_EQ(r.chosen, "collapse");
  // The rules rejected (B, A): a feasibility loss.
  r = trial::classify_decision(
      plan_over_objects(obs, 3, {held_a, bare, held_c}, 1, {false, true, true}), obs, truth);
  EXPECT_EQ(r.outcome, "feasibility");
  // A and B one segment: no candidate holds A apart from B, a segmentation loss.
  planner::Plan merged = plan_over_objects(obs, 3, {bare, held_c}, 0);
  merged.segments[1].mask |= merged.segments[0].mask;
  merged.segments.erase(merged.segments.begin());
  r = trial::classify_decision(merged, obs, truth);
  EXPECT_EQ(r.outcome, "segmentation");
  // The AUC of the scores: the free one ranked first scores 1, last 0.
  trial::DecisionCell cell;
  cell.add(
      trial::classify_decision(plan_over_objects(obs, 3, {held_a, bare, held_c}, 0), obs, truth));
  EXPECT_DOUBLE_EQ(cell.auc_all(), 1.0);
  trial::DecisionCell worst;
  worst.add(
      trial::classify_decision(plan_over_objects(obs, 3, {bare, held_c, held_a}, 0), obs, truth));
  EXPECT_DOUBLE_EQ(worst.auc_all(), 0.0);
  EXPECT_EQ(worst.losses.at("ranking"), 1);
}

// The cup's force limit below the floor friction of either box (mu W = 0.9 x 0.3 g x 9.81 =
// 2.6 mN against a 1 mN limit, as Physics.CupLetsGoAboveItsForceLimit): the cup lets go in
// every pull, so every candidate is blocked, none is free, and the blocked choice is counted.
TEST(Decisions, WhereEveryPullIsBlockedNoCandidateIsFree) {
  trial::TrialConfig tc;
  tc.world.extraction.cup_max_force = 0.001;
  Scene s;
  s.objects.push_back({"a", {0.08, 0.10, 0.04}, {{-0.06, 0.20, 0.02}, Quat{}}});
  s.objects.push_back({"b", {0.08, 0.10, 0.04}, {{0.06, 0.20, 0.02}, Quat{}}});
  const Observation obs = render(s, tc.world.camera);
  const auto truth = trial::simulate_candidates(s, {0, 1}, {0, 1}, tc);
  ASSERT_EQ(truth.size(), 4u);
  for (const auto& t : truth) EXPECT_EQ(t.verdict, "blocked") << t.extract;
  const auto r = trial::classify_decision(
      plan_over_objects(obs, 2, {{0, std::nullopt}, {0, 1}, {1, std::nullopt}, {1, 0}}, 0), obs,
      truth);
  EXPECT_FALSE(r.any_free);
  EXPECT_EQ(r.outcome, "no free candidate");
  trial::DecisionCell cell;
  cell.add(r);
  EXPECT_EQ(cell.chosen_blocked, 1);
  EXPECT_EQ(cell.with_free, 0);
  EXPECT_TRUE(std::isnan(cell.auc_all()));  // no free candidate to tell apart
}

// T, 12 mm high: its front face cannot hold the 15 mm cup (as
// Trial.TheOracleChoosesOnlyWhatTheToolsReach), so none of its candidates is free: each is
// unreachable, and the choice is counted so.
TEST(Decisions, ATargetTheCupCannotHoldHasNoFreeCandidate) {
  trial::TrialConfig tc;
  Scene s;
  s.objects.push_back({"t", {0.10, 0.10, 0.012}, {{-0.06, 0.20, 0.006}, Quat{}}});
  s.objects.push_back({"n", {0.10, 0.10, 0.03}, {{0.06, 0.20, 0.015}, Quat{}}});
  const Observation obs = render(s, tc.world.camera);
  const auto truth = trial::simulate_candidates(s, {0}, {0, 1}, tc);
  ASSERT_EQ(truth.size(), 2u);
  for (const auto& t : truth) EXPECT_EQ(t.verdict, "unreachable");
  trial::DecisionCell cell;
  cell.add(trial::classify_decision(plan_over_objects(obs, 2, {{0, std::nullopt}, {0, 1}}, 0), obs,
                                    truth));
  EXPECT_EQ(cell.no_free, 1);
  EXPECT_EQ(cell.chosen_unreachable, 1);
  // Nothing chosen: still no free candidate, and a no-action.
  trial::DecisionCell none;
  none.add(trial::classify_decision(
      plan_over_objects(obs, 2, {{0, std::nullopt}, {0, 1}}, std::nullopt), obs, truth));
  EXPECT_EQ(none.no_action, 1);
  EXPECT_EQ(none.no_free, 1);
}

TEST(Decisions, AucCountsTiesAsHalf) {
  // Free (positive) scores 0, 0.2; not free 0, 0.5, 0.9: pairs (0 vs 0) tie, (0 vs 0.5, 0.9)
  // win, (0.2 vs 0) lose, (0.2 vs 0.5, 0.9) win -> (0.5 + 2 + 0 + 2) / 6.
  const double auc = trial::auc_lower_is_positive(
      {{0, true}, {0.2, true}, {0, false}, {0.5, false}, {0.9, false}});
  EXPECT_DOUBLE_EQ(auc, 4.5 / 6);
}

TEST(TrialCli, RunsEveryPolicyAndWritesTheReport) {
  const fs::path dir = test::work_dir("trial_cli");
  const std::string base =
      "trial --objects " +
      (fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json").string() +
      " --count 4 --trials 2 --workers 2 --quiet";
  for (const char* p : {"network", "verify", "random", "nosupport", "heuristic", "oracle"}) {
    const auto r =
        cli(base + " --policy " + p + " --json " + (dir / (std::string(p) + ".json")).string());
    ASSERT_EQ(r.code, 0) << p << ": " << r.out;
    const Json j = read_json_file(dir / (std::string(p) + ".json"));
    EXPECT_EQ(j["trials"], 2) << p;
    const double rate = j["success_rate"];
    EXPECT_GE(rate, j["wilson95"][0].get<double>());
    EXPECT_LE(rate, j["wilson95"][1].get<double>());
  }
  // The default policy in target (and safest) mode is the verified planner (issue 39).
  const auto r = cli(base + " --mode target --report " + (dir / "report").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(dir / "report" / "report.md"));
  EXPECT_TRUE(fs::exists(dir / "report" / "success.png"));
  EXPECT_TRUE(fs::exists(dir / "report" / "4_various__target___verify_trial0_before.png"));
  // A second run adds its cell to the same report: one row per condition, one column per policy.
  ASSERT_EQ(cli(base + " --policy random --report " + (dir / "report").string()).code, 0);
  const Json cells = read_json_file(dir / "report" / "cells.json");
  ASSERT_EQ(cells.size(), 2u);
  EXPECT_EQ(cells[0]["condition"], "4 various, target");
  EXPECT_EQ(cells[1]["condition"], "4 various");
  EXPECT_EQ(cells[1]["policy"], "random");
  const std::string md = read_file(dir / "report" / "report.md");
  EXPECT_NE(md.find("| 4 various, target |"), std::string::npos) << md;
  EXPECT_NE(md.find("| 4 various |"), std::string::npos) << md;
}

TEST(TrialCli, BadInputs) {
  const fs::path dir = test::work_dir("trial_bad");
  const std::string various =
      (fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json").string();
  const std::string base = "trial --objects " + various + " --quiet";
  expect_error(cli(base + " --trials 0"), "--trials");
  expect_error(cli(base + " --count 0"), "--count");
  expect_error(cli(base + " --count 60"), "do not fit");
  expect_error(cli(base + " --model " + (dir / "none.model").string()), "none.model");
  expect_error(cli(base + " --policy clever"), "clever");
  expect_error(cli("trial --objects " + (dir / "none.json").string()), "none.json");
  std::ofstream(dir / "huge.json")
      << R"({"name": "huge", "units": "mm", "boxes": [{"name": "h", "size": [900, 100, 50]}]})";
  expect_error(cli("trial --quiet --objects " + (dir / "huge.json").string()),
               "larger than the shelf");
  // The planner settings file of plan --config, shared by trial and demo (issue 19).
  std::ofstream(dir / "typo.json") << R"({"feasibility": {"suction_diameter": 0.02}})";
  expect_error(cli(base + " --planner-config " + (dir / "typo.json").string()), "suction_diameter");
  expect_error(cli("demo --planner-config " + (dir / "typo.json").string() + " --out " +
                   (dir / "demo").string()),
               "suction_diameter");
  expect_error(cli(base + " --suction-mm 0"), "--suction-mm");
}

// The trial runner moved from the CLI into trial/ (issue 39): the command's tables, JSON and
// report must be the ones the command printed and wrote before the move (tests/data/
// trial_runner, from the binary before it), decision times and wall seconds aside. Random and
// heuristic policies need no network and run in about a second.
TEST(TrialRunner, TablesAreTheOnesOfTheCommandBeforeTheMove) {
  const fs::path golden = fs::path(SHELFPICK_SOURCE_DIR) / "tests/data/trial_runner";
  const fs::path dir = test::work_dir("trial_runner");
  const std::string objects =
      (fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json").string();
  // Lines that carry timing, and JSON fields of time, are left out of the comparison.
  auto text_without_times = [](const std::string& text) {
    std::string out, line;
    std::istringstream in(text);
    while (std::getline(in, line))
      if (line.rfind("decision ", 0) != 0) out += line + "\n";
    return out;
  };
  auto json_without_times = [](Json j) {
    // (and the model's path and the CPU's precision, which a random policy does not use)
    for (const char* k : {"wall_s", "mean_decision_ms", "mean_decision_ms_per_step",
                          "p95_decision_ms_per_step", "model", "precision"})
      if (j.is_object()) j.erase(k);
    if (j.is_array())
      for (auto& c : j) c.erase("mean_decision_ms");
    return j;
  };
  struct Run {
    std::string args, name, report;
  };
  const std::vector<Run> runs = {
      {"--count 4 --trials 4 --policy random --seed 5100", "random_safest", "rep"},
      {"--count 5 --trials 6 --policy heuristic --mode target --seed 5300", "heuristic_target",
       "rep"},
      {"--count 3 --trials 3 --mode empty --policy random --seed 5200", "random_empty", "seq"}};
  // The golden files come from this project's machine. On a CPU whose floating point takes
  // other paths (OpenCV's dispatch), a pile's segmentation, and so a trial's outcome, could
  // differ: then the outcomes (the JSON without times) differ from the golden ones, and the test
  // checks the form instead (every line's label is one of the golden's, the text's counts are
  // the JSON's). With the same outcomes, text, JSON and reports must equal the golden ones.
  struct Got {
    std::string text;
    Json json;
  };
  std::vector<Got> got;
  bool same_outcomes = true;
  for (const Run& r : runs) {
    SCOPED_TRACE(r.name);
    const test::CliResult res =
        test::cli("trial --objects " + objects + " " + r.args +
                  " --workers 2 --examples 1 --quiet" + " --report " + (dir / r.report).string() +
                  " --json " + (dir / (r.name + ".json")).string());
    ASSERT_EQ(res.code, 0) << res.out;
    // The report line names the folder: the golden run's was relative ("rep/report.md").
    std::string text = res.out;
    const std::string abs = (dir / r.report).string() + "/";
    for (std::size_t at; (at = text.find(abs)) != std::string::npos;)
      text.replace(at, abs.size(), r.report + "/");
    got.push_back({text, json_without_times(read_json_file(dir / (r.name + ".json")))});
    same_outcomes =
        same_outcomes &&
        got.back().json == json_without_times(read_json_file(golden / (r.name + ".json")));
  }
  const std::regex ms("\\([0-9.]+ ms\\)");
  if (same_outcomes) {
    for (std::size_t i = 0; i < runs.size(); ++i)
      EXPECT_EQ(text_without_times(got[i].text),
                text_without_times(read_file(golden / (runs[i].name + ".txt"))))
          << runs[i].name;
    EXPECT_EQ(read_file(dir / "rep/report.md"), read_file(golden / "report.md"));
    EXPECT_EQ(json_without_times(read_json_file(dir / "rep/cells.json")),
              json_without_times(read_json_file(golden / "cells.json")));
    // The sequence report's captions carry each step's decision time.
    EXPECT_EQ(std::regex_replace(read_file(dir / "seq/report.md"), ms, "(ms)"),
              std::regex_replace(read_file(golden / "sequence_report.md"), ms, "(ms)"));
    return;
  }
  std::printf("TrialRunner: outcomes differ from the golden machine's; checking the form only\n");
  for (std::size_t i = 0; i < runs.size(); ++i) {
    SCOPED_TRACE(runs[i].name);
    std::set<std::string> labels;
    std::istringstream want(read_file(golden / (runs[i].name + ".txt")));
    for (std::string line; std::getline(want, line);) labels.insert(line.substr(0, 14));
    labels.insert("blocked       "), labels.insert("unreachable   "),
        labels.insert("no action     "), labels.insert("ended         ");
    std::istringstream in(got[i].text);
    for (std::string line; std::getline(in, line);)
      EXPECT_TRUE(labels.count(line.substr(0, 14))) << line;
    const std::string counts = std::to_string(got[i].json["successes"].get<int>()) + "/" +
                               std::to_string(got[i].json["trials"].get<int>()) + " = ";
    EXPECT_NE(got[i].text.find(counts), std::string::npos) << got[i].text;
    const Json golden_json = json_without_times(read_json_file(golden / (runs[i].name + ".json")));
    for (const auto& [key, value] : golden_json.items())
      EXPECT_TRUE(got[i].json.contains(key)) << key;
  }
}

}  // namespace
}  // namespace shelfpick
