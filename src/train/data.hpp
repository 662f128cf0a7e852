// Training batches from a generated dataset: scene images cached once, samples (masks and
// labels) derived on the fly, with flips and depth-noise augmentation.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <vector>

#include "camera/noise.hpp"
#include "dataset/reader.hpp"
#include "model/net.hpp"

namespace shelfpick::train {

struct Batch {
  torch::Tensor depth;    ///< [B, 3, H, W]
  torch::Tensor extract;  ///< [B, 1, H, W]
  torch::Tensor support;  ///< [B, 1, H, W]
  torch::Tensor label;    ///< [B, H, W] int64 class ids
};

struct Augmentation {
  bool flip = false;  ///< random left-right flips (p = 0.5)
  NoiseModel noise;   ///< depth noise applied before resizing
};

class SampleCache {
 public:
  /// Loads every scene's depth and instance map (throws Error naming a bad file).
  SampleCache(const Dataset& dataset, const model::ModelConfig& config);

  std::size_t size() const { return records_.size(); }
  const SampleRecord& record(std::size_t i) const { return records_[i]; }
  /// Samples `indices` as one batch; `seed` drives the augmentation (deterministic).
  Batch batch(const std::vector<std::size_t>& indices, const Augmentation& aug,
              std::uint64_t seed) const;
  /// Label image of sample i at the model's input size (class ids, CV_8UC1).
  cv::Mat label(std::size_t i) const;

 private:
  struct SceneImages {
    cv::Mat depth;     ///< original size, 16-bit mm
    cv::Mat instance;  ///< resized (nearest) to the model's input
  };
  model::ModelConfig config_;
  std::vector<SampleRecord> records_;
  std::map<int, SceneImages> scenes_;
  const SceneImages& scene_of(std::size_t i) const;
};

/// Splits sample indices by scene: a seeded random `val_fraction` of the scenes (at least one
/// when there are two or more) goes to validation, so no validation scene is seen in training.
struct Split {
  std::vector<std::size_t> train, val;
};
Split split_by_scene(const std::vector<SampleRecord>& records, double val_fraction,
                     std::uint64_t seed);

}  // namespace shelfpick::train
