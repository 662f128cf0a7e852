// Physics against situations whose answer is known. Each extraction case runs twice: as built
// (boxes placed in exact contact, no overlap) and as settled by the generator's settle (with
// the micrometre overlaps MuJoCo's soft contacts leave). The comment above each case says what
// mechanics decides. mu = 0.9 everywhere, so a box resting on another can be dragged by at most
// mu times its own weight (plus what rests on it), and a box on the floor holds still against
// any horizontal force below mu times everything it carries.
#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <algorithm>

#include "scene/box_geometry.hpp"
#include "scene/mjcf.hpp"
#include "sim/access.hpp"
#include "sim/pile.hpp"

namespace shelfpick {
namespace {

/// A box of w x d x h (m) with its centre at (x, y, z), axis-aligned.
SceneObject box(double x, double y, double z, double w, double d, double h) {
  return {"box", {w, d, h}, {{x, y, z}, Quat{}}};
}

Scene make_scene(std::vector<SceneObject> objects) {
  Scene s;
  s.objects = std::move(objects);
  return s;
}

/// Let the scene come to rest with the generator's settle criteria (sim::PileSettleConfig),
/// then return it with the settled poses.
Scene settled(const Scene& s) {
  const sim::PileSettleConfig pile;
  sim::World w(s, PhysicsSettings{});
  const sim::SettleReport r = w.settle(pile.rest, pile.max_time);
  EXPECT_TRUE(r.at_rest);
  EXPECT_FALSE(r.left_shelf);
  return w.snapshot();
}

bool collapsed(const sim::ExtractionResult& r, int id) {
  return std::find(r.collapsed.begin(), r.collapsed.end(), id) != r.collapsed.end();
}

const sim::ObjectMotion& motion(const sim::ExtractionResult& r, int id) {
  for (const auto& m : r.motions)
    if (m.id == id) return m;
  throw std::runtime_error("no motion for object " + std::to_string(id));
}

/// Object `id` stayed where it was: within `mm` and 1 degree.
void expect_still(const sim::ExtractionResult& r, int id, double mm = 1.0) {
  const auto& m = motion(r, id);
  EXPECT_LT(m.translation, mm / 1000)
      << "object " << id << " moved " << m.translation * 1000 << " mm";
  EXPECT_LT(m.rotation, M_PI / 180)
      << "object " << id << " turned " << m.rotation * 180 / M_PI << " deg";
  EXPECT_FALSE(m.collapsed);
}

void expect_out(const sim::ExtractionResult& r) {
  EXPECT_TRUE(r.target_removed);
  EXPECT_EQ(r.blocked, sim::Blocked::no);
}

/// The mechanics of an extraction, whether or not the tools could reach (the leaning board's
/// 10 mm front cannot hold the 15 mm cup): these cases decide physics; the tool model has its
/// own known answers (Access.*).
sim::ExtractionResult extract(const Scene& s, int target, std::optional<int> support = {}) {
  sim::World w(s, PhysicsSettings{});
  sim::ExtractionConfig c;
  c.require_access = 0;
  return w.extract(target, support, c);
}

// The scenes. Heights are exact sums, so "as built" boxes touch without overlapping.

// Lone box on the floor.
Scene lone() { return make_scene({box(0.02, 0.2, 0.015, 0.10, 0.10, 0.03)}); }

// Stack of two: lower (0), upper (1).
Scene stack2() {
  return make_scene({box(0, 0.2, 0.015, 0.10, 0.10, 0.03),          // lower (0)
                     box(0, 0.2, 0.03 + 0.01, 0.10, 0.10, 0.02)});  // upper (1)
}

// Stack of three: bottom (0), middle (1), top (2), smaller upwards.
Scene stack3() {
  return make_scene({box(0, 0.2, 0.015, 0.12, 0.12, 0.03),           // bottom (0)
                     box(0, 0.2, 0.03 + 0.0125, 0.10, 0.10, 0.025),  // middle (1)
                     box(0, 0.2, 0.055 + 0.01, 0.08, 0.08, 0.02)});  // top (2)
}

// Bridge: A lies across the pillars B and C, which stand with a gap between them.
Scene bridge() {
  return make_scene({box(0, 0.2, 0.08 + 0.01, 0.20, 0.08, 0.02),  // A (0)
                     box(-0.05, 0.2, 0.04, 0.08, 0.10, 0.08),     // B (1)
                     box(0.05, 0.2, 0.04, 0.08, 0.10, 0.08)});    // C (2)
}

// Leaning: a board (1), 10 x 80 x 120 mm, stands on the floor tilted 15 degrees to the right,
// its top edge against the left face of a tall box T (0).
Scene leaning() {
  const double t = 15 * M_PI / 180, w = 0.01, h = 0.12;
  const double face = 0.03 - 0.04;  // T's left face
  SceneObject board = box(face - std::cos(t) * w / 2 - std::sin(t) * h / 2, 0.2,
                          std::sin(t) * w / 2 + std::cos(t) * h / 2, w, 0.08, h);
  board.pose.orientation = Quat::from_axis_angle({0, 1, 0}, t);  // top towards +x
  return make_scene({box(0.03, 0.2, 0.075, 0.08, 0.10, 0.15), board});
}

// Side by side: A (0) and B (1) touch along their side faces.
Scene side_by_side() {
  return make_scene(
      {box(-0.05, 0.2, 0.015, 0.10, 0.10, 0.03), box(0.05, 0.2, 0.015, 0.10, 0.10, 0.03)});
}

// Resting only on the support: E (0) and S (1) side by side, A (2) on S only.
Scene on_support_beside() {
  return make_scene({box(-0.05, 0.2, 0.015, 0.10, 0.10, 0.03),
                     box(0.05, 0.2, 0.015, 0.10, 0.10, 0.03),
                     box(0.05, 0.2, 0.03 + 0.01, 0.08, 0.08, 0.02)});
}

// A held plate S (1), 60 x 40 x 80 mm, stands on the floor right in front of E (0).
Scene plate_in_front() {
  return make_scene({box(0, 0.23, 0.015, 0.10, 0.10, 0.03),
                     box(0.01, 0.23 - 0.05 - 0.02, 0.04, 0.06, 0.04, 0.08)});
}

class KnownAnswer : public ::testing::TestWithParam<bool> {
 protected:
  /// The scene as built, or as the generator's settle leaves it.
  Scene prepare(const Scene& s) const { return GetParam() ? settled(s) : s; }
};

// Pulled alone, a box comes out straight and level: the cup drags it along the floor.
TEST_P(KnownAnswer, LoneBoxComesOutStraight) {
  const Scene s = prepare(lone());
  sim::World w(s, PhysicsSettings{});
  const auto r = w.extract(0, std::nullopt, sim::ExtractionConfig{});
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  const Pose& a = s.objects[0].pose;
  const Pose& b = r.target_final();
  EXPECT_NEAR(b.position.x, a.position.x, 0.0005);
  EXPECT_NEAR(b.position.z, a.position.z, 0.001);
  EXPECT_LT(rotation_between(a.orientation, b.orientation), M_PI / 180);
  SceneObject moved = s.objects[0];
  moved.pose = b;
  for (const Vec3& c : box_corners(moved)) EXPECT_LT(c.y, 0.0);
}

// Pull the bottom of two: nothing holds the upper box, static friction carries it along with
// the lower one, off its place (it leaves the shelf or drops).
TEST_P(KnownAnswer, StackPullBottomTopFalls) {
  const auto r = extract(prepare(stack2()), 0);
  expect_out(r);
  EXPECT_TRUE(collapsed(r, 1));
  const auto& m = motion(r, 1);
  EXPECT_TRUE(m.left_shelf || m.translation > 0.025);
}

// Pull the bottom of two while the rod holds the top: the top is fixed in the world.
TEST_P(KnownAnswer, StackPullBottomHoldingTopNothingMoves) {
  const auto r = extract(prepare(stack2()), 0, 1);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 1, 0.01);
}

// Pull the top of two: the lower box feels at most mu * W_top from above, the floor can hold
// it with mu * (W_top + W_lower); it stays.
TEST_P(KnownAnswer, StackPullTopBottomStays) {
  const auto r = extract(prepare(stack2()), 1);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 0);
}

