// Training the collapse-prediction network (`shelfpick train`), with exact resume.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "camera/noise.hpp"
#include "model/net.hpp"
#include "train/data.hpp"
#include "train/metrics.hpp"

namespace shelfpick::train {

/// Defaults are the paper's recipe.
struct TrainConfig {
  std::vector<DataSource> data;  ///< generated dataset folders, with sampling weights
  std::filesystem::path run;     ///< run folder (checkpoint, best model, CSV, plot)
  model::ModelConfig model;      ///< architecture (preset lite by default)
  int epochs = 50;
  double lr = 1e-4;
  double lr_late = 1e-5;   ///< learning rate from `lr_drop_epoch` on
  int lr_drop_epoch = 30;  ///< 0-based epoch index where lr_late starts
  int batch = 1;
  bool flip = true;
  double val_fraction = 0.1;
  std::uint64_t seed = 1;
  int threads = 0;  ///< 0 = LibTorch's default (all cores)
  std::string device = "cpu";
  NoiseModel noise;                   ///< depth augmentation (off by default)
  double collapse_weight = 1.0;       ///< cross-entropy weight of class C (1 = unweighted)
  double threshold = 0.4;             ///< p_C threshold for the validation metrics
  std::size_t samples_per_epoch = 0;  ///< 0 = every training sample each epoch
  std::string vgg_weights;            ///< optional TorchScript vgg16().features file
  int freeze_vgg = 0;                 ///< freeze this many VGG layers (torchvision indices)
  /// Optional model file to start from (its weights; the architecture must equal `model`):
  /// continues training a shipped model on more data or for longer (a warm start: the
  /// optimizer state is new).
  std::string init;
  std::string precision = "auto";  ///< auto, fp32 or bf16 (autocast, fp32 master weights)
  std::size_t cache_mb = 256;      ///< scene images held in memory at most (MiB)
  /// Wall-clock budget (minutes, 0 = none): no new epoch starts once the epochs so far
  /// (including those of earlier, resumed runs) took this long.
  double max_minutes = 0;
  /// With max_minutes: lr_late also starts at the first epoch that begins after this fraction
  /// of the budget (0 = by lr_drop_epoch only).
  double lr_drop_fraction = 0;
  /// Blocked samples (the target never came out): "failure" trains on them with C on E and S
  /// (dataset/labels.hpp, label_of), "skip" leaves them out.
  std::string blocked = "failure";
  /// Pile-batched steps (train --pile-batch): a step takes the candidates of whole piles, each
  /// pile's depth encoded once and each object's mask once (model::PairBatch), up to `batch`
  /// candidates; false: `batch` samples drawn across piles, each encoded on its own.
  bool pile_batch = false;
  /// Weight of the outcome heads' binary cross-entropy (mean over candidates and heads) beside
  /// the pixels' cross-entropy (models with outcome heads).
  double outcome_weight = 1.0;
  /// Each training image draws its depth noise from zero up to `noise` (noise_from_zero).
  bool noise_from_zero = false;

  /// Throws Error naming the flag if a value is impossible.
  void validate() const;
};

Json to_json(const TrainConfig& c);

struct EpochResult {
  int epoch = 0;  ///< 1-based
  double lr = 0, train_loss = 0, val_loss = 0;
  double precision = 0, recall = 0, iou = 0;  ///< class C on validation, means over samples
  double seconds = 0;
};

struct TrainProgress {
  int epoch = 0, epochs = 0;
  std::size_t step = 0, steps = 0;  ///< within the epoch
  double iterations_per_s = 0, eta_s = 0, loss = 0;
};

struct TrainResult {
  std::vector<EpochResult> history;
  int best_epoch = 0;
  std::string precision;  ///< what ran, and why (model::choose_precision)
  std::size_t train_samples = 0, val_samples = 0, val_piles = 0;
};

/// Trains into `config.run`. A run folder that already holds a run is refused unless
/// `resume`; then training continues from its checkpoint (the config must match) and ends in
/// the same weights as an uninterrupted run. `stop_after_epochs` > 0 stops early (tests).
TrainResult train(const TrainConfig& config, bool resume,
                  const std::function<void(const TrainProgress&)>& progress = {},
                  int stop_after_epochs = 0);

/// Class ids from logits [B, 4, H, W]: C where p_C > threshold, else the most likely of
/// B, E, S. Returns [B, H, W] uint8 on the CPU.
torch::Tensor predict_classes(const torch::Tensor& logits, double threshold);

/// Writes metrics.csv's rows and the curves plot (PNG) for a history.
void write_history(const std::vector<EpochResult>& history, const std::filesystem::path& run);

}  // namespace shelfpick::train
