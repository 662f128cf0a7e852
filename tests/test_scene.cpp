#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <set>

#include "common/error.hpp"
#include "scene/mjcf.hpp"
#include "scene/spawn.hpp"
#include "sim/model.hpp"
#include "sim/pile.hpp"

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

namespace shelfpick {
namespace {

/// The box axis (0, 1, 2) that points most nearly up, and its angle from the vertical (deg).
std::pair<int, double> up_axis(const SceneObject& o) {
  const Vec3 axes[3] = {o.pose.orientation.rotate({1, 0, 0}), o.pose.orientation.rotate({0, 1, 0}),
                        o.pose.orientation.rotate({0, 0, 1})};
  int best = 0;
  for (int k = 1; k < 3; ++k)
    if (std::abs(axes[k].z) > std::abs(axes[best].z)) best = k;
  return {best, std::acos(std::min(1.0, std::abs(axes[best].z))) * 180 / M_PI};
}

double dim(const Vec3& v, int k) { return k == 0 ? v.x : k == 1 ? v.y : v.z; }

/// The box's extent along its up axis ranks `rank` (0 smallest, 2 largest) among its sizes.
int up_rank(const SceneObject& o) {
  const int k = up_axis(o).first;
  int rank = 0;
  for (int j = 0; j < 3; ++j)
    if (j != k && dim(o.size, j) < dim(o.size, k) - 1e-12) ++rank;
  return rank;
}

std::vector<Scene> spawn_many(const std::string& style, int n, const char* set = "various.json") {
  const ObjectSet objects = load_object_set(kConfigs / set);
  PileConfig pc;
  pc.style = style;
  pc.num_objects = 6;
  std::vector<Scene> out;
  for (int seed = 0; seed < n; ++seed) {
    Rng rng(1000 + seed);
    out.push_back(spawn_pile(objects, Shelf{}, Material{}, pc, rng));
  }
  return out;
}

TEST(PileStyles, EveryStyleStaysInsideTheShelfAndIsDeterministic) {
  for (const char* style : kPileStyles) {
    const std::vector<Scene> a = spawn_many(style, 10), b = spawn_many(style, 10);
    for (std::size_t s = 0; s < a.size(); ++s) {
      EXPECT_EQ(a[s].style, style);
      ASSERT_EQ(a[s].objects.size(), b[s].objects.size());
      EXPECT_GE(a[s].objects.size(), 1u) << style;
      for (std::size_t i = 0; i < a[s].objects.size(); ++i) {
        EXPECT_TRUE(a[s].objects[i].pose == b[s].objects[i].pose) << style;
        for (const Vec3& c : box_corners(a[s].objects[i]))
          EXPECT_TRUE(Shelf{}.contains(c.x, c.y, c.z, 1e-9)) << style << " scene " << s;
      }
    }
  }
}

TEST(PileStyles, NoTwoDroppedBoxesOverlap) {
  // The dropped styles place each box above whatever lies under its footprint, so no two
  // boxes' bounding boxes may intersect at spawn (a simulator would push them apart violently).
  for (const char* style : {"upright", "leaning", "books", "mixed"})
    for (const Scene& s : spawn_many(style, 10))
      for (std::size_t i = 0; i < s.objects.size(); ++i)
        for (std::size_t j = 0; j < i; ++j) {
          Vec3 lo[2], hi[2];
          for (int k = 0; k < 2; ++k) {
            lo[k] = {1e9, 1e9, 1e9}, hi[k] = {-1e9, -1e9, -1e9};
            for (const Vec3& c : box_corners(s.objects[k ? j : i])) {
              lo[k] = {std::min(lo[k].x, c.x), std::min(lo[k].y, c.y), std::min(lo[k].z, c.z)};
              hi[k] = {std::max(hi[k].x, c.x), std::max(hi[k].y, c.y), std::max(hi[k].z, c.z)};
            }
          }
          const bool apart = hi[0].x <= lo[1].x + 1e-9 || hi[1].x <= lo[0].x + 1e-9 ||
                             hi[0].y <= lo[1].y + 1e-9 || hi[1].y <= lo[0].y + 1e-9 ||
                             hi[0].z <= lo[1].z + 1e-9 || hi[1].z <= lo[0].z + 1e-9;
          EXPECT_TRUE(apart) << style << ": boxes " << i << " and " << j;
        }
}

TEST(PileStyles, FlatLiesOnTheLargestFaceUprightStandsOnASmallerOne) {
  for (const Scene& s : spawn_many("flat", 10))
    for (const auto& o : s.objects) EXPECT_EQ(up_rank(o), 0);
  int middle = 0, smallest = 0;
  for (const Scene& s : spawn_many("upright", 20))
    for (const auto& o : s.objects) {
      EXPECT_LT(up_axis(o).second, 1e-4);  // upright at spawn (degrees; rounding only)
      EXPECT_GE(up_rank(o), 1);
      (up_rank(o) == 1 ? middle : smallest)++;
    }
  EXPECT_GT(middle, 0);  // both faces occur (upright_middle_fraction 0.3)
  EXPECT_GT(smallest, middle);
}

TEST(PileStyles, LeaningBoxesTiltWithinTheConfiguredRange) {
  const PileConfig pc;
  for (const Scene& s : spawn_many("leaning", 10))
    for (const auto& o : s.objects) {
      const double tilt = up_axis(o).second;
      EXPECT_GE(tilt, pc.lean_min_deg - 1e-6);
      EXPECT_LE(tilt, pc.lean_max_deg + 1e-6);
      EXPECT_GE(up_rank(o), 1);
    }
}

TEST(PileStyles, BooksStandInOneRowThinSideAcrossAtTheBack) {
  const PileConfig pc;
  for (const Scene& s : spawn_many("books", 10, "same.json")) {
    ASSERT_GE(s.objects.size(), 2u);
    std::vector<double> xs;
    for (std::size_t i = 0; i < s.objects.size(); ++i) {
      const auto& o = s.objects[i];
      double y_max = -1, x_lo = 1e9, x_hi = -1e9, y_lo = 1e9;
      for (const Vec3& c : box_corners(o)) {
        y_max = std::max(y_max, c.y), y_lo = std::min(y_lo, c.y);
        x_lo = std::min(x_lo, c.x), x_hi = std::max(x_hi, c.x);
      }
      EXPECT_NEAR(y_max, Shelf{}.depth - pc.wall_margin, 1e-9);  // against the back wall
      const bool leaning_last = i + 1 == s.objects.size() && up_axis(o).second > 1;
      if (!leaning_last) {
        EXPECT_LT(up_axis(o).second, 1e-4);
        EXPECT_LT(x_hi - x_lo, y_max - y_lo + 1e-9);  // the thin side faces across
      }
      xs.push_back(o.pose.position.x);
    }
    // one row: centres strictly ordered across the shelf (from the left or the right wall)
    const bool rising = xs[1] > xs[0];
    for (std::size_t i = 1; i < xs.size(); ++i) EXPECT_EQ(xs[i] > xs[i - 1], rising);
  }
}

TEST(PileStyles, BoxCountIsDrawnFromTheRange) {
  const ObjectSet objects = load_object_set(kConfigs / "same.json");
  PileConfig pc;
  pc.num_objects = 7;
  pc.min_objects = 3;
  std::set<std::size_t> seen;
  for (int seed = 0; seed < 60; ++seed) {
    Rng rng(seed);
    const Scene s = spawn_pile(objects, Shelf{}, Material{}, pc, rng);
    EXPECT_GE(s.objects.size(), 3u);
    EXPECT_LE(s.objects.size(), 7u);
    seen.insert(s.objects.size());
  }
  EXPECT_EQ(seen.size(), 5u);  // every count 3..7 occurs in 60 piles
}

TEST(PileStyles, SettledPilesKeepTheirStyle) {
  // After the physics settles them: most boxes of upright and books piles still stand (up axis
  // within 10 degrees of vertical, on a smaller face); some box of a leaning pile still leans
  // (tilted 3 to 60 degrees). A box only topples when its centre of mass passes its edge.
  const ObjectSet objects = load_object_set(kConfigs / "various.json");
  for (const char* style : {"upright", "books", "leaning"}) {
    PileConfig pc;
    pc.style = style;
    pc.num_objects = 5;
    int standing = 0, leaning = 0, total = 0;
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      const sim::PileResult p = sim::make_pile(objects, Shelf{}, Material{}, pc, PhysicsSettings{},
                                               sim::PileSettleConfig{}, seed);
      EXPECT_EQ(p.scene.style, style);
      for (const auto& o : p.scene.objects) {
        const auto [axis, tilt] = up_axis(o);
        ++total;
        standing += tilt < 10 && up_rank(o) >= 1;
        leaning += tilt > 3 && tilt < 60;
        (void)axis;
      }
    }
    if (std::string(style) == "leaning")
      EXPECT_GT(leaning, 0) << style;
    else
      EXPECT_GT(standing, total / 2) << style << ": " << standing << " of " << total;
  }
}

TEST(PileStyles, BadStyleSettingsAreRefused) {
  const ObjectSet ok{"ok", {{"c", {0.1, 0.1, 0.02}}}};
  PileConfig bad;
  bad.style = "tower";
  EXPECT_THROW(check_pile_fits(ok, Shelf{}, bad, "set"), Error);
  PileConfig range;
  range.min_objects = 9;  // more than num_objects (6)
  EXPECT_THROW(check_pile_fits(ok, Shelf{}, range, "set"), Error);
  PileConfig lean;
  lean.lean_min_deg = 30, lean.lean_max_deg = 20;
  EXPECT_THROW(check_pile_fits(ok, Shelf{}, lean, "set"), Error);
  const ObjectSet tall{"tall", {{"t", {0.1, 0.25, 0.02}}}};  // 250 mm standing
  Shelf low;
  low.height = 0.2;
  EXPECT_NO_THROW(check_pile_fits(tall, low, PileConfig{}, "set"));  // flat: 6 x 30 mm
  PileConfig up;
  up.style = "upright";
  EXPECT_THROW(check_pile_fits(tall, low, up, "set"), Error);
}

}  // namespace
}  // namespace shelfpick
