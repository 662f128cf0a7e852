// Physics against situations whose answer is known.
#include <gtest/gtest.h>

#include "scene/mjcf.hpp"
#include "sim/pile.hpp"

namespace shelfpick {
namespace {

SceneObject box(double x, double y, double z, double w, double d, double h) {
  return {"box", {w, d, h}, {{x, y, z}, Quat{}}};
}

Scene make_scene(std::vector<SceneObject> objects) {
  Scene s;
  s.objects = std::move(objects);
  return s;
}

/// Let the scene come to rest, then return it with the settled poses.
Scene settled(const Scene& s) {
  sim::World w(s, PhysicsSettings{});
  const sim::SettleReport r = w.settle({0.002, 0.02, 0.3}, 5.0);
  EXPECT_TRUE(r.at_rest);
  EXPECT_FALSE(r.left_shelf);
  return w.snapshot();
}

bool collapsed(const sim::ExtractionResult& r, int id) {
  return std::find(r.collapsed.begin(), r.collapsed.end(), id) != r.collapsed.end();
}

// Bridge: A lies across B and C standing side by side with a gap between them.
Scene bridge() {
  return settled(make_scene({box(0, 0.15, 0.08 + 0.01, 0.20, 0.08, 0.02),  // A (0)
                             box(-0.05, 0.15, 0.04, 0.08, 0.10, 0.08),     // B (1)
                             box(0.05, 0.15, 0.04, 0.08, 0.10, 0.08)}));   // C (2)
}

// Stack: a box on top of a single box.
Scene stack() {
  return settled(make_scene({box(0, 0.12, 0.015, 0.10, 0.10, 0.03),           // lower (0)
                             box(0, 0.12, 0.03 + 0.01, 0.10, 0.10, 0.02)}));  // upper (1)
}

TEST(Physics, BoxOnFloorDriftsLessThanHalfMillimetreIn2s) {
  const Scene s = make_scene({box(0.02, 0.14, 0.01, 0.10, 0.10, 0.02)});
  sim::World w(s, PhysicsSettings{});
  w.step(static_cast<int>(2.0 / PhysicsSettings{}.timestep));
  EXPECT_NEAR(w.time(), 2.0, 1e-9);
  const double drift = (w.pose(0).position - s.objects[0].pose.position).norm();
  EXPECT_LT(drift, 0.0005);
}

TEST(Physics, SettledPileOfSixStaysAtRest) {
  const ObjectSet set{"t",
                      {{"A", {0.13, 0.08, 0.04}},
                       {"B", {0.085, 0.16, 0.027}},
                       {"C", {0.1, 0.1, 0.02}},
                       {"D", {0.095, 0.12, 0.03}}}};
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    const sim::PileResult pile = sim::make_pile(set, Shelf{}, Material{}, PileConfig{},
                                                PhysicsSettings{}, sim::PileSettleConfig{}, seed);
    ASSERT_EQ(pile.scene.objects.size(), 6u);
    sim::World w(pile.scene, PhysicsSettings{});
    w.step(1000);  // 2 s, no action
    for (int i = 0; i < 6; ++i) {
      const Pose before = pile.scene.objects[i].pose, after = w.pose(i);
      EXPECT_LT((after.position - before.position).norm(), 0.002)
          << "seed " << seed << " obj " << i;
      EXPECT_LT(rotation_between(before.orientation, after.orientation), 2 * M_PI / 180);
    }
  }
}

TEST(Physics, BridgeCollapsesWhenOneLegIsPulledWithoutSupport) {
  const Scene s = bridge();
  // The settled bridge is still a bridge: A above both legs.
  ASSERT_GT(s.objects[0].pose.position.z, 0.085);
  sim::World w(s, PhysicsSettings{});
  const sim::ExtractionResult r = w.extract(1, std::nullopt, sim::ExtractionConfig{});
  EXPECT_TRUE(r.target_removed);
  EXPECT_TRUE(collapsed(r, 0));
}

TEST(Physics, BridgeHoldsWhenTheTopIsSupported) {
  const Scene s = bridge();
  sim::World w(s, PhysicsSettings{});
  const sim::ExtractionResult r = w.extract(1, 0, sim::ExtractionConfig{});
  EXPECT_TRUE(r.target_removed);
  EXPECT_TRUE(r.collapse_free()) << "collapsed: " << r.collapsed.size();
  for (const auto& m : r.motions) EXPECT_LT(m.translation, 0.002) << "object " << m.id;
}

TEST(Physics, StackTopFallsWithoutSupport) {
  const Scene s = stack();
  sim::World w(s, PhysicsSettings{});
  const sim::ExtractionResult r = w.extract(0, std::nullopt, sim::ExtractionConfig{});
  EXPECT_TRUE(collapsed(r, 1));
  // It dropped at least by the height of the lower box, or left the shelf.
  const auto& m = r.motions.at(0);
  EXPECT_TRUE(m.left_shelf || m.translation > 0.025);
}

TEST(Physics, StackNothingCollapsesWithTopSupported) {
  const Scene s = stack();
  sim::World w(s, PhysicsSettings{});
  const sim::ExtractionResult r = w.extract(0, 1, sim::ExtractionConfig{});
  EXPECT_TRUE(r.collapse_free());
}

TEST(Physics, TargetEndsOutsideShelfAndSupportDoesNotMove) {
  const Scene s = bridge();
  sim::World w(s, PhysicsSettings{});
  const sim::ExtractionResult r = w.extract(1, 0, sim::ExtractionConfig{});
  SceneObject moved = s.objects[1];
  moved.pose = r.target_final();
  for (const Vec3& c : box_corners(moved)) EXPECT_LT(c.y, 0.0);
  // Pulled straight out: no sideways or vertical motion, no rotation.
  EXPECT_NEAR(r.target_final().position.x, s.objects[1].pose.position.x, 1e-9);
  EXPECT_NEAR(r.target_final().position.z, s.objects[1].pose.position.z, 1e-9);
  EXPECT_LT(rotation_between(r.target_final().orientation, s.objects[1].pose.orientation), 1e-9);
  const Pose& before = s.objects[0].pose;
  EXPECT_LT((r.support_final().position - before.position).norm(), 1e-6);
  EXPECT_LT(rotation_between(r.support_final().orientation, before.orientation), 1e-6);
}

TEST(Physics, ExtractionIsRepeatableAndLeavesTheWorldUnchanged) {
  const Scene s = bridge();
  sim::World w(s, PhysicsSettings{});
  const auto a = w.extract(1, std::nullopt, sim::ExtractionConfig{});
  const auto b = w.extract(2, 0, sim::ExtractionConfig{});
  const auto c = w.extract(1, std::nullopt, sim::ExtractionConfig{});
  ASSERT_EQ(a.motions.size(), c.motions.size());
  for (std::size_t i = 0; i < a.motions.size(); ++i)
    EXPECT_EQ(a.motions[i].translation, c.motions[i].translation);
  EXPECT_EQ(a.collapsed, c.collapsed);
  (void)b;
}

TEST(Physics, ObjectPushedOffTheFrontCountsAsLeftShelf) {
  // A box standing at the very front edge on top of the target is dragged off the shelf.
  const Scene s = settled(make_scene(
      {box(0, 0.06, 0.015, 0.10, 0.10, 0.03), box(0, 0.06, 0.03 + 0.01, 0.10, 0.10, 0.02)}));
  sim::World w(s, PhysicsSettings{});
  const auto r = w.extract(0, std::nullopt, sim::ExtractionConfig{});
  ASSERT_EQ(r.motions.size(), 1u);
  EXPECT_TRUE(r.motions[0].collapsed);
}

}  // namespace
}  // namespace shelfpick
