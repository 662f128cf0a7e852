// Lines of a dataset's manifest.jsonl (one per sample) and scenes.jsonl (one per scene).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/json_util.hpp"
#include "sim/world.hpp"

namespace shelfpick {

struct SampleRecord {
  int scene = 0;
  int extract = 0;
  std::optional<int> support;
  std::vector<int> collapsed;
  bool target_removed = true;
  /// The pull could not be done (a held support in the pull path, or the cup let go): such a
  /// sample carries no collapse label and the reader leaves it out (docs/formats.md, "Dataset
  /// folder").
  bool blocked = false;
  std::string blocked_reason;  ///< sim::to_string(Blocked) when blocked
  /// Could the tools reach (sim/access.hpp)? The sample is simulated either way: its collapse
  /// label is physics; a model may learn reachability from this field.
  bool reachable = true;
  std::string unreachable;                 ///< Access::why() when not reachable
  std::vector<sim::ObjectMotion> motions;  ///< every object but the target
  std::string object_set;
  std::uint64_t seed = 0;                   ///< the scene's seed
  std::string depth, instance, scene_file;  ///< paths relative to the dataset folder
  bool collapse_free() const { return collapsed.empty(); }
  /// "blocked", "collapse" or "collapse-free".
  const char* verdict() const {
    return blocked ? "blocked" : collapse_free() ? "collapse-free" : "collapse";
  }
};

struct SceneRecord {
  int scene = 0;
  std::uint64_t seed = 0;
  int objects = 0;
  std::string style;               ///< pile style of this scene (PileConfig::style)
  std::vector<int> visible;        ///< ids that were E/S candidates
  int samples = 0;                 ///< lines of this scene in manifest.jsonl
  int unstable = 0;                ///< candidate extractions dropped: the physics blew up
  int blocked = 0;                 ///< samples of this scene with the verdict "blocked"
  long long phantom_contacts = 0;  ///< impossible box-box contacts dropped (World::step)
  int rejected_left = 0;           ///< piles rejected: an object left the shelf
  int rejected_unsettled = 0;      ///< piles rejected: never came to rest
  std::string folder;              ///< relative to the dataset folder
};

Json to_json(const SampleRecord& r);
SampleRecord sample_from_json(const Json& j, const std::string& context);
Json to_json(const SceneRecord& r);
SceneRecord scene_record_from_json(const Json& j, const std::string& context);

/// Folder of scene `index` inside a dataset: "scenes/000042".
std::string scene_folder(int index);

}  // namespace shelfpick
