// The collapse-prediction network (the paper's FCN): a VGG-16 depth encoder, two small
// mask encoders (E and S), and a decoder with skip connections to VGG's pools 1-4.
#pragma once

#include <torch/torch.h>

#include <array>
#include <string>
#include <vector>

#include "common/json_util.hpp"

namespace shelfpick::model {

class InferenceNet;

/// Everything that defines the architecture and its input convention. Stored in the model file.
struct ModelConfig {
  std::string preset = "lite";  ///< "paper", "lite" or "custom"
  double width = 0.25;          ///< multiplier on every channel count
  int input_height = 128;       ///< both divisible by 32
  int input_width = 128;
  /// Depth normalisation: d in [near, far] mm maps to 1 (near) .. 0 (far), no return to 0,
  /// then ImageNet mean/std per channel (the depth is fed as 3 equal channels).
  double depth_near_mm = 300;
  double depth_far_mm = 1000;
  std::vector<std::string> classes = {"B", "E", "S", "C"};
  /// Outcome heads beside C (0: none, the models before issue 38; else kOutcomes' first
  /// `outcomes`): per candidate, the logits of "the pull collapses something", "the pull is
  /// blocked" and "the tools cannot reach", from the decoder's first stage pooled.
  int outcomes = 0;
  int outcome_hidden = 64;  ///< hidden units of the outcome heads' MLP

  /// Channel counts after the width multiplier (at least 1 each).
  std::array<int, 5> vgg_channels() const;      ///< 64 128 256 512 512 at width 1
  std::array<int, 5> mask_channels() const;     ///< 16 32 32 64 128 at width 1
  std::array<int, 5> decoder_channels() const;  ///< 384 192 96 48 32 at width 1

  /// Throws Error(context: ...) if a value is impossible.
  void validate(const std::string& context) const;
};

/// The outcome heads, in order (the labels: SampleRecord's collapse, blocked, !reachable).
inline const std::array<const char*, 3> kOutcomes = {"collapse", "blocked", "unreachable"};

/// `paper`: 256 x 256, width 1 (about 21 M parameters); `lite`: 128 x 128, width 1/4.
ModelConfig preset_config(const std::string& preset);

Json to_json(const ModelConfig& c);
ModelConfig model_config_from_json(const Json& j, const std::string& context);

/// VGG's pool1..pool5 outputs for one or more depth images.
struct DepthFeatures {
  std::array<torch::Tensor, 5> pools;
};

/// The network's outputs for a batch of candidates.
struct NetOutput {
  torch::Tensor logits;   ///< [B, 4, H, W] class logits
  torch::Tensor outcome;  ///< [B, outcomes] logits (undefined without outcome heads)
};

/// Candidates of several piles in one batch (pile-batched training): pile p's depth is encoded
/// once, each mask once per encoder, and candidate i decodes pile[i] with masks[extract[i]] and
/// masks[support[i]] (support -1: no support).
struct PairBatch {
  torch::Tensor depth3;  ///< [P, 3, H, W]
  torch::Tensor masks;   ///< [M, 1, H, W]
  std::vector<std::int64_t> pile, extract, support;
};

class CollapseNetImpl : public torch::nn::Module {
 public:
  explicit CollapseNetImpl(const ModelConfig& config);

  /// depth3: [B,3,H,W] normalised; masks: [B,1,H,W] in {0,1}. Returns logits [B,4,H,W].
  torch::Tensor forward(const torch::Tensor& depth3, const torch::Tensor& extract_mask,
                        const torch::Tensor& support_mask);
  /// The same with the outcome logits.
  NetOutput forward_all(const torch::Tensor& depth3, const torch::Tensor& extract_mask,
                        const torch::Tensor& support_mask);
  /// Pile-batched: equal to forward_all over the gathered per-candidate inputs (up to the
  /// mask encoders' batch-norm statistics in training mode, which see each mask once).
  NetOutput forward_pairs(const PairBatch& batch);

  DepthFeatures encode_depth(const torch::Tensor& depth3);
  /// Decodes with depth features of batch 1 (expanded to the masks' batch) or of the same
  /// batch as the masks.
  torch::Tensor decode(const DepthFeatures& features, const torch::Tensor& extract_mask,
                       const torch::Tensor& support_mask);
  NetOutput decode_all(const DepthFeatures& features, const torch::Tensor& extract_mask,
                       const torch::Tensor& support_mask);

  const ModelConfig& config() const { return config_; }
  /// The depth encoder, laid out as torchvision's vgg16().features (indices 0..30).
  torch::nn::Sequential& vgg() { return vgg_; }

 private:
  friend class InferenceNet;  // reads the layers (model/inference.hpp)
  ModelConfig config_;
  torch::nn::Sequential vgg_{nullptr};
  torch::nn::Sequential extract_encoder_{nullptr}, support_encoder_{nullptr};
  struct Stage {
    torch::nn::ConvTranspose2d up{nullptr};
    torch::nn::Sequential conv{nullptr};
  };
  /// From stage 0's input (pool5, E and S features concatenated) and the per-pile skips.
  NetOutput decode_from(torch::Tensor x, const std::array<torch::Tensor, 4>& skips);
  std::vector<Stage> stages_;
  torch::nn::Conv2d head_{nullptr};
  torch::nn::Sequential outcome_{nullptr};  ///< Linear(2 C0, hidden), ReLU, Linear(hidden, K)
};
TORCH_MODULE(CollapseNet);

/// Number of parameters of a module (all, trainable or not).
std::int64_t parameter_count(const torch::nn::Module& m);

}  // namespace shelfpick::model