// Pull the top of three: each box below feels at most mu * W_top, the contact below it can
// supply more; both stay.
TEST_P(KnownAnswer, StackOfThreePullTopOthersStay) {
  const auto r = extract(prepare(stack3()), 2);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 0);
  expect_still(r, 1);
}

// Pull the middle of three holding the top: the top is fixed; the bottom feels at most
// mu * W_middle, the floor holds it with mu * (W_middle + W_bottom).
TEST_P(KnownAnswer, StackOfThreePullMiddleHoldingTop) {
  const auto r = extract(prepare(stack3()), 1, 2);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 0);
  expect_still(r, 2, 0.01);
}

// Pull the bottom of three holding the middle: the top rests only on the held middle box.
TEST_P(KnownAnswer, StackOfThreePullBottomHoldingMiddleTopStays) {
  const auto r = extract(prepare(stack3()), 0, 1);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 2, 0.1);
}

// Pull a pillar: the bridge loses half its support and tips down on that side.
TEST_P(KnownAnswer, BridgePullPillarBridgeFalls) {
  const auto r = extract(prepare(bridge()), 1);
  expect_out(r);
  EXPECT_TRUE(collapsed(r, 0));
}

// Pull a pillar holding the bridge: the bridge is fixed, the other pillar untouched.
TEST_P(KnownAnswer, BridgePullPillarHoldingBridge) {
  const auto r = extract(prepare(bridge()), 1, 0);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 0, 0.01);
  expect_still(r, 2);
}

