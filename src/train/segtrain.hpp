// Training the learned segmenter (`shelfpick train-segmenter`) on segdata folders, by steps,
// with exact resume: the batch of step s is drawn from the seed and s alone, and the
// checkpoint holds the weights, the optimizer and the step.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "dataset/segdata.hpp"
#include "model/segnet.hpp"

namespace shelfpick::train {

struct SegTrainConfig {
  std::vector<std::filesystem::path> data;  ///< segdata folders
  std::filesystem::path run;                ///< run folder
  int max_piles = 0;  ///< use only piles with an index below this (0: all in the manifests)
  model::SegNetConfig model;
  /// Start from this model's weights (a .segmenter file of the same model config) instead of
  /// random ones; the optimizer and the schedule start afresh. Empty: random weights.
  std::filesystem::path init;
  int steps = 6000;
  int batch = 8;
  int crop_width = 192, crop_height = 160;  ///< training crops of the working-size image
  double lr = 2e-3;
  double lr_final = 1e-4;  ///< cosine decay from lr to this over `steps`
  double offset_weight = 1.0, boundary_weight = 1.0;
  double boundary_pos_weight = 4.0;  ///< boundary pixels are few
  int eval_every = 500;              ///< steps between validation passes (and checkpoints)
  int val_images = 200;              ///< validation images (piles with index % 20 == 0)
  std::uint64_t seed = 1;
  std::string device = "cpu";
  std::string precision = "auto";
  int threads = 0;
  double max_minutes = 0;  ///< stop (checkpointed, resumable) after this long in this run
  void validate() const;
};

/// The per-pixel targets of one image at the working size (SegInput's).
struct SegTargets {
  torch::Tensor fg;          ///< [1, 1, H, W] 1 on an object
  torch::Tensor offset;      ///< [1, 3, H, W] (centre - point) / scale_m
  torch::Tensor has_offset;  ///< [1, 1, H, W] 1 where the offset is defined (an object's return)
  torch::Tensor boundary;    ///< [1, 1, H, W] 1 on an object pixel next to another object
};
/// `instance` the image's instance map (segdata's values), of the depth's size.
SegTargets seg_targets(const model::SegInput& in, const cv::Mat& instance,
                       const model::SegNetConfig& c);

struct SegEval {
  int step = 0;
  double train_loss = 0, val_loss = 0;
  double fg_iou = 0;       ///< foreground IoU over the validation images
  double offset_cm = 0;    ///< mean |offset error| on object returns, cm
  double boundary_f1 = 0;  ///< boundary pixels at p > 0.5
  double seconds = 0;      ///< training time so far (all runs)
};

struct SegTrainResult {
  std::vector<SegEval> history;
  int steps_done = 0;
  bool complete = false;
  std::string precision;
  std::size_t train_images = 0, val_images = 0;
};

/// Trains into `config.run` (created, or resumed from its checkpoint when it holds one made with
/// the same config; another config there is refused). Writes checkpoint.pt, log.csv,
/// last.segmenter and best.segmenter (lowest validation loss).
SegTrainResult train_segmenter(const SegTrainConfig& config,
                               const std::function<void(const SegEval&)>& on_eval = {});

}  // namespace shelfpick::train
