// Candidate enumeration and the choice of the action, with stub risk values.
#include <gtest/gtest.h>

#include "camera/camera.hpp"
#include "common/error.hpp"
#include "perception/segmenter.hpp"
#include "planner/feasibility.hpp"
#include "planner/selection.hpp"
#include "sim/world.hpp"

namespace shelfpick::planner {
namespace {

TEST(Candidates, CountsForBothModes) {
  const std::vector<int> six = {0, 1, 2, 3, 4, 5};
  // safest: 6 x (5 supports + no support) = 36; without no-support 6 x 5 = 30
  EXPECT_EQ(enumerate_candidates(six, Mode::kSafest).size(), 36u);
  EXPECT_EQ(enumerate_candidates(six, Mode::kSafest, std::nullopt, false).size(), 30u);
  // target: 5 supports + no support
  EXPECT_EQ(enumerate_candidates(six, Mode::kTarget, 3).size(), 6u);
  EXPECT_EQ(enumerate_candidates(six, Mode::kTarget, 3, false).size(), 5u);
  for (const auto& c : enumerate_candidates(six, Mode::kTarget, 3)) {
    EXPECT_EQ(c.extract, 3);
    EXPECT_NE(c.support, std::optional<int>(3));
  }
  // ten objects: 10 x (9 supports + no support) = 100
  std::vector<int> ten(10);
  for (int i = 0; i < 10; ++i) ten[i] = i;
  EXPECT_EQ(enumerate_candidates(ten, Mode::kSafest).size(), 100u);
  // exactly one object: only its no-support candidate
  const auto one = enumerate_candidates({7}, Mode::kSafest);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0], (CandidatePair{7, std::nullopt}));
  EXPECT_THROW(enumerate_candidates(six, Mode::kTarget, 9), Error);
}

TEST(Risk, IndexIsTheFractionAboveThreshold) {
  cv::Mat p(10, 10, CV_32FC1, cv::Scalar(0.1f));
  p(cv::Rect(0, 0, 5, 2)).setTo(0.5f);  // 10 pixels at 0.5
  p(cv::Rect(0, 5, 2, 1)).setTo(0.4f);  // 2 pixels exactly at the threshold: not counted
  EXPECT_DOUBLE_EQ(risk_index(p, 0.4), 10.0 / 100);
  EXPECT_NEAR(mean_probability(p), (10 * 0.5 + 2 * 0.4 + 88 * 0.1) / 100, 1e-6);
}

RankedCandidate cand(int e, std::optional<int> s, double risk, bool feasible = true) {
  RankedCandidate c;
  c.pair = {e, s};
  c.risk = risk;
  c.mean_pc = risk / 2;
  c.feasible = feasible;
  if (!feasible) c.infeasible_reason = "test";
  return c;
}

TEST(Choice, ArgminFeasibleIsChosenInfeasibleSkipped) {
  std::vector<RankedCandidate> c = {cand(0, 1, 0.30), cand(0, std::nullopt, 0.05), cand(1, 0, 0.10),
                                    cand(2, 1, 0.02, false)};
  Choice ch = choose(c, 1.0);
  ASSERT_TRUE(ch.chosen);
  EXPECT_EQ(*ch.chosen, 1u);  // 0.02 is infeasible; 0.05 is next
  EXPECT_EQ(ch.order, (std::vector<std::size_t>{3, 1, 2, 0}));
  // With the argmin feasible, it is chosen.
  c[3].feasible = true;
  EXPECT_EQ(*choose(c, 1.0).chosen, 3u);
  // An unscored candidate (r_c unknown) ranks last and is never chosen, even if marked
  // feasible.
  std::vector<RankedCandidate> u = {cand(0, 1, 0.0), cand(1, 0, 0.2), cand(2, 1, 0.3)};
  u[0].scored = false;
  const Choice cu = choose(u, 1.0);
  EXPECT_EQ(cu.order, (std::vector<std::size_t>{1, 2, 0}));
  EXPECT_EQ(*cu.chosen, 1u);
  // Ties in r_c are broken by mean p_C.
  std::vector<RankedCandidate> tie = {cand(0, 1, 0.1), cand(1, 0, 0.1)};
  tie[0].mean_pc = 0.2, tie[1].mean_pc = 0.1;
  EXPECT_EQ(*choose(tie, 1.0).chosen, 1u);
}

