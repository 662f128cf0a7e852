#include <gtest/gtest.h>

#include <filesystem>

#include "common/error.hpp"
#include "scene/mjcf.hpp"
#include "scene/spawn.hpp"
#include "sim/model.hpp"

namespace shelfpick {
namespace {

const std::filesystem::path kConfigs =
    std::filesystem::path(SHELFPICK_SOURCE_DIR) / "configs/objects";

std::vector<std::array<long, 3>> sizes_mm(const ObjectSet& s) {
  std::vector<std::array<long, 3>> out;
  for (const auto& b : s.boxes)
    out.push_back(
        {std::lround(b.size.x * 1000), std::lround(b.size.y * 1000), std::lround(b.size.z * 1000)});
  return out;
}

TEST(ObjectSets, ShippedSetsHoldThePapersSizes) {
  const auto same = sizes_mm(load_object_set(kConfigs / "same.json"));
  ASSERT_EQ(same.size(), 1u);
  EXPECT_EQ(same[0], (std::array<long, 3>{100, 100, 20}));
  const auto various = sizes_mm(load_object_set(kConfigs / "various.json"));
  const std::vector<std::array<long, 3>> paper = {
      {130, 80, 40}, {85, 160, 27}, {100, 100, 20}, {95, 120, 30}};
  EXPECT_EQ(various, paper);
  const auto novel = sizes_mm(load_object_set(kConfigs / "novel.json"));
  EXPECT_GE(novel.size(), 4u);
  for (const auto& n : novel) {
    EXPECT_EQ(std::count(paper.begin(), paper.end(), n), 0);
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(n[k] >= 20 && n[k] <= 160);
  }
}

TEST(ObjectSets, BadFilesAreRejected) {
  EXPECT_THROW(object_set_from_json(Json::parse(R"({"name":"x","boxes":[]})"), "f"), Error);
  EXPECT_THROW(object_set_from_json(Json::parse(R"({"name":"x","boxes":[{"size":[1,0,2]}]})"), "f"),
               Error);
  EXPECT_THROW(object_set_from_json(Json::parse(R"({"name":"x","boxes":[{"size":[1,2]}]})"), "f"),
               Error);
  EXPECT_THROW(load_object_set("/nonexistent/set.json"), Error);
}

Scene sample_scene() {
  const ObjectSet set = load_object_set(kConfigs / "various.json");
  Rng rng(3);
  return spawn_pile(set, Shelf{}, Material{}, PileConfig{}, rng);
}

TEST(SceneFile, RoundTripIsExact) {
  const Scene s = sample_scene();
  const auto path = std::filesystem::temp_directory_path() / "shelfpick_scene_rt.json";
  save_scene(s, path);
  const Scene t = load_scene(path);
  ASSERT_EQ(t.objects.size(), s.objects.size());
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    EXPECT_TRUE(t.objects[i].pose == s.objects[i].pose);
    EXPECT_TRUE(t.objects[i].size == s.objects[i].size);
  }
  EXPECT_EQ(t.shelf.width, s.shelf.width);
  EXPECT_EQ(t.material.static_friction, s.material.static_friction);
  std::filesystem::remove(path);
}

TEST(Spawn, ObjectsInsideShelfAtEvenHeightsAndDeterministic) {
  const ObjectSet set = load_object_set(kConfigs / "various.json");
  PileConfig pc;
  Rng a(9), b(9);
  const Scene s = spawn_pile(set, Shelf{}, Material{}, pc, a);
  const Scene t = spawn_pile(set, Shelf{}, Material{}, pc, b);
  ASSERT_EQ(s.objects.size(), 6u);
  const double interval = drop_interval(set, pc);
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    EXPECT_TRUE(s.objects[i].pose == t.objects[i].pose);
    for (const Vec3& c : box_corners(s.objects[i])) EXPECT_TRUE(Shelf{}.contains(c.x, c.y, c.z));
    if (i > 0) {
      EXPECT_NEAR(s.objects[i].pose.position.z - s.objects[i - 1].pose.position.z, interval, 1e-12);
    }
  }
}

TEST(Spawn, FitChecks) {
  ObjectSet big{"big", {{"huge", {0.4, 0.1, 0.1}}}};
  EXPECT_THROW(check_pile_fits(big, Shelf{}, PileConfig{}, "set"), Error);
  ObjectSet ok{"ok", {{"c", {0.1, 0.1, 0.02}}}};
  PileConfig many;
  many.num_objects = 40;
  EXPECT_THROW(check_pile_fits(ok, Shelf{}, many, "set"), Error);
  PileConfig zero;
  zero.num_objects = 0;
  EXPECT_THROW(check_pile_fits(ok, Shelf{}, zero, "set"), Error);
  EXPECT_NO_THROW(check_pile_fits(ok, Shelf{}, PileConfig{}, "set"));
}

TEST(Mjcf, CompilesWithTheSceneGeometry) {
  const Scene s = sample_scene();
  const sim::ModelPtr m = sim::compile_mjcf(to_mjcf(s, PhysicsSettings{}));
  EXPECT_EQ(m->nbody, 1 + static_cast<int>(s.objects.size()));
  // 4 shelf panels, the room floor, one geom per object.
  EXPECT_EQ(m->ngeom, 5 + static_cast<int>(s.objects.size()));
  EXPECT_DOUBLE_EQ(m->opt.timestep, PhysicsSettings{}.timestep);
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    const int b = mj_name2id(m.get(), mjOBJ_BODY, object_name(static_cast<int>(i)).c_str());
    ASSERT_GE(b, 0);
    EXPECT_NEAR(m->body_pos[3 * b + 2], s.objects[i].pose.position.z, 1e-12);
    const int g = mj_name2id(m.get(), mjOBJ_GEOM, object_name(static_cast<int>(i)).c_str());
    EXPECT_NEAR(m->geom_size[3 * g] * 2, s.objects[i].size.x, 1e-12);
    // Mass from the paper's density (1 kg/m^3) and the box volume.
    const Vec3& z = s.objects[i].size;
    EXPECT_NEAR(m->body_mass[b], 1.0 * z.x * z.y * z.z, 1e-12);
  }
  EXPECT_THROW(sim::compile_mjcf("<mujoco><bogus/></mujoco>"), Error);
}

TEST(Mjcf, RestitutionMapsToDampingRatio) {
  // e = exp(-zeta pi / sqrt(1 - zeta^2)) for a damped oscillator: check by substitution.
  for (double e : {0.05, 0.1, 0.5}) {
    const double z = dampratio_for_restitution(e);
    EXPECT_NEAR(std::exp(-z * M_PI / std::sqrt(1 - z * z)), e, 1e-12);
  }
  EXPECT_DOUBLE_EQ(dampratio_for_restitution(0), 1.0);
}

}  // namespace
}  // namespace shelfpick