// Pull the bridge off: each pillar feels at most mu * W_A / 2 and the floor holds it with
// mu * (W_A / 2 + W_pillar); both stay.
TEST_P(KnownAnswer, BridgePullBridgePillarsStay) {
  const auto r = extract(prepare(bridge()), 0);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 1);
  expect_still(r, 2);
}

// Pull the box a board leans on: the board's top loses its only support and it falls over.
TEST_P(KnownAnswer, LeaningBoardFallsWhenItsSupportIsPulled) {
  const auto r = extract(prepare(leaning()), 0);
  expect_out(r);
  EXPECT_TRUE(collapsed(r, 1));
  EXPECT_GT(motion(r, 1).rotation, 30 * M_PI / 180);
}

// Pull the leaning board: it pushes on the tall box with about W_board * tan(15 deg) / 2, far
// below the tall box's floor friction mu * W_T; the tall box stays.
TEST_P(KnownAnswer, LeaningBoardPulledTallBoxStays) {
  const auto r = extract(prepare(leaning()), 1);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 0);
}

// Side by side, nothing presses the two together: no normal force, no friction; the neighbour
// stays.
TEST_P(KnownAnswer, SideBySideNeighbourStays) {
  const auto r = extract(prepare(side_by_side()), 0);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 1);
}

// A box resting only on the held support: the support is fixed in the world and the target
// slides past it, so the box on it does not move at all.
TEST_P(KnownAnswer, BoxOnHeldSupportDoesNotMove) {
  const auto r = extract(prepare(on_support_beside()), 0, 1);
  expect_out(r);
  EXPECT_TRUE(r.collapse_free());
  expect_still(r, 1, 0.001);
  expect_still(r, 2, 0.01);
}

