// Everything that determines a generated dataset; stored as dataset.json in its folder.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "common/json_util.hpp"
#include "scene/object_set.hpp"
#include "scene/physics_settings.hpp"
#include "scene/spawn.hpp"
#include "sim/pile.hpp"
#include "sim/world.hpp"

namespace shelfpick {

struct GeneratorConfig {
  ObjectSet objects;
  Shelf shelf;
  Material material;
  PileConfig pile;
  PhysicsSettings physics;
  sim::PileSettleConfig settle;
  sim::ExtractionConfig extraction;
  CameraConfig camera;
  double min_visible_fraction = 0.005;  ///< of the image's pixels, for E and S candidates
  /// Candidates simulated per pile (0 = every one): one without support for a random visible
  /// target, the rest drawn without replacement from all others (seeded per scene).
  int samples_per_scene = 0;
  NoiseModel noise;  ///< extra noisy depth for inspection (off by default)
  /// A pile draws, with this probability, a set of its own instead of `objects` (object_set
  /// "random", scene/object_set.hpp: 2-5 box types with sides uniform in the range), as segdata
  /// does; a count that does not fit or never comes to rest is tried one box fewer. 0: off.
  double random_set_probability = 0;
  Vec3 random_box_min_m{0.06, 0.06, 0.015}, random_box_max_m{0.16, 0.17, 0.06};
  std::uint64_t seed = 1;
  int scenes = 10;
  int shard = 0, num_shards = 1;
};

/// The settings sections of a config (shelf, material, pile, physics, settle, extraction,
/// camera, labels) as JSON; `to_json` adds objects, seed, scenes and shard.
Json settings_to_json(const GeneratorConfig& config);
Json to_json(const GeneratorConfig& config);

/// Apply a settings file (any subset of the sections of settings_to_json) onto `config`.
/// Unknown sections or fields and invalid values are errors naming `context`.
void apply_settings(GeneratorConfig& config, const Json& settings, const std::string& context);

/// Check every value; throws Error naming the field.
void validate(const GeneratorConfig& config);
/// The settings sections alone (every value in range), without the object set, scene count
/// and shards: what a command that only simulates or renders needs.
void validate_settings(const GeneratorConfig& config);

/// The allowed range of one numeric setting ("section.key"), as docs/physics.md lists it.
struct SettingRange {
  std::string key;
  double lo = 0, hi = 0;
};
/// Every numeric setting of shelf, material, pile, physics, settle and extraction, in order.
std::vector<SettingRange> settings_ranges();

/// Range [begin, end) of scene indices of this shard.
std::pair<int, int> shard_range(const GeneratorConfig& config);

}  // namespace shelfpick
