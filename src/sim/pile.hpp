// Random piles: spawn boxes above the shelf floor and let MuJoCo settle them.
#pragma once

#include <cstdint>

#include "scene/object_set.hpp"
#include "scene/physics_settings.hpp"
#include "scene/spawn.hpp"
#include "sim/world.hpp"

namespace shelfpick::sim {

struct PileSettleConfig {
  RestCriteria rest{0.005, 0.05, 0.3};
  double max_time = 6.0;   ///< s; a pile not at rest by then is rejected
  int max_attempts = 100;  ///< piles tried before giving up on a seed
};

struct PileResult {
  Scene scene;                 ///< the settled pile
  int rejected_left = 0;       ///< attempts rejected because an object left the shelf
  int rejected_unsettled = 0;  ///< attempts rejected because the pile never came to rest
  long long steps = 0;         ///< MuJoCo steps spent (all attempts)
};

/// Generate a settled pile; attempt k uses the random stream derive_seed(seed, k).
PileResult make_pile(const ObjectSet& set, const Shelf& shelf, const Material& material,
                     const PileConfig& pile, const PhysicsSettings& physics,
                     const PileSettleConfig& settle, std::uint64_t seed);

}  // namespace shelfpick::sim