// A held plate in front of the target: the target can only come out through it. Blocked: the
// target stays, nothing moves.
TEST_P(KnownAnswer, HeldSupportInThePullPathBlocks) {
  const Scene s = prepare(plate_in_front());
  const auto r = extract(s, 0, 1);
  EXPECT_EQ(r.blocked, sim::Blocked::by_support);
  EXPECT_FALSE(r.target_removed);
  EXPECT_STREQ(r.verdict(), "blocked");
  expect_still(r, 1, 0.001);
  // Not held, the plate is pushed out of the way by the target: it collapses.
  const auto free = extract(s, 0);
  expect_out(free);
  EXPECT_TRUE(collapsed(free, 1));
}

INSTANTIATE_TEST_SUITE_P(Physics, KnownAnswer, ::testing::Values(false, true),
                         [](const auto& info) { return info.param ? "Settled" : "AsBuilt"; });

TEST(Physics, BoxOnFloorDriftsLessThanHalfMillimetreIn2s) {
  const Scene s = make_scene({box(0.02, 0.14, 0.01, 0.10, 0.10, 0.02)});
  sim::World w(s, PhysicsSettings{});
  w.step(static_cast<int>(2.0 / PhysicsSettings{}.timestep));
  EXPECT_NEAR(w.time(), 2.0, 1e-9);
  const double drift = (w.pose(0).position - s.objects[0].pose.position).norm();
  EXPECT_LT(drift, 0.0005);
}

// The held settling (World::settle_held, the estimate at rest): a box estimated 5 mm above
// the floor has nothing under it, so gravity lowers it until the floor carries it: it ends at
// rest with its bottom on the floor (centre at half its height, within the soft contact's
// 0.5 mm) and, with no horizontal force on it, where it was across and in depth. A box leaning
// 4 degrees on nothing has no torque against gravity's once its edge touches: it ends flat.
// Released again, a scene at rest does not move (< 0.5 mm in 0.5 s).
TEST(Physics, HeldSettlingBringsAFloatingBoxToRestOnTheFloor) {
  SceneObject tilted = box(-0.10, 0.14, 0.03, 0.06, 0.06, 0.04);
  tilted.pose.orientation = Quat::from_axis_angle({0, 1, 0}, 4 * M_PI / 180);
  const Scene s = make_scene({box(0.05, 0.14, 0.015 + 0.005, 0.10, 0.10, 0.03), tilted});
  sim::World w(s, PhysicsSettings{});
  const sim::SettleReport r = w.settle_held(sim::HeldSettleConfig{});
  EXPECT_TRUE(r.at_rest);
  EXPECT_FALSE(r.left_shelf);
  const Scene rest = w.snapshot();
  const Vec3 p = rest.objects[0].pose.position;
  EXPECT_NEAR(p.z, 0.015, 0.0005);
  EXPECT_NEAR(p.x, 0.05, 0.001);
  EXPECT_NEAR(p.y, 0.14, 0.001);
  EXPECT_NEAR(rest.objects[1].pose.position.z, 0.02, 0.0005);
  EXPECT_LT(rotation_between(rest.objects[1].pose.orientation, Quat{}), 0.5 * M_PI / 180);
  sim::World again(rest, PhysicsSettings{});
  again.step(static_cast<int>(0.5 / PhysicsSettings{}.timestep));
  for (int i = 0; i < 2; ++i)
    EXPECT_LT((again.pose(i).position - rest.objects[i].pose.position).norm(), 0.0005) << i;
}

ObjectSet test_set() {
  return {"t",
          {{"A", {0.13, 0.08, 0.04}},
           {"B", {0.085, 0.16, 0.027}},
           {"C", {0.1, 0.1, 0.02}},
           {"D", {0.095, 0.12, 0.03}}}};
}