TEST(Choice, NoSafeAction) {
  const std::vector<RankedCandidate> infeasible = {cand(0, 1, 0.1, false), cand(1, 0, 0.2, false)};
  const Choice a = choose(infeasible, 1.0);
  EXPECT_FALSE(a.chosen);
  EXPECT_NE(a.no_action_reason.find("feasible"), std::string::npos);
  const std::vector<RankedCandidate> risky = {cand(0, 1, 0.3), cand(1, 0, 0.2)};
  const Choice b = choose(risky, 0.1);
  EXPECT_FALSE(b.chosen);
  EXPECT_NE(b.no_action_reason.find("maximum"), std::string::npos);
  EXPECT_EQ(b.order.size(), 2u);
}

SceneObject box(double x, double y, double z, double w, double d, double h) {
  return {"box", {w, d, h}, {{x, y, z}, Quat{}}};
}

/// Whether, seen by the default camera, object 1 stands in object 0's pull path (the segments
/// taken from the rendered instance map, so only the rule is tested).
bool blocks(const std::vector<SceneObject>& objects) {
  Scene scene;
  scene.objects = objects;
  const CameraConfig camera;
  const Observation obs = render(scene, camera);
  cv::Mat labels = obs.instance.clone();
  labels.setTo(0, obs.instance == kInstanceShelf);
  const auto segs = perception::segments_from_mask(obs.depth, labels, camera, {}, "test scene");
  EXPECT_EQ(segs.size(), 2u);
  if (segs.size() != 2) return false;
  const cv::Mat points = perception::depth_to_points(obs.depth, camera.intrinsics);
  const FeasibilityConfig config;
  return support_in_pull_path(segment_extent(segs[0], points, camera, config),
                              segment_extent(segs[1], points, camera, config), config);
}

// The planner's geometric form of the simulator's "blocked" verdict: a held support standing
// in front of the target, inside its outline, stops it; beside it or on top of it does not.
TEST(Feasibility, SupportInThePullPathIsSeenInTheDepthImage) {
  const SceneObject target = box(0, 0.23, 0.03, 0.10, 0.10, 0.06);
  // A block 40 x 20 x 30 mm on the floor right in front of the target's front face.
  EXPECT_TRUE(blocks({target, box(0.01, 0.17, 0.015, 0.04, 0.02, 0.03)}));
  // The same block beside the target, and a box lying on top of it, are not in the way.
  EXPECT_FALSE(blocks({target, box(0.08, 0.17, 0.015, 0.04, 0.02, 0.03)}));
  EXPECT_FALSE(blocks({target, box(0, 0.23, 0.07, 0.08, 0.08, 0.02)}));
}

/// A 100 x 100 x 20 mm target pitched `deg` (its top rising toward the back), its front bottom
/// edge on the floor, and a 80 x 40 x 20 mm box lying on the front half of its top.
std::vector<SceneObject> pitched_with_box_on_top(double deg) {
  const double a = deg * M_PI / 180;
  const Quat q = Quat::from_axis_angle({1, 0, 0}, a);
  SceneObject e = box(0, 0.2, 0.01 * std::cos(a) + 0.05 * std::sin(a), 0.10, 0.10, 0.02);
  e.pose.orientation = q;
  SceneObject s = box(0, 0, 0, 0.08, 0.04, 0.02);
  s.pose.position = e.pose.position + q.rotate({0, -0.02, 0.02});
  s.pose.orientation = q;
  return {e, s};
}

// Held on a top face that rises toward the back, the support is wedged by the pull: the
// simulator's swept test says blocked (before simulating anything), and so does the planner
// from the depth image; on a level top face neither does.
TEST(Feasibility, SupportOnATopRisingTowardTheBackBlocks) {
  for (double deg : {0.0, 3.0}) {
    const auto objects = pitched_with_box_on_top(deg);
    Scene scene;
    scene.objects = objects;
    sim::World world(scene, PhysicsSettings{});
    const bool sim_blocked =
        world.extract(0, 1, sim::ExtractionConfig{}).blocked == sim::Blocked::by_support;
    EXPECT_EQ(sim_blocked, deg > 0) << deg << " deg";
    EXPECT_EQ(blocks(objects), deg > 0) << deg << " deg";
  }
}

}  // namespace
}  // namespace shelfpick::planner
