#include "sim/pile.hpp"

#include "common/error.hpp"
#include "common/rng.hpp"

namespace shelfpick::sim {

PileResult make_pile(const ObjectSet& set, const Shelf& shelf, const Material& material,
                     const PileConfig& pile, const PhysicsSettings& physics,
                     const PileSettleConfig& settle, std::uint64_t seed) {
  PileResult result;
  for (int attempt = 0; attempt < settle.max_attempts; ++attempt) {
    Rng rng(derive_seed(seed, static_cast<std::uint64_t>(attempt)));
    Scene spawned = spawn_pile(set, shelf, material, pile, rng);
    spawned.seed = seed;
    World world(spawned, physics);
    SettleReport report;
    try {
      report = world.settle(settle.rest, settle.max_time);
    } catch (const UnstableSimulation&) {
      report = {};  // counted as never at rest
    }
    result.steps += world.steps();
    if (report.left_shelf) {
      ++result.rejected_left;
    } else if (!report.at_rest) {
      ++result.rejected_unsettled;
    } else {
      result.scene = world.snapshot();
      return result;
    }
  }
  throw Error("pile generation: no pile came to rest inside the shelf in " +
              std::to_string(settle.max_attempts) + " attempts (seed " + std::to_string(seed) +
              "); check the object set and shelf size");
}

}  // namespace shelfpick::sim