TEST(Physics, SettledPileOfSixStaysAtRest) {
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    const sim::PileResult pile = sim::make_pile(test_set(), Shelf{}, Material{}, PileConfig{},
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

// World::step writes mj_step's position stage out to check contacts; without a contact to
// drop it must be mj_step exactly.
TEST(Physics, StepEqualsMujocoStepBitForBit) {
  const sim::PileResult pile = sim::make_pile(test_set(), Shelf{}, Material{}, PileConfig{},
                                              PhysicsSettings{}, sim::PileSettleConfig{}, 11);
  Scene s = pile.scene;
  for (auto& o : s.objects) o.pose.position.z += 0.01;  // let them fall and collide again
  sim::World w(s, PhysicsSettings{});
  const sim::ModelPtr m = sim::compile_mjcf(to_mjcf(s, PhysicsSettings{}));
  const sim::DataPtr d = sim::make_data(*m);
  mj_forward(m.get(), d.get());  // as World's reset does
  for (int k = 0; k < 300; ++k) {
    w.step();
    mj_step(m.get(), d.get());
  }
  ASSERT_EQ(w.phantom_contacts(), 0);
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    const Pose p = w.pose(static_cast<int>(i));
    const double* q = d->qpos + 7 * i;
    EXPECT_EQ(p.position.x, q[0]);
    EXPECT_EQ(p.position.y, q[1]);
    EXPECT_EQ(p.position.z, q[2]);
  }
}

// A box that leaves the shelf lands on the room floor below it instead of falling forever.
// (Settled to the end: extraction.ignore_fallen 0. By default the settling stops waiting for it
// once it is wholly below the shelf floor, where it cannot come back: the same verdict.)
TEST(Physics, BoxPushedOffTheFrontStopsOnTheRoomFloor) {
  const Scene s = make_scene(
      {box(0, 0.06, 0.015, 0.10, 0.10, 0.03), box(0, 0.06, 0.03 + 0.01, 0.10, 0.10, 0.02)});
  sim::World w(s, PhysicsSettings{});
  sim::ExtractionConfig c;
  c.require_access = 0;
  c.ignore_fallen = 0;
  const auto r = w.extract(0, std::nullopt, c);
  ASSERT_EQ(r.motions.size(), 1u);
  EXPECT_TRUE(r.motions[0].left_shelf);
  EXPECT_TRUE(r.motions[0].collapsed);
  // It fell 0.3 m (PhysicsSettings::room_floor_depth) plus its height above the shelf floor,
  // not more.
  const double drop = s.objects[1].pose.position.z - r.final_poses[1].position.z;
  EXPECT_GT(drop, 0.3);
  EXPECT_LT(drop, 0.3 + 0.05);
  const auto quick = extract(s, 0);
  EXPECT_EQ(quick.collapsed, r.collapsed);
  EXPECT_TRUE(quick.motions[0].left_shelf);
  EXPECT_LT(quick.sim_time, r.sim_time);
}

TEST(Physics, ExtractionIsRepeatableAndLeavesTheWorldUnchanged) {
  const Scene s = settled(bridge());
  sim::World w(s, PhysicsSettings{});
  const auto a = w.extract(1, std::nullopt, sim::ExtractionConfig{});
  const auto b = w.extract(2, 0, sim::ExtractionConfig{});
  const auto c = w.extract(1, std::nullopt, sim::ExtractionConfig{});
  ASSERT_EQ(a.motions.size(), c.motions.size());
  for (std::size_t i = 0; i < a.motions.size(); ++i)
    EXPECT_EQ(a.motions[i].translation, c.motions[i].translation);
  EXPECT_EQ(a.collapsed, c.collapsed);
  EXPECT_TRUE(b.target_removed);
}

// The cup's force limit: set below the floor friction of the lone box (mu * W = 0.9 * 0.3 g *
// 9.81 m/s^2 = 2.6 mN), the cup cannot drag it and lets go; the target stays in the shelf.
TEST(Physics, CupLetsGoAboveItsForceLimit) {
  sim::World w(lone(), PhysicsSettings{});
  sim::ExtractionConfig c;
  c.cup_max_force = 0.001;  // N
  const auto r = w.extract(0, std::nullopt, c);
  EXPECT_EQ(r.blocked, sim::Blocked::grip_lost);
  EXPECT_FALSE(r.target_removed);
  EXPECT_GT(r.cup_peak_force, 0.001);
}

// Tool access (sim/access.hpp): pure geometry of the true scene, so each answer follows from the
// boxes' sizes and where they stand. Cup 15 mm, rod 10 mm, the defaults.

// A disk of 15 mm does not fit on a 12 mm high front face; on a 30 mm face it fits, and the cup
// takes the face's centre (nothing is in the way).
TEST(Access, CupOnAFaceTooSmallForIt) {
  const sim::ToolConfig tools;
  const auto low =
      sim::tool_access(make_scene({box(0, 0.2, 0.006, 0.10, 0.10, 0.012)}), 0, std::nullopt, tools);
  EXPECT_FALSE(low.reachable);
  EXPECT_EQ(low.tool, sim::Tool::cup);
  EXPECT_NE(low.reason.find("cannot hold the 15 mm cup"), std::string::npos) << low.reason;
  EXPECT_EQ(low.why().rfind("cup: ", 0), 0u);
  const auto ok = sim::tool_access(lone(), 0, std::nullopt, tools);
  ASSERT_TRUE(ok.reachable) << ok.why();
  ASSERT_TRUE(ok.cup);
  EXPECT_NEAR(ok.cup->point.x, 0.02, 1e-9);   // lone(): centre x 0.02,
  EXPECT_NEAR(ok.cup->point.y, 0.15, 1e-9);   // front face at 0.2 - 0.05,
  EXPECT_NEAR(ok.cup->point.z, 0.015, 1e-9);  // half of 30 mm high
  EXPECT_EQ(ok.cup->direction.y, -1);
  // The extraction with a cup that cannot reach is not simulated: verdict "unreachable", nothing
  // moves. Without require_access the physics runs all the same (the dataset's labels).
  sim::World w(make_scene({box(0, 0.2, 0.006, 0.10, 0.10, 0.012)}), PhysicsSettings{});
  sim::ExtractionConfig c;
  const auto judged = w.extract(0, std::nullopt, c);
  EXPECT_STREQ(judged.verdict(), "unreachable");
  EXPECT_FALSE(judged.simulated);
  EXPECT_FALSE(judged.success());
  c.require_access = 0;
  const auto physics = w.extract(0, std::nullopt, c);
  EXPECT_TRUE(physics.simulated);
  EXPECT_TRUE(physics.target_removed);
  EXPECT_FALSE(physics.access.reachable);
}

// E (0) stands behind a wider box F (1) that covers its whole front face: no straight path
// along the pull axis reaches it. F narrower, with 25 mm of E's face free beside it: the cup
// goes past F and seals beside it.
TEST(Access, AFaceHiddenBehindABoxInFront) {
  const SceneObject e = box(0, 0.2, 0.015, 0.10, 0.10, 0.03);
  const auto hidden = sim::tool_access(make_scene({e, box(0, 0.13, 0.025, 0.12, 0.04, 0.05)}), 0,
                                       std::nullopt, sim::ToolConfig{});
  EXPECT_FALSE(hidden.reachable);
  EXPECT_EQ(hidden.tool, sim::Tool::cup);
  EXPECT_NE(hidden.reason.find("object 1 is in the way"), std::string::npos) << hidden.reason;
  // F spans x in [-0.025, 0.05]; E's face [-0.05, 0.05]: 25 mm free on the left.
  const auto beside = sim::tool_access(make_scene({e, box(0.0125, 0.13, 0.025, 0.075, 0.04, 0.05)}),
                                       0, std::nullopt, sim::ToolConfig{});
  ASSERT_TRUE(beside.reachable) << beside.why();
  // The cup's edge left of F (touching is allowed: ToolConfig::tolerance, 0.5 mm).
  EXPECT_LE(beside.cup->point.x + 0.0075, -0.025 + 0.0005 + 1e-9);
  EXPECT_GE(beside.cup->point.x - 0.0075, -0.05 - 1e-9);  // and on E's face
}

// The rod on a support whose whole top face carries another box (stack2: the upper box has the
// lower's footprint): no patch on top is free. The rod then presses the front face if allowed,
// else it cannot hold the support. The upper box's own top is free: reachable there.
TEST(Access, RodWithABoxOnItsSupportsTopFace) {
  Scene s = stack2();
  s.objects.push_back(box(0.12, 0.2, 0.015, 0.10, 0.10, 0.03));  // the target (2), beside
  sim::ToolConfig top_only;
  top_only.rod_front_face = 0;
  const auto covered = sim::tool_access(s, 2, 0, top_only);
  EXPECT_FALSE(covered.reachable);
  EXPECT_EQ(covered.tool, sim::Tool::rod);
  EXPECT_NE(covered.reason.find("object 1 is in the way of the support's top face"),
            std::string::npos)
      << covered.reason;
  const auto front = sim::tool_access(s, 2, 0, sim::ToolConfig{});
  ASSERT_TRUE(front.reachable) << front.why();
  EXPECT_EQ(front.rod->face, "front");
  EXPECT_NEAR(front.rod->point.y, 0.15, 1e-9);
  const auto upper = sim::tool_access(s, 2, 1, top_only);
  ASSERT_TRUE(upper.reachable) << upper.why();
  EXPECT_EQ(upper.rod->face, "top");
  EXPECT_NEAR(upper.rod->point.z, 0.05, 1e-9);
}

// The rod slides in 1 mm above the support's top face and is 10 mm thick: under a top board
// 5 mm above the support it cannot pass; 20 mm above, it can.
TEST(Access, RodPathBlockedByTheShelfsTopBoard) {
  sim::ToolConfig top_only;
  top_only.rod_front_face = 0;
  for (const double gap : {0.005, 0.020}) {
    Scene s = make_scene({box(-0.06, 0.2, 0.015, 0.10, 0.10, 0.03),
                          box(0.06, 0.2, (0.1 - gap) / 2, 0.10, 0.10, 0.1 - gap)});
    s.shelf.height = 0.1;
    const auto a = sim::tool_access(s, 0, 1, top_only);
    if (gap < 0.011) {
      EXPECT_FALSE(a.reachable);
      EXPECT_EQ(a.tool, sim::Tool::rod);
      EXPECT_NE(a.reason.find("the shelf's top board"), std::string::npos) << a.reason;
    } else {
      EXPECT_TRUE(a.reachable) << a.why();
    }
  }
}

// The two tools' paths may not cross. E (0), 40 mm high, with a 10 mm high support S (1), 20 mm
// wide, right in front of its face's middle: the rod slides over S at 11-21 mm height and x
// within 10 mm of the middle, so the cup, 15 mm across, must seal above 28.5 mm or beside the
// rod's path; it does (E's face is 100 x 40 mm, room enough). (With the front face allowed the
// rod may instead push S's 10 mm high front, below the cup: also reachable.)
TEST(Access, BothToolsReachPastEachOther) {
  const Scene s =
      make_scene({box(0, 0.2, 0.02, 0.10, 0.10, 0.04), box(0, 0.13, 0.005, 0.02, 0.04, 0.01)});
  sim::ToolConfig top_only;
  top_only.rod_front_face = 0;
  const auto a = sim::tool_access(s, 0, 1, top_only);
  ASSERT_TRUE(a.reachable) << a.why();
  EXPECT_EQ(a.rod->face, "top");
  const double touch = top_only.tolerance;  // paths may touch by this much
  const bool above = a.cup->point.z - 0.0075 >= 0.021 - touch - 1e-9;
  const bool beside = std::abs(a.cup->point.x - a.rod->point.x) >= 0.0125 - touch - 1e-9;
  EXPECT_TRUE(above || beside) << "cup at x " << a.cup->point.x << " z " << a.cup->point.z;
  EXPECT_TRUE(sim::tool_access(s, 0, 1, sim::ToolConfig{}).reachable);
  // A support whose whole top is under a box (nothing reachable on top) and with the front
  // face disallowed: the rod cannot hold it at all, whatever the cup does.
  Scene covered = s;
  covered.objects.push_back(box(0, 0.13, 0.015, 0.02, 0.04, 0.01));  // on S (2)
  const auto no = sim::tool_access(covered, 0, 1, top_only);
  EXPECT_FALSE(no.reachable);
  EXPECT_EQ(no.tool, sim::Tool::rod);
}

// Box geometry: overlaps of axis-aligned boxes are known in closed form.
TEST(BoxGeometry, PenetrationOfAlignedAndTiltedBoxes) {
  const OrientedBox a = oriented_box(box(0, 0, 0, 0.1, 0.1, 0.1));
  EXPECT_NEAR(penetration_depth(a, oriented_box(box(0.09, 0, 0, 0.1, 0.1, 0.1))), 0.01, 1e-12);
  EXPECT_NEAR(penetration_depth(a, oriented_box(box(0.12, 0, 0, 0.1, 0.1, 0.1))), -0.02, 1e-12);
  // A cube turned 45 degrees about z, its edge 1 mm into a's +x face: the deepest point is
  // the edge, 0.001 deep along x.
  SceneObject turned = box(0.05 + 0.05 * std::sqrt(2.0) - 0.001, 0, 0, 0.1, 0.1, 0.1);
  turned.pose.orientation = Quat::from_axis_angle({0, 0, 1}, M_PI / 4);
  EXPECT_NEAR(penetration_depth(a, oriented_box(turned)), 0.001, 1e-9);
  // Swept: a box 50 mm behind a plate of 20 mm goes through it when moved 100 mm.
  const OrientedBox plate = oriented_box(box(0, -0.085, 0, 0.1, 0.02, 0.1));
  // (when it holds the plate in its middle, the plate must move 60 mm along y to get out)
  EXPECT_NEAR(swept_penetration(a, plate, {0, -1, 0}, 0.1), 0.06, 1e-9);
  EXPECT_LT(swept_penetration(a, plate, {0, -1, 0}, 0.02), 0.0);
}

// A replay (ExtractionConfig::record_hz) of a pull whose answer is known: pulling pillar B out
// from under the bridge A leaves A half unsupported, and it tips down on that side (as
// KnownAnswer.BridgePullPillarBridgeFalls): the replay's last frame puts A below its start.
// The frames start at the scene's poses, come at the rate asked, end at the result's final
// poses, and recording changes no verdict.
TEST(Replay, APulledPillarsBridgeEndsBelowItsStartInTheLastFrame) {
  const Scene s = bridge();
  sim::ExtractionConfig c;
  const auto plain = sim::World(s, PhysicsSettings{}).extract(1, std::nullopt, c);
  c.record_hz = 30;
  const auto r = sim::World(s, PhysicsSettings{}).extract(1, std::nullopt, c);
  EXPECT_EQ(r.collapsed, plain.collapsed);
  ASSERT_GE(r.trajectory.frames.size(), 2u);
  EXPECT_EQ(r.trajectory.hz, 30);
  // One frame per 1/30 s of simulated time, plus the start and the end.
  EXPECT_NEAR(double(r.trajectory.frames.size()), r.sim_time * 30 + 1, 1.5);
  const auto& first = r.trajectory.frames.front();
  const auto& last = r.trajectory.frames.back();
  ASSERT_EQ(first.size(), s.objects.size());
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    EXPECT_NEAR((first[i].position - s.objects[i].pose.position).norm(), 0, 1e-4) << i;
    EXPECT_NEAR((last[i].position - r.final_poses[i].position).norm(), 0, 1e-9) << i;
  }
  EXPECT_TRUE(collapsed(r, 0));
  EXPECT_LT(last[0].position.z, s.objects[0].pose.position.z - 0.005);
}

}  // namespace
}  // namespace shelfpick
