#include "dataset/config.hpp"

#include "common/error.hpp"
#include "common/json_util.hpp"

namespace shelfpick {

namespace {

// Each settings struct lists its fields once, with the physical range a value must lie in
// (docs/physics.md, "Ranges"); the same list writes JSON, reads it and checks values set by
// flags. The ranges keep every simulated-time loop bounded: no pull slower than 1 cm/s, no
// settle longer than 2 min of simulated time (100 piles at most per seed), no shelf larger
// than 5 m.
template <class V>
void fields(Shelf& s, V&& v) {
  v("width_m", s.width, 0.05, 5), v("depth_m", s.depth, 0.05, 5), v("height_m", s.height, 0.05, 5),
      v("wall_m", s.wall, 0.001, 0.5);
}
template <class V>
void fields(Material& m, V&& v) {
  v("static_friction", m.static_friction, 1e-3, 5),
      v("dynamic_friction", m.dynamic_friction, 1e-3, 5), v("restitution", m.restitution, 0, 0.99),
      v("density_kg_m3", m.density, 1, 50000);
}
template <class V>
void fields(PileConfig& p, V&& v) {
  v("style", p.style), v("num_objects", p.num_objects, 1, 100),
      v("min_objects", p.min_objects, 0, 100), v("yaw_range_deg", p.yaw_range_deg, 0, 180),
      v("tilt_range_deg", p.tilt_range_deg, 0, 90), v("wall_margin_m", p.wall_margin, 0, 1),
      v("drop_gap_m", p.drop_gap, 0, 1), v("max_overlap", p.max_overlap, 0, 1),
      v("placement_tries", p.placement_tries, 1, 100000), v("depth_spread_m", p.depth_spread, 0, 5),
      v("lean_min_deg", p.lean_min_deg, 0, 89), v("lean_max_deg", p.lean_max_deg, 0, 89),
      v("upright_middle_fraction", p.upright_middle_fraction, 0, 1);
}
template <class V>
void fields(PhysicsSettings& p, V&& v) {
  v("timestep_s", p.timestep, 1e-5, 0.01), v("solver", p.solver), v("cone", p.cone),
      v("iterations", p.iterations, 1, 10000), v("tolerance", p.tolerance, 0, 1),
      v("noslip_iterations", p.noslip_iterations, 0, 10000),
      v("contact_timeconst_s", p.contact_timeconst, 2e-5, 1),
      v("contact_dampratio", p.contact_dampratio, -1, 100),
      v("solimp_dmin", p.solimp_dmin, 1e-4, 0.9999), v("solimp_dmax", p.solimp_dmax, 1e-4, 0.9999),
      v("solimp_width_m", p.solimp_width, 1e-6, 1), v("gravity_m_s2", p.gravity, 0.1, 100),
      v("room_floor_depth_m", p.room_floor_depth, 0.01, 10);
}
template <class V>
void fields(sim::RestCriteria& r, V&& v) {
  v("linear_speed_m_s", r.linear_speed, 0, 10), v("angular_speed_rad_s", r.angular_speed, 0, 100),
      v("hold_time_s", r.hold_time, 0, 60);
}
template <class V>
void fields(sim::PileSettleConfig& s, V&& v) {
  fields(s.rest, v), v("max_time_s", s.max_time, 1e-3, 120),
      v("max_attempts", s.max_attempts, 1, 100);
}
template <class V>
void fields(sim::ExtractionConfig& e, V&& v) {
  v("pull_speed_m_s", e.pull_speed, 0.01, 2), v("ramp_time_s", e.ramp_time, 0, 10),
      v("clearance_m", e.clearance, 0, 1), v("settle_time_s", e.settle_time, 0, 60),
      v("rest_linear_speed_m_s", e.rest.linear_speed, 0, 10),
      v("rest_angular_speed_rad_s", e.rest.angular_speed, 0, 100),
      v("rest_hold_time_s", e.rest.hold_time, 0, 60),
      v("collapse_translation_m", e.collapse_translation, 1e-4, 5),
      v("collapse_rotation_deg", e.collapse_rotation_deg, 0.01, 180),
      v("cup_sag_m", e.cup_sag, 1e-6, 1), v("cup_lateral_hz", e.cup_lateral_hz, 0.01, 1000),
      v("cup_max_force_n", e.cup_max_force, 1e-3, 1e5), v("block_depth_m", e.block_depth, 0, 1),
      v("arm_inertia_factor", e.arm_inertia_factor, 1, 1e8),
      v("stop_when_clear", e.stop_when_clear, 0, 2), v("clear_margin_m", e.clear_margin, 0, 1),
      v("ignore_fallen", e.ignore_fallen, 0, 1),
      v("cup_diameter_m", e.tools.cup_diameter, 0.001, 0.5),
      v("cup_length_m", e.tools.cup_length, 0, 2),
      v("rod_diameter_m", e.tools.rod_diameter, 0.001, 0.5),
      v("tool_max_face_tilt_deg", e.tools.max_face_tilt_deg, 0, 89),
      v("rod_front_face", e.tools.rod_front_face, 0, 1), v("rod_gap_m", e.tools.rod_gap, 0, 0.1),
      v("tool_tolerance_m", e.tools.tolerance, 0, 0.01),
      v("tool_patch_step_m", e.tools.patch_step, 1e-4, 0.05),
      v("require_access", e.require_access, 0, 1);
}

struct Writer {
  Json& j;
  template <class T>
  void operator()(const char* key, const T& value, double = 0, double = 0) const {
    j[key] = value;
  }
};

struct Reader {
  const JsonReader& r;
  void operator()(const char* key, double& value, double lo, double hi) const {
    value = r.number_in(key, value, lo, hi);
  }
  void operator()(const char* key, int& value, double lo, double hi) const {
    value = r.int_in(key, value, static_cast<long long>(lo), static_cast<long long>(hi));
  }
  void operator()(const char* key, std::string& value) const { value = r.string(key, value); }
};

/// Checks values that flags may have set (the readers check what files hold).
struct Checker {
  std::string section;
  template <class T>
  void operator()(const char* key, const T& value, double lo, double hi) const {
    if (!(value >= lo && value <= hi))
      throw Error("config: " + section + "." + key + " must be in [" + number_text(lo) + ", " +
                  number_text(hi) + "], got " + number_text(static_cast<double>(value)));
  }
  void operator()(const char*, const std::string&) const {}
};

/// Collects the ranges (settings_ranges).
struct Ranger {
  std::string section;
  std::vector<SettingRange>& out;
  template <class T>
  void operator()(const char* key, const T&, double lo, double hi) const {
    out.push_back({section + "." + key, lo, hi});
  }
  void operator()(const char*, const std::string&) const {}
};

template <class T>
Json section_json(T& t) {
  Json j = Json::object();
  fields(t, Writer{j});
  return j;
}

template <class T>
void read_section(T& t, const JsonReader& parent, const char* key) {
  const JsonReader r = parent.child(key);
  fields(t, Reader{r});
  r.finish();
}

void require(bool ok, const std::string& what) {
  if (!ok) throw Error("config: " + what);
}

}  // namespace

Json settings_to_json(const GeneratorConfig& c0) {
  GeneratorConfig c = c0;  // the field lists take non-const references
  Json j = {{"shelf", section_json(c.shelf)},
            {"material", section_json(c.material)},
            {"pile", section_json(c.pile)},
            {"physics", section_json(c.physics)},
            {"settle", section_json(c.settle)},
            {"extraction", section_json(c.extraction)},
            {"camera", to_json(c.camera)},
            {"labels",
             {{"min_visible_fraction", c.min_visible_fraction},
              {"samples_per_scene", c.samples_per_scene}}},
            {"noise", to_string(c.noise)}};
  if (c.random_set_probability > 0)  // absent when off, so older dataset folders still resume
    j["random_sets"] = {
        {"probability", c.random_set_probability},
        {"min_m", {c.random_box_min_m.x, c.random_box_min_m.y, c.random_box_min_m.z}},
        {"max_m", {c.random_box_max_m.x, c.random_box_max_m.y, c.random_box_max_m.z}}};
  return j;
}

Json to_json(const GeneratorConfig& c) {
  Json j = settings_to_json(c);
  j["format"] = "shelfpick-dataset";
  j["version"] = 1;
  j["objects"] = to_json(c.objects);
  j["seed"] = c.seed;
  j["scenes"] = c.scenes;
  j["shard"] = c.shard;
  j["num_shards"] = c.num_shards;
  return j;
}

void apply_settings(GeneratorConfig& c, const Json& settings, const std::string& context) {
  const JsonReader r(settings, context);
  read_section(c.shelf, r, "shelf");
  read_section(c.material, r, "material");
  read_section(c.pile, r, "pile");
  read_section(c.physics, r, "physics");
  read_section(c.settle, r, "settle");
  read_section(c.extraction, r, "extraction");
  if (r.has("camera"))
    c.camera = camera_from_json(r.object("camera"), context + ".camera", c.camera);
  const JsonReader labels = r.child("labels");
  c.min_visible_fraction = labels.number_in("min_visible_fraction", c.min_visible_fraction, 0, 1);
  c.samples_per_scene = labels.int_in("samples_per_scene", c.samples_per_scene, 0, 10000);
  labels.finish();
  if (r.has("noise")) c.noise = parse_noise(r.string("noise"), context + ".noise");
  if (r.has("random_sets")) {
    const JsonReader rs = r.child("random_sets");
    c.random_set_probability = rs.number_in("probability", c.random_set_probability, 0, 1);
    auto vec = [&](const char* key, Vec3& v) {
      if (!rs.has(key)) return;
      const Json& a = rs.array(key);
      if (a.size() != 3 || !a[0].is_number() || !a[1].is_number() || !a[2].is_number())
        throw Error(rs.where(key) + ": must be [x, y, z] in metres");
      v = {a[0].get<double>(), a[1].get<double>(), a[2].get<double>()};
    };
    vec("min_m", c.random_box_min_m);
    vec("max_m", c.random_box_max_m);
    rs.finish();
  }
  r.finish();
}

void validate(const GeneratorConfig& c) {
  validate_settings(c);
  require(c.scenes >= 1 && c.scenes <= 10000000, "the number of scenes must be in [1, 10^7]");
  require(c.num_shards >= 1 && c.shard >= 0 && c.shard < c.num_shards,
          "--shard must be in [0, --num-shards)");
  require(c.num_shards <= c.scenes, "--num-shards must not exceed the number of scenes");
  check_pile_fits(c.objects, c.shelf, c.pile, "object set '" + c.objects.name + "'");
}

void validate_settings(const GeneratorConfig& c0) {
  GeneratorConfig c = c0;  // the field lists take non-const references
  fields(c.shelf, Checker{"shelf"});
  fields(c.material, Checker{"material"});
  fields(c.pile, Checker{"pile"});
  fields(c.physics, Checker{"physics"});
  fields(c.settle, Checker{"settle"});
  fields(c.extraction, Checker{"extraction"});
  const auto& s = c.shelf;
  require(s.width > 0 && s.depth > 0 && s.height > 0 && s.wall > 0, "shelf sizes must be > 0 m");
  const auto& m = c.material;
  require(m.static_friction > 0 && m.dynamic_friction > 0,
          "material friction coefficients must be > 0");
  require(m.restitution >= 0 && m.restitution < 1, "material.restitution must be in [0, 1)");
  require(m.density > 0, "material.density_kg_m3 must be > 0");
  const auto& p = c.physics;
  require(p.timestep > 0 && p.timestep <= 0.01, "physics.timestep_s must be in (0, 0.01]");
  require(p.solver == "PGS" || p.solver == "CG" || p.solver == "Newton",
          "physics.solver must be PGS, CG or Newton");
  require(p.cone == "pyramidal" || p.cone == "elliptic",
          "physics.cone must be pyramidal or elliptic");
  require(p.iterations > 0 && p.noslip_iterations >= 0, "physics iteration counts must be >= 0");
  require(p.contact_timeconst >= 2 * p.timestep,
          "physics.contact_timeconst_s must be at least 2 timesteps");
  require(p.solimp_dmin > 0 && p.solimp_dmin <= p.solimp_dmax && p.solimp_dmax < 1,
          "physics.solimp_dmin/dmax must satisfy 0 < dmin <= dmax < 1");
  require(p.gravity > 0, "physics.gravity_m_s2 must be > 0");
  require(p.room_floor_depth > 0, "physics.room_floor_depth_m must be > 0");
  require(c.settle.max_time > 0 && c.settle.max_attempts > 0,
          "settle.max_time_s and settle.max_attempts must be > 0");
  const auto& e = c.extraction;
  require(e.pull_speed > 0, "extraction.pull_speed_m_s must be > 0");
  require(e.ramp_time >= 0 && e.clearance >= 0 && e.settle_time >= 0,
          "extraction times and clearance must be >= 0");
  require(e.collapse_translation > 0 && e.collapse_rotation_deg > 0,
          "extraction collapse thresholds must be > 0");
  require(e.arm_inertia_factor >= 1, "extraction.arm_inertia_factor must be >= 1");
  require(e.cup_sag > 0 && e.cup_max_force > 0,
          "extraction.cup_sag_m and cup_max_force_n must be > 0");
  require(e.cup_lateral_hz > 0 && e.cup_lateral_hz * p.timestep <= 0.05,
          "extraction.cup_lateral_hz must be > 0 and at most 0.05 / timestep_s (stability)");
  require(e.block_depth >= 0, "extraction.block_depth_m must be >= 0");
  require(e.stop_when_clear >= 0 && e.stop_when_clear <= 2,
          "extraction.stop_when_clear must be 0, 1 or 2");
  require(e.ignore_fallen == 0 || e.ignore_fallen == 1, "extraction.ignore_fallen must be 0 or 1");
  require(e.clear_margin >= 0, "extraction.clear_margin_m must be >= 0");
  require(c.min_visible_fraction > 0 && c.min_visible_fraction < 1,
          "labels.min_visible_fraction must be in (0, 1)");
  require(c.samples_per_scene >= 0 && c.samples_per_scene <= 10000,
          "labels.samples_per_scene (--samples-per-scene) must be in [0, 10000]");
  validate(c.camera, "config: camera");
  require(c.random_set_probability >= 0 && c.random_set_probability <= 1,
          "random_sets.probability (--random-sets) must be in [0, 1]");
  const Vec3 &lo = c.random_box_min_m, &hi = c.random_box_max_m;
  require(lo.x > 0.005 && lo.y > 0.005 && lo.z > 0.005 && lo.x <= hi.x && lo.y <= hi.y &&
              lo.z <= hi.z && hi.x < c.shelf.width && hi.y < c.shelf.depth && hi.z < c.shelf.height,
          "random_sets: sides must satisfy 5 mm < min_m <= max_m < the shelf's size");
}

std::vector<SettingRange> settings_ranges() {
  GeneratorConfig c;
  std::vector<SettingRange> out;
  fields(c.shelf, Ranger{"shelf", out});
  fields(c.material, Ranger{"material", out});
  fields(c.pile, Ranger{"pile", out});
  fields(c.physics, Ranger{"physics", out});
  fields(c.settle, Ranger{"settle", out});
  fields(c.extraction, Ranger{"extraction", out});
  return out;
}

std::pair<int, int> shard_range(const GeneratorConfig& c) {
  const long long n = c.scenes, k = c.shard, s = c.num_shards;
  return {static_cast<int>(n * k / s), static_cast<int>(n * (k + 1) / s)};
}

}  // namespace shelfpick
