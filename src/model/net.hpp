// The collapse-prediction network (the paper's FCN): a VGG-16 depth encoder, two small
// mask encoders (E and S), and a decoder with skip connections to VGG's pools 1-4.
#pragma once

#include <torch/torch.h>

#include <array>
#include <string>
#include <vector>

#include "common/json_util.hpp"

namespace shelfpick::model {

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

  /// Channel counts after the width multiplier (at least 1 each).
  std::array<int, 5> vgg_channels() const;      ///< 64 128 256 512 512 at width 1
  std::array<int, 5> mask_channels() const;     ///< 16 32 32 64 128 at width 1
  std::array<int, 5> decoder_channels() const;  ///< 384 192 96 48 32 at width 1

  /// Throws Error(context: ...) if a value is impossible.
  void validate(const std::string& context) const;
};

/// `paper`: 256 x 256, width 1 (about 21 M parameters); `lite`: 128 x 128, width 1/4.
ModelConfig preset_config(const std::string& preset);

Json to_json(const ModelConfig& c);
ModelConfig model_config_from_json(const Json& j, const std::string& context);

/// VGG's pool1..pool5 outputs for one or more depth images.
struct DepthFeatures {
  std::array<torch::Tensor, 5> pools;
};

class CollapseNetImpl : public torch::nn::Module {
 public:
  explicit CollapseNetImpl(const ModelConfig& config);

  /// depth3: [B,3,H,W] normalised; masks: [B,1,H,W] in {0,1}. Returns logits [B,4,H,W].
  torch::Tensor forward(const torch::Tensor& depth3, const torch::Tensor& extract_mask,
                        const torch::Tensor& support_mask);

  DepthFeatures encode_depth(const torch::Tensor& depth3);
  /// Decodes with depth features of batch 1 (expanded to the masks' batch) or of the same
  /// batch as the masks.
  torch::Tensor decode(const DepthFeatures& features, const torch::Tensor& extract_mask,
                       const torch::Tensor& support_mask);

  /// Fast candidate decoding (eval mode). Both the stage-0 transposed convolution and each
  /// stage's convolution act linearly on concatenated inputs, so they split into a part of the
  /// depth features (computed once per scene: `SceneTerms`), a part of each mask (once per
  /// segment), and the per-candidate rest. For that rest SceneTerms also holds the decoder's
  /// weights in an inference form: each batch norm (running statistics) folded into the
  /// convolution before it, each later transposed convolution (kernel 2, stride 2, so no
  /// overlap) as one matrix product, channels-last layout, and the head as matrices over
  /// channels. Equal to decode() up to float rounding; build it again after the weights change.
  struct SceneTerms {
    torch::Tensor up0;                  ///< stage 0's transposed conv of pool5, with its bias
    std::array<torch::Tensor, 4> skip;  ///< stage s's conv of pool4..pool1 + bias, normalised
    std::array<torch::Tensor, 5> conv;  ///< stage s's conv weight (own input), BN scale folded
    torch::Tensor conv4_bias;           ///< stage 4's bias with its batch norm folded in
    std::array<torch::Tensor, 5> up, up_bias;  ///< stages 1-4: [C_in, 2*2*C_out], bias x4
    torch::Tensor head, head_bias;             ///< [C, 4] and [4]: class logits
    torch::Tensor collapse, collapse_bias;     ///< [C, 3] and [3]: logits of B, E, S minus C's
  };
  SceneTerms scene_terms(const DepthFeatures& features);
  /// Stage 0's transposed conv of the E (or S) mask encoder's output, [B, C, h, w].
  torch::Tensor extract_term(const torch::Tensor& masks);
  torch::Tensor support_term(const torch::Tensor& masks);
  /// From stage 0's up-sampled input (scene.up0 + extract_term + support_term): class
  /// probabilities [B, 4, H, W], or p_C [B, H, W] when `collapse_only`.
  torch::Tensor decode_terms(const SceneTerms& scene, const torch::Tensor& up0,
                             bool collapse_only = false);

  const ModelConfig& config() const { return config_; }
  /// The depth encoder, laid out as torchvision's vgg16().features (indices 0..30).
  torch::nn::Sequential& vgg() { return vgg_; }

 private:
  ModelConfig config_;
  torch::nn::Sequential vgg_{nullptr};
  torch::nn::Sequential extract_encoder_{nullptr}, support_encoder_{nullptr};
  struct Stage {
    torch::nn::ConvTranspose2d up{nullptr};
    torch::nn::Sequential conv{nullptr};
  };
  std::vector<Stage> stages_;
  torch::nn::Conv2d head_{nullptr};
};
TORCH_MODULE(CollapseNet);

/// Shared-encoder scoring: class probabilities [N, 4, H, W] of N (E, S) candidates of one
/// scene. The depth [1, 3, H, W] is encoded once; the candidates are decoded `batch` at a
/// time reusing its features. Runs in eval mode without gradients on the net's device.
torch::Tensor score_candidates(CollapseNet& net, const torch::Tensor& depth3,
                               const torch::Tensor& extract_masks,
                               const torch::Tensor& support_masks, int batch = 16);

/// The same from each segment's mask once: `masks` [M, 1, H, W]; candidate i extracts
/// masks[pairs[i].first] and supports masks[pairs[i].second] (-1 = no support). Mask encoders
/// run once per mask, the depth-only parts of the decoder once per scene (see SceneTerms).
/// Returns p_C [N, H, W] (class 3) when `collapse_only`, else probabilities [N, 4, H, W].
/// `encode_ms` / `decode_ms` (optional) receive the time of the per-scene and per-mask parts
/// and of the per-candidate decoding.
torch::Tensor score_pairs(CollapseNet& net, const torch::Tensor& depth3, const torch::Tensor& masks,
                          const std::vector<std::pair<int, int>>& pairs, int batch = 16,
                          bool collapse_only = false, double* encode_ms = nullptr,
                          double* decode_ms = nullptr);

/// Number of parameters of a module (all, trainable or not).
std::int64_t parameter_count(const torch::nn::Module& m);

}  // namespace shelfpick::model
