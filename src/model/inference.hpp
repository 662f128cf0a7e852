// The network's inference form: a frozen copy of a CollapseNet's eval-mode weights arranged for
// fast forward passes (what `plan`, `trial` and the benchmarks run). Equal to softmax of the
// module's forward() up to float rounding:
// - every batch norm (running statistics) folded into the convolution before it;
// - convolution weights and activations in channels-last layout (oneDNN's fast path on CPU;
//   training stays in the default layout, where channels-last was slower);
// - the decoder's later transposed convolutions (kernel 2, stride 2: no overlap) as one matrix
//   product each, and the head as matrices over channels;
// - the decoder split for shared-encoder scoring: its first transposed convolution and each
//   stage's convolution act linearly on concatenated inputs, so they split into a part of the
//   depth features (once per scene: SceneTerms), a part of each mask (once per segment), and
//   the per-candidate rest.
// Build it again after the weights change. Works on whatever device the net is on.
#pragma once

#include <torch/torch.h>

#include <array>
#include <utility>
#include <vector>

#include "model/net.hpp"

namespace shelfpick::model {

class InferenceNet {
 public:
  /// Copies `net`'s current weights (the net itself is left as it is).
  explicit InferenceNet(CollapseNetImpl& net);

  /// The depth-only parts of the decoder for one scene (or a batch of scenes).
  struct SceneTerms {
    torch::Tensor up0;                  ///< stage 0's transposed conv of pool5, with its bias
    std::array<torch::Tensor, 4> skip;  ///< stage s's conv of pool4..pool1 + bias, normalised
  };

  DepthFeatures encode_depth(const torch::Tensor& depth3) const;
  SceneTerms scene_terms(const DepthFeatures& features) const;
  /// Stage 0's transposed conv of the E (or S) mask encoder's output, [B, C, h, w].
  torch::Tensor extract_term(const torch::Tensor& masks) const;
  torch::Tensor support_term(const torch::Tensor& masks) const;
  /// From stage 0's up-sampled input (scene.up0 + extract_term + support_term): class
  /// probabilities [B, 4, H, W], or p_C [B, H, W] when `collapse_only`.
  /// `outcome` (optional, with outcome heads): receives their probabilities [B, outcomes].
  torch::Tensor decode(const SceneTerms& scene, const torch::Tensor& up0,
                       bool collapse_only = false, torch::Tensor* outcome = nullptr) const;
  /// Number of outcome heads (ModelConfig::outcomes).
  int outcomes() const { return config_.outcomes; }

  /// A whole forward pass: class probabilities [B, 4, H, W].
  torch::Tensor predict(const torch::Tensor& depth3, const torch::Tensor& extract_mask,
                        const torch::Tensor& support_mask) const;

  const ModelConfig& config() const { return config_; }
  torch::Device device() const { return device_; }

 private:
  struct Conv {  ///< a 3x3 convolution (padding 1) with its batch norm folded in, then ReLU
    torch::Tensor weight, bias;
    torch::Tensor operator()(const torch::Tensor& x) const;
  };
  /// A mask encoder's output, through stage 0's transposed conv part `up`.
  static torch::Tensor mask_term(const std::vector<Conv>& encoder, const torch::Tensor& up,
                                 const torch::Tensor& masks);
  ModelConfig config_;
  torch::Device device_;
  std::vector<Conv> vgg_[5];  ///< per block, each block ends in a 2x2 max-pool
  std::vector<Conv> extract_encoder_, support_encoder_;
  torch::Tensor up0_depth_, up0_extract_, up0_support_, up0_bias_;  ///< stage 0, split by input
  std::array<torch::Tensor, 4> skip_weight_, skip_bias_;  ///< stage s's conv of its skip input
  std::array<torch::Tensor, 4> skip_scale_, skip_shift_;  ///< ... and its batch norm
  std::array<torch::Tensor, 5> conv_;                     ///< own-input part, BN scale folded
  torch::Tensor conv4_bias_;                   ///< stage 4's bias with its batch norm folded in
  std::array<torch::Tensor, 5> up_, up_bias_;  ///< stages 1-4: [C_in, 2*2*C_out], bias x4
  torch::Tensor head_, head_bias_;             ///< [C, 4] and [4]: class logits
  torch::Tensor collapse_, collapse_bias_;     ///< [C, 3] and [3]: logits of B, E, S minus C's
  torch::Tensor outcome1_, outcome1_bias_, outcome2_, outcome2_bias_;  ///< the MLP, transposed
};

/// Shared-encoder scoring: class probabilities [N, 4, H, W] of N (E, S) candidates of one
/// scene. The depth [1, 3, H, W] is encoded once; the candidates are decoded `batch` at a
/// time reusing its features.
torch::Tensor score_candidates(const InferenceNet& net, const torch::Tensor& depth3,
                               const torch::Tensor& extract_masks,
                               const torch::Tensor& support_masks, int batch = 16);

/// The same from each segment's mask once: `masks` [M, 1, H, W]; candidate i extracts
/// masks[pairs[i].first] and supports masks[pairs[i].second] (-1 = no support). Mask encoders
/// run once per mask, the depth-only parts of the decoder once per scene (see SceneTerms).
/// Returns p_C [N, H, W] (class 3) when `collapse_only`, else probabilities [N, 4, H, W].
/// `encode_ms` / `decode_ms` (optional) receive the time of the per-scene and per-mask parts
/// and of the per-candidate decoding. `outcomes` (optional, a model with outcome heads):
/// receives their probabilities [N, outcomes] (model/net.hpp, kOutcomes).
torch::Tensor score_pairs(const InferenceNet& net, const torch::Tensor& depth3,
                          const torch::Tensor& masks, const std::vector<std::pair<int, int>>& pairs,
                          int batch = 16, bool collapse_only = false, double* encode_ms = nullptr,
                          double* decode_ms = nullptr, torch::Tensor* outcomes = nullptr);

}  // namespace shelfpick::model
