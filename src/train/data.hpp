// Training batches from one or more generated datasets, streamed from disk: scene images are
// read when a batch needs them and kept in a cache of bounded size; samples (masks and labels)
// are derived on the fly, with flips and depth-noise augmentation.
#pragma once

#include <torch/torch.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <list>
#include <map>
#include <mutex>
#include <unordered_map>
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
  torch::Tensor outcome;  ///< [B, 3] float: collapse, blocked, unreachable (outcome_label)
};

/// Candidates of whole piles (train --pile-batch): each pile's depth once, each object's mask
/// once, the candidates as indices into them (model::PairBatch), with the labels.
struct PileBatch {
  model::PairBatch pairs;
  torch::Tensor label;    ///< [N, H, W] int64 class ids
  torch::Tensor outcome;  ///< [N, 3] float
};

/// A sample's outcome labels, in model::kOutcomes' order: the pull moved another object beyond
/// the collapse thresholds, it was blocked, the tools could not reach (1 = yes).
std::array<float, 3> outcome_label(const SampleRecord& r);

struct Augmentation {
  bool flip = false;  ///< random left-right flips (p = 0.5)
  NoiseModel noise;   ///< depth noise applied before resizing
  /// Each image (each pile in a pile batch) draws every term of `noise` from zero up to it
  /// (noise_from_zero, camera/noise.hpp), so exact and rough depth are both trained on.
  bool noise_from_zero = false;
};

/// One dataset of a training mix. `weight`: each of its samples is drawn `weight` times as
/// often as a sample of a weight-1 dataset.
struct DataSource {
  std::filesystem::path folder;
  double weight = 1;
};

/// "DIR" or "DIR:WEIGHT" (WEIGHT a number > 0); throws Error naming `flag` otherwise.
DataSource parse_data_source(const std::string& text, const std::string& flag);

class SampleCache {
 public:
  /// Opens every dataset (manifests and scene lists only; throws Error naming a bad file).
  /// At most `cache_bytes` of scene images are held at once (always at least one scene).
  /// `with_blocked`: blocked samples are trained on, labelled by label_of.
  SampleCache(const std::vector<DataSource>& sources, const model::ModelConfig& config,
              std::size_t cache_bytes = std::size_t(256) << 20, bool with_blocked = false);
  /// One dataset, weight 1.
  SampleCache(const Dataset& dataset, const model::ModelConfig& config,
              std::size_t cache_bytes = std::size_t(256) << 20);

  std::size_t size() const { return index_.size(); }
  const SampleRecord& record(std::size_t i) const;
  /// Position of sample i's dataset in the sources.
  std::size_t source_of(std::size_t i) const { return index_.at(i).source; }
  std::size_t sources() const { return datasets_.size(); }
  double weight(std::size_t source) const { return weights_.at(source); }
  const Dataset& dataset(std::size_t source) const { return datasets_.at(source); }
  /// Samples `indices` as one batch; `seed` drives the augmentation (deterministic).
  Batch batch(const std::vector<std::size_t>& indices, const Augmentation& aug,
              std::uint64_t seed) const;
  /// Samples `indices` grouped by pile (the samples of one pile must be contiguous): each
  /// pile's depth gets one augmentation draw, its objects' masks are encoded once.
  PileBatch pile_batch(const std::vector<std::size_t>& indices, const Augmentation& aug,
                       std::uint64_t seed) const;
  /// The (source, scene) key of sample i's pile.
  std::uint64_t pile_key(std::size_t i) const;
  /// Label image of sample i at the model's input size (class ids, CV_8UC1).
  cv::Mat label(std::size_t i) const;
  /// Scene images read from disk so far (cache misses), and the most held at once.
  std::size_t loads() const;
  std::size_t peak_scenes() const;

 private:
  struct SceneImages {
    cv::Mat depth;     ///< original size, 16-bit mm
    cv::Mat instance;  ///< resized (nearest) to the model's input
    std::size_t bytes() const { return depth.total() * depth.elemSize() + instance.total(); }
  };
  struct Entry {
    std::uint32_t source, record;
  };
  void open();
  std::shared_ptr<const SceneImages> scene_of(std::size_t i) const;

  model::ModelConfig config_;
  std::vector<Dataset> datasets_;
  std::vector<double> weights_;
  std::vector<Entry> index_;
  std::vector<std::map<int, std::size_t>> scene_pos_;  ///< per source: scene id -> position
  std::size_t capacity_bytes_ = 0;

  using Key = std::uint64_t;  ///< source << 32 | scene id
  mutable std::mutex mu_;
  mutable std::list<std::pair<Key, std::shared_ptr<const SceneImages>>> lru_;
  mutable std::unordered_map<Key, decltype(lru_)::iterator> cached_;
  mutable std::size_t held_bytes_ = 0, loads_ = 0, peak_ = 0;
};

/// Splits sample indices by pile: a seeded random `val_fraction` of the scenes of each dataset
/// (at least one when it has two or more) goes to validation, so no validation pile is seen in
/// training.
struct Split {
  std::vector<std::size_t> train, val;
};
Split split_by_scene(const std::vector<SampleRecord>& records, double val_fraction,
                     std::uint64_t seed);
Split split_by_scene(const SampleCache& samples, double val_fraction, std::uint64_t seed);

/// The training samples of one epoch, shuffled. With one source (or equal weights) and
/// `count` 0: every training sample once. Otherwise `count` draws (0: as many as there are
/// training samples), each source's share proportional to weight x its training samples,
/// its samples taken in shuffled passes (no sample twice before all were drawn once).
std::vector<std::size_t> epoch_order(const SampleCache& samples,
                                     const std::vector<std::size_t>& train, std::size_t count,
                                     std::uint64_t seed);

/// Steps of a pile-batched epoch from an epoch's order: each pile's samples of the order taken
/// together (piles in the order of their first sample), in steps of at most `batch` samples;
/// a pile with more than `batch` samples fills several steps, and a step holds the samples of
/// consecutive piles while they fit.
std::vector<std::vector<std::size_t>> pile_steps(const SampleCache& samples,
                                                 const std::vector<std::size_t>& order,
                                                 std::size_t batch);

}  // namespace shelfpick::train
