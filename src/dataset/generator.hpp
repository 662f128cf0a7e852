// `shelfpick generate`: random piles -> extractions -> samples on disk (resumable, sharded).
#pragma once

#include <atomic>
#include <filesystem>
#include <functional>

#include "camera/camera.hpp"
#include "common/rng.hpp"
#include "dataset/config.hpp"
#include "dataset/records.hpp"

namespace shelfpick {

/// Everything computed for one scene index (deterministic in config and index).
struct SceneResult {
  SceneRecord record;
  std::vector<SampleRecord> samples;
  Scene scene;          ///< the settled pile
  Observation view;     ///< the camera's view before any extraction
  cv::Mat noisy_depth;  ///< only when the config's noise model is on
  long long steps = 0;  ///< MuJoCo steps spent (pile and extractions)
};

/// Candidates of a view: every visible E with no support, then with each other visible S.
std::vector<std::pair<int, std::optional<int>>> candidate_pairs(const std::vector<int>& visible);

/// K of the candidates (all when k <= 0 or k >= their number): one without support for a
/// random target, then k - 1 drawn without replacement from the rest; in the input's order.
std::vector<std::pair<int, std::optional<int>>> pick_candidates(
    std::vector<std::pair<int, std::optional<int>>> pairs, int k, Rng& rng);

/// Ids of objects that cover at least `min_fraction` of the image.
std::vector<int> visible_objects(const Observation& view, int num_objects, double min_fraction);

SceneResult simulate_scene(const GeneratorConfig& config, int index);

struct GenerateProgress {
  int done = 0, total = 0;  ///< scenes of this shard
  int samples = 0;          ///< samples written in this run
  double elapsed_s = 0;
};

struct GenerateOptions {
  int workers = 0;  ///< 0 = all cores
  std::function<void(const GenerateProgress&)> progress;
  const std::atomic<bool>* stop = nullptr;  ///< set to stop after the scenes in progress
  int max_new_scenes = -1;                  ///< stop after this many new scenes (-1: no limit)
};

struct GenerateSummary {
  int scenes = 0, scenes_before = 0, scenes_new = 0, scenes_total = 0;
  long long samples = 0, collapse_free = 0, samples_new = 0;
  long long rejected_left = 0, rejected_unsettled = 0, unstable = 0;
  long long blocked = 0;           ///< samples with the verdict "blocked" (counted in samples)
  long long phantom_contacts = 0;  ///< impossible box-box contacts dropped by the simulator
  double wall_s = 0;
  long long steps_new = 0;  ///< MuJoCo steps of the scenes made in this run
  bool complete = false;
  std::filesystem::path folder;
};

/// Generate (or continue) the dataset of `config` in `folder`.
GenerateSummary generate_dataset(const GeneratorConfig& config, const std::filesystem::path& folder,
                                 const GenerateOptions& options = {});

/// Write a scene's files (scene.json, depth.png, instance.png[, depth_noisy.png]).
void write_scene_files(const SceneResult& result, const std::filesystem::path& folder);

}  // namespace shelfpick
