// The planner's picture of the pile: the estimate fitted to the photo by render and compare, the
// boxes the camera cannot see, and the choice across completions. Each test's answer comes from
// the situation itself (the true poses it was rendered from, mechanics), not from the code.
#include <gtest/gtest.h>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "common/rng.hpp"
#include "perception/box_estimate.hpp"
#include "perception/scene_fit.hpp"
#include "planner/picture.hpp"
#include "planner/planner.hpp"
#include "sim/world.hpp"
#include "trial/zero_scorer.hpp"

namespace shelfpick {
namespace {

/// Segments of the boxes as the true instance map has them (id k: object k), the rest of a
/// Segment left empty: the fit reads only ids and masks.
std::vector<perception::Segment> true_segments(const Observation& o, int objects) {
  std::vector<perception::Segment> out;
  for (int k = 0; k < objects; ++k) {
    perception::Segment s;
    s.id = k;
    s.mask = o.instance == instance_value(k);
    s.area = cv::countNonZero(s.mask);
    out.push_back(s);
  }
  return out;
}

TEST(SceneFit, ABoxOffItsPoseIsBroughtBackByRenderAndCompare) {
  // Two boxes stand on the shelf floor, rendered with the default depth noise. The estimate
  // holds them at their true sizes (the object set known), box 0 at its true pose and box 1
  // moved 3 mm (2.4 mm across, 1.8 mm into the shelf) and turned 1 degree about the vertical.
  // Rendered at the true pose, box 1 matches the photo; off it, its front face lies 1.8 mm off
  // the observed depth and its silhouette's edges 2.4 mm off: the fit must bring it back within
  // 1 mm and 0.2 degrees, and leave box 0 where it is (within 1 mm).
  Scene truth;
  truth.objects.push_back({"a", {0.09, 0.08, 0.06}, {{-0.07, 0.10, 0.03}, Quat{}}});
  const Quat turned = Quat::from_axis_angle({0, 0, 1}, 4 * M_PI / 180);
  truth.objects.push_back({"b", {0.10, 0.09, 0.07}, {{0.06, 0.12, 0.035}, turned}});
  const CameraConfig camera;
  const Observation o = render(truth, camera);
  Rng rng(47);
  const cv::Mat depth = apply_noise(o.depth, parse_noise("default", "noise"), rng);
  const auto segments = true_segments(o, 2);

  perception::SceneEstimate est;
  est.scene = truth;
  for (int k = 0; k < 2; ++k) {
    perception::EstimatedBox b;
    b.segment = k;
    b.object = truth.objects[std::size_t(k)];
    b.size_from_set = true;
    b.size_source = "object set";
    est.boxes.push_back(b);
  }
  SceneObject& off = est.scene.objects[1];
  off.pose.position = off.pose.position + Vec3{0.0024, 0.0018, 0};
  off.pose.orientation =
      (Quat::from_axis_angle({0, 0, 1}, 1 * M_PI / 180) * off.pose.orientation).normalized();
  est.boxes[1].object = off;

  perception::fit_scene(est, segments, depth, camera, perception::FitConfig{});
  for (int k = 0; k < 2; ++k) {
    const SceneObject& t = truth.objects[std::size_t(k)];
    const SceneObject& e = est.scene.objects[std::size_t(k)];
    EXPECT_LT((e.pose.position - t.pose.position).norm(), 0.001) << "box " << k;
    EXPECT_LT(rotation_between(e.pose.orientation, t.pose.orientation) * 180 / M_PI, 0.2)
        << "box " << k;
  }
  // The photo explained better after the fit than before, each box's residual about the noise.
  EXPECT_LT(est.residual_mm, est.residual_before_mm);
  for (const auto& b : est.boxes) EXPECT_LT(b.residual_mm, 3.0);
}

/// F stands at the front; H, lower, stands behind it where F hides it from the camera; T lies on
/// H, its upper part seen above F. T rests on H alone.
Scene hidden_support_scene() {
  Scene s;
  s.objects.push_back({"f", {0.14, 0.10, 0.10}, {{0.0, 0.05, 0.05}, Quat{}}});
  s.objects.push_back({"h", {0.10, 0.08, 0.07}, {{0.0, 0.16, 0.035}, Quat{}}});
  s.objects.push_back({"t", {0.12, 0.10, 0.06}, {{0.0, 0.17, 0.1002}, Quat{}}});
  return s;
}

TEST(Picture, ABoxHeldUpByAHiddenBoxIsSupportedByAProposedHiddenBoxAndRests) {
  // Mechanics: T's weight rests on H; without H nothing is under T, and it falls. The camera
  // sees F and the upper part of T, not H. The planner's picture of this photo (the object set
  // known) must propose a hidden box under T, and with it the estimate rests: T at rest within
  // 5 mm of where the camera saw it. Without hidden boxes, released, T falls (the test's
  // premise: the hidden box is needed).
  const Scene truth = hidden_support_scene();
  {
    sim::World world(truth, PhysicsSettings{});
    world.settle(sim::RestCriteria{}, 0.5);
    ASSERT_LT((world.pose(2).position - truth.objects[2].pose.position).norm(), 0.002)
        << "the true scene is not at rest";
  }
  const Observation o = render(truth, CameraConfig{});
  const std::vector<int> seen = visible_pixels(o.instance, 3);
  ASSERT_EQ(seen[1], 0) << "H must be hidden";
  ASSERT_GT(seen[0], 500);
  ASSERT_GT(seen[2], 200);
  Rng rng(48);
  planner::PlanInput in;
  in.depth = apply_noise(o.depth, parse_noise("default", "noise"), rng);
  in.instance = o.instance.clone();
  in.instance.setTo(0, o.instance == kInstanceShelf);
  planner::PlannerConfig pc;
  for (const auto& b : truth.objects) pc.verify.estimate.box_sizes.push_back(b.size);
  pc.build_picture = true;
  const planner::Planner planner(trial::zero_scorer(), pc);
  const planner::Plan plan = planner.plan(in);
  ASSERT_TRUE(plan.picture);
  const planner::ScenePicture& pic = *plan.picture;
  // T (segment of instance 3) needed support, and the picture proposed a hidden box for it.
  int t_box = -1;
  for (std::size_t i = 0; i < pic.estimate.boxes.size(); ++i) {
    const auto& b = pic.estimate.boxes[i];
    if (b.hidden) continue;
    const cv::Mat seg = plan.segment(b.segment).mask;
    if (cv::countNonZero(seg & (o.instance == instance_value(2))) > cv::countNonZero(seg) / 2)
      t_box = int(i);
  }
  ASSERT_GE(t_box, 0);
  EXPECT_NE(std::find(pic.unsupported.begin(), pic.unsupported.end(), t_box),
            pic.unsupported.end());
  int hidden = 0;
  for (const auto& b : pic.estimate.boxes) hidden += b.hidden;
  EXPECT_GE(hidden, 1);
  EXPECT_GT(pic.completions.front().hidden, 0);
  ASSERT_TRUE(pic.completions.front().rest.usable);
  EXPECT_TRUE(pic.completions.front().rest.at_rest);
  EXPECT_LT(
      (pic.at_rest().objects[std::size_t(t_box)].pose.position - truth.objects[2].pose.position)
          .norm(),
      0.005);
  // Without hidden boxes the same estimate lets T fall.
  pc.verify.completion.enabled = false;
  const planner::Plan bare = planner::Planner(trial::zero_scorer(), pc).plan(in);
  ASSERT_TRUE(bare.picture);
  EXPECT_GT((bare.picture->at_rest().objects[std::size_t(t_box)].pose.position -
             truth.objects[2].pose.position)
                .norm(),
            0.02);
}

TEST(Verify, ACandidateThatCollapsesInOneOfTwoEquallyGoodCompletionsIsNotChosen) {
  // Two seen boxes X and Y stand apart on the floor. Two completions explain the photo equally
  // well (weight 1/2 each): in A nothing else is there; in B a hidden box H lies on X's top at
  // the back. Mechanics: pulling X out takes H's support away (H moves with X or falls), while
  // Y carries nothing. The network ranks X first (r_c 0 against Y's 0.01). Verified across both
  // completions, X collapses in B and Y is free in both: Y is chosen.
  Scene a;
  a.objects.push_back({"x", {0.08, 0.08, 0.06}, {{-0.07, 0.06, 0.03}, Quat{}}});
  a.objects.push_back({"y", {0.08, 0.08, 0.06}, {{0.07, 0.06, 0.03}, Quat{}}});
  Scene b = a;
  b.objects.push_back({"h", {0.06, 0.04, 0.04}, {{-0.07, 0.075, 0.0802}, Quat{}}});
  {  // the premise, by the simulator
    sim::World wa(a, PhysicsSettings{}), wb(b, PhysicsSettings{});
    ASSERT_TRUE(wa.extract(0, std::nullopt, sim::ExtractionConfig{}).success());
    ASSERT_FALSE(wb.extract(0, std::nullopt, sim::ExtractionConfig{}).success());
    ASSERT_TRUE(wa.extract(1, std::nullopt, sim::ExtractionConfig{}).success());
    ASSERT_TRUE(wb.extract(1, std::nullopt, sim::ExtractionConfig{}).success());
  }
  planner::Plan plan;
  planner::ScenePicture pic;
  for (int k = 0; k < 2; ++k) {
    perception::EstimatedBox e;
    e.segment = k;
    e.object = a.objects[std::size_t(k)];
    pic.estimate.boxes.push_back(e);
  }
  pic.estimate.scene = a;
  for (const Scene* s : {&a, &b}) {
    planner::SettledHypothesis h;
    h.scene = *s;
    h.at_rest = true;
    pic.hypotheses.push_back(h);
  }
  pic.weights = {0.5, 0.5};
  pic.completion_of = {0, 1};
  plan.picture = pic;
  for (int k = 0; k < 2; ++k) {
    planner::Candidate c;
    c.pair = {k, std::nullopt};
    c.risk = k == 0 ? 0.0 : 0.01;
    plan.candidates.push_back(c);
  }
  plan.chosen = 0;
  planner::PlannerConfig pc;
  pc.verify.candidates = 2;
  pc.verify.hypotheses.count = 2;
  pc.verify.deadline_ms = 0;
  planner::verify_plan(plan, cv::Mat(), pc);
  const planner::Candidate* chosen = plan.chosen_candidate();
  ASSERT_TRUE(chosen);
  EXPECT_EQ(chosen->pair.extract, 1);
  EXPECT_EQ(chosen->sim_risk, std::optional<double>(0.0));
  for (const auto& c : plan.candidates) {
    if (c.pair.extract == 0) {
      EXPECT_EQ(c.sim_risk, std::optional<double>(0.5));
    }
  }
}

TEST(Verify, ADeadlineStopsTheVerificationWhateverItIsAskedAndSaysSo) {
  // A request for every candidate on 32 hypotheses with a deadline that has passed before the
  // first simulation: nothing is simulated, the plan says the deadline stopped it, and the
  // network's choice stands (no candidate has a simulated risk to rank it by).
  const Scene truth = hidden_support_scene();
  const Observation o = render(truth, CameraConfig{});
  planner::PlanInput in;
  in.depth = o.depth;
  planner::PlannerConfig pc;
  for (const auto& b : truth.objects) pc.verify.estimate.box_sizes.push_back(b.size);
  pc.verify.candidates = 100;
  pc.verify.hypotheses.count = 32;
  pc.verify.deadline_ms = 0.001;
  const planner::Plan plan = planner::Planner(trial::zero_scorer(), pc).plan(in);
  ASSERT_TRUE(plan.verification);
  EXPECT_TRUE(plan.verification->deadline_hit);
  EXPECT_EQ(plan.verification->simulated, 0);
  ASSERT_TRUE(plan.picture);
  // Only the completions (settled before any deadline check) are usable hypotheses.
  EXPECT_LE(plan.picture->usable_hypotheses(), int(plan.picture->completions.size()));
  for (const auto& c : plan.candidates) EXPECT_FALSE(c.sim_risk.has_value());
  ASSERT_TRUE(plan.verification->network_choice);
  ASSERT_TRUE(plan.chosen_candidate());
  EXPECT_TRUE(plan.chosen_candidate()->pair == *plan.verification->network_choice);
}

}  // namespace
}  // namespace shelfpick
