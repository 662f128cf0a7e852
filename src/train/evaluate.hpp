// `shelfpick evaluate`: the paper's C-region metrics of a model on a dataset, plus overlays.
#pragma once

#include <filesystem>
#include <string>

#include "train/metrics.hpp"

namespace shelfpick::train {

struct EvalConfig {
  std::filesystem::path model, data;
  double threshold = 0.4;   ///< predicted C = p_C > threshold (paper: 0.4)
  std::size_t samples = 0;  ///< 0 = all; else a seeded random subset of this size
  std::uint64_t seed = 1;
  std::filesystem::path out;  ///< overlay images (empty = none)
  int images = 8;             ///< how many overlays
  std::string device = "cpu";
  int threads = 0;
  std::string precision = "auto";  ///< auto, fp32 or bf16 (model/precision.hpp)
};

struct EvalResult {
  CollapseMetrics metrics;
  std::string model_preset;
  std::string precision;  ///< what ran, and why
  double seconds = 0;
  double images_per_s = 0;
};

/// Predictions are made at the model's input size and up-sampled (bilinear, all four class
/// probabilities) to the dataset's image size, where they are compared with the labels.
EvalResult evaluate(const EvalConfig& config);

/// The result as a text table (stdout) and as JSON.
std::string format_table(const EvalResult& r);
Json to_json(const EvalResult& r, const EvalConfig& c);

}  // namespace shelfpick::train
