#include "model/inference.hpp"

#include <chrono>

#include "common/error.hpp"

namespace shelfpick::model {

namespace nn = torch::nn;

namespace {

torch::Tensor channels_last(const torch::Tensor& t) {
  return t.contiguous(torch::MemoryFormat::ChannelsLast);
}

/// Eval-mode batch norm as y = scale * x + shift.
std::pair<torch::Tensor, torch::Tensor> folded(const nn::BatchNorm2dImpl& bn) {
  const torch::Tensor scale = bn.weight / torch::sqrt(bn.running_var + bn.options.eps());
  return {scale, bn.bias - bn.running_mean * scale};
}

/// [N, C, h, w] -> [N*h*w, C] rows of channels (a view when `x` is channels-last).
torch::Tensor pixel_rows(const torch::Tensor& x) {
  return x.permute({0, 2, 3, 1}).reshape({-1, x.size(1)});
}

/// Transposed convolution, kernel 2, stride 2, as one matrix product: `w` [C, 2*2*O] with
/// columns (ky, kx, o). Returns [N, O, 2h, 2w] in channels-last layout.
torch::Tensor up2x2(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& bias) {
  const std::int64_t n = x.size(0), h = x.size(2), wd = x.size(3), o = w.size(1) / 4;
  return torch::addmm(bias, pixel_rows(x), w)
      .view({n, h, wd, 2, 2, o})
      .permute({0, 1, 3, 2, 4, 5})
      .reshape({n, 2 * h, 2 * wd, o})
      .permute({0, 3, 1, 2});
}

torch::Tensor max_pool(const torch::Tensor& x) { return torch::max_pool2d(x, 2, 2); }

torch::Device device_of(const nn::Module& net) {
  const auto params = net.parameters();
  return params.empty() ? torch::Device(torch::kCPU) : params.front().device();
}

}  // namespace

torch::Tensor InferenceNet::Conv::operator()(const torch::Tensor& x) const {
  return torch::conv2d(x, weight, bias, 1, 1).relu_();
}

InferenceNet::InferenceNet(CollapseNetImpl& net) : config_(net.config()), device_(device_of(net)) {
  torch::NoGradGuard no_grad;
  // VGG: conv + ReLU layers, each block closed by a max-pool.
  int block = 0;
  for (auto& layer : *net.vgg_) {
    if (auto* conv = layer.ptr()->as<nn::Conv2d>())
      vgg_[block].push_back({channels_last(conv->weight.clone()), conv->bias.clone()});
    else if (layer.ptr()->as<nn::MaxPool2d>())
      ++block;
  }
  // Mask encoders: (conv, batch norm, ReLU, max-pool) x 5.
  auto mask_encoder = [](nn::Sequential& encoder) {
    std::vector<Conv> out;
    for (std::size_t i = 0; i + 1 < encoder->size(); i += 4) {
      const auto& conv = *encoder[i]->as<nn::Conv2d>();
      const auto [scale, shift] = folded(*encoder[i + 1]->as<nn::BatchNorm2d>());
      out.push_back(
          {channels_last(conv.weight * scale.view({-1, 1, 1, 1})), conv.bias * scale + shift});
    }
    return out;
  };
  extract_encoder_ = mask_encoder(net.extract_encoder_);
  support_encoder_ = mask_encoder(net.support_encoder_);
  // Stage 0's transposed conv takes [pool5, E features, S features].
  const auto vc = config_.vgg_channels();
  const auto mc = config_.mask_channels();
  const torch::Tensor& w0 = net.stages_[0].up->weight;
  up0_depth_ = w0.narrow(0, 0, vc[4]).clone();
  up0_extract_ = w0.narrow(0, vc[4], mc[4]).clone();
  up0_support_ = w0.narrow(0, vc[4] + mc[4], mc[4]).clone();
  up0_bias_ = net.stages_[0].up->bias.clone();
  for (int s = 0; s < 5; ++s) {
    auto& stage = net.stages_[s];
    const auto& conv = *stage.conv[0]->as<nn::Conv2d>();
    const auto [scale, shift] = folded(*stage.conv[1]->as<nn::BatchNorm2d>());
    const std::int64_t own = stage.up->weight.size(1);
    const torch::Tensor scale4 = scale.view({-1, 1, 1, 1});
    conv_[s] = channels_last(conv.weight.narrow(1, 0, own) * scale4);
    if (s < 4) {  // its skip input is VGG's pool 4 - s
      skip_weight_[s] = channels_last(conv.weight.narrow(1, own, vc[3 - s]) * scale4);
      skip_bias_[s] = conv.bias * scale + shift;
    } else {
      conv4_bias_ = conv.bias * scale + shift;
    }
    if (s > 0) {  // ConvTranspose2d weight [C_in, C_out, 2, 2] -> [C_in, (ky, kx, C_out)]
      const torch::Tensor& w = stage.up->weight;
      up_[s] = w.permute({0, 2, 3, 1}).reshape({w.size(0), -1}).contiguous();
      up_bias_[s] = stage.up->bias.repeat({4});
    }
  }
  const torch::Tensor w = net.head_->weight.flatten(1);  // [4, C]
  head_ = w.t().contiguous();
  head_bias_ = net.head_->bias.clone();
  // p_C = 1 / (1 + sum_k exp(l_k - l_C)) over k = B, E, S.
  collapse_ = (w.narrow(0, 0, 3) - w.narrow(0, 3, 1)).t().contiguous();
  collapse_bias_ = net.head_->bias.narrow(0, 0, 3) - net.head_->bias.narrow(0, 3, 1);
  if (net.outcome_) {
    const auto& l1 = *net.outcome_[0]->as<nn::Linear>();
    const auto& l2 = *net.outcome_[2]->as<nn::Linear>();
    outcome1_ = l1.weight.t().contiguous(), outcome1_bias_ = l1.bias.clone();
    outcome2_ = l2.weight.t().contiguous(), outcome2_bias_ = l2.bias.clone();
  }
}

DepthFeatures InferenceNet::encode_depth(const torch::Tensor& depth3) const {
  torch::NoGradGuard no_grad;
  DepthFeatures f;
  torch::Tensor x = channels_last(depth3);
  for (int b = 0; b < 5; ++b) {
    for (const Conv& conv : vgg_[b]) x = conv(x);
    f.pools[b] = x = max_pool(x);
  }
  return f;
}

InferenceNet::SceneTerms InferenceNet::scene_terms(const DepthFeatures& f) const {
  torch::NoGradGuard no_grad;
  SceneTerms t;
  t.up0 = torch::conv_transpose2d(f.pools[4], up0_depth_, up0_bias_, 2);
  for (int s = 0; s < 4; ++s)
    t.skip[s] = torch::conv2d(f.pools[3 - s], skip_weight_[s], skip_bias_[s], 1, 1);
  return t;
}

torch::Tensor InferenceNet::mask_term(const std::vector<Conv>& encoder, const torch::Tensor& up,
                                      const torch::Tensor& masks) {
  torch::NoGradGuard no_grad;
  torch::Tensor x = channels_last(masks);
  for (const Conv& conv : encoder) x = max_pool(conv(x));
  return torch::conv_transpose2d(x, up, {}, 2);
}

torch::Tensor InferenceNet::extract_term(const torch::Tensor& masks) const {
  return mask_term(extract_encoder_, up0_extract_, masks);
}

torch::Tensor InferenceNet::support_term(const torch::Tensor& masks) const {
  return mask_term(support_encoder_, up0_support_, masks);
}

torch::Tensor InferenceNet::decode(const SceneTerms& t, const torch::Tensor& up0,
                                   bool collapse_only, torch::Tensor* outcome) const {
  torch::NoGradGuard no_grad;
  torch::Tensor x = channels_last(up0);
  for (int s = 0; s < 5; ++s) {
    if (s > 0) x = up2x2(x, up_[s], up_bias_[s]);
    if (s < 4)
      x = torch::conv2d(x, conv_[s], {}, 1, 1).add_(t.skip[s]).relu_();
    else
      x = torch::conv2d(x, conv_[s], conv4_bias_, 1, 1).relu_();
    if (s == 0 && outcome && outcome1_.defined()) {  // the heads ride on stage 0's features
      const torch::Tensor pooled = torch::cat({x.mean({2, 3}), x.amax({2, 3})}, 1);
      *outcome = torch::addmm(outcome2_bias_,
                              torch::addmm(outcome1_bias_, pooled, outcome1_).relu_(), outcome2_)
                     .sigmoid_();
    }
  }
  const std::int64_t n = x.size(0), h = x.size(2), w = x.size(3);
  if (collapse_only)
    return torch::addmm(collapse_bias_, pixel_rows(x), collapse_)
        .exp_()
        .sum(1)
        .add_(1)
        .reciprocal_()
        .view({n, h, w});
  return torch::softmax(torch::addmm(head_bias_, pixel_rows(x), head_).view({n, h, w, 4}), 3)
      .permute({0, 3, 1, 2})
      .contiguous();
}

torch::Tensor InferenceNet::predict(const torch::Tensor& depth3, const torch::Tensor& extract_mask,
                                    const torch::Tensor& support_mask) const {
  const SceneTerms t = scene_terms(encode_depth(depth3));
  return decode(t, t.up0 + extract_term(extract_mask) + support_term(support_mask));
}

torch::Tensor score_candidates(const InferenceNet& net, const torch::Tensor& depth3,
                               const torch::Tensor& extract_masks,
                               const torch::Tensor& support_masks, int batch) {
  if (extract_masks.size(0) != support_masks.size(0))
    throw Error("scoring: as many E masks as S masks are needed");
  const std::int64_t n = extract_masks.size(0);
  std::vector<std::pair<int, int>> pairs;
  for (std::int64_t i = 0; i < n; ++i)
    pairs.emplace_back(static_cast<int>(i), static_cast<int>(n + i));
  return score_pairs(net, depth3, torch::cat({extract_masks, support_masks}), pairs, batch);
}

torch::Tensor score_pairs(const InferenceNet& net, const torch::Tensor& depth3,
                          const torch::Tensor& masks, const std::vector<std::pair<int, int>>& pairs,
                          int batch, bool collapse_only, double* encode_ms, double* decode_ms,
                          torch::Tensor* outcomes) {
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  };
  const auto t0 = Clock::now();
  if (batch < 1) throw Error("scoring: batch must be >= 1");
  if (pairs.empty()) return torch::empty({0});
  const std::int64_t m = masks.size(0);
  for (const auto& [e, s] : pairs)
    if (e < 0 || e >= m || s < -1 || s >= m) throw Error("scoring: mask index out of range");
  c10::InferenceMode inference;  // no autograd bookkeeping at all
  const torch::Device device = net.device();
  const auto scene = net.scene_terms(net.encode_depth(depth3.to(device)));
  const torch::Tensor all = masks.to(device);
  const torch::Tensor e_terms = net.extract_term(all);
  // Row m of the support terms is the empty mask ("no support").
  const torch::Tensor s_terms =
      net.support_term(torch::cat({all, torch::zeros_like(all[0]).unsqueeze(0)}));
  const bool cuda = device.is_cuda();
  if (cuda) torch::cuda::synchronize();
  if (encode_ms) *encode_ms += ms(t0);
  const auto t1 = Clock::now();
  std::vector<torch::Tensor> out, heads;
  const std::int64_t n = static_cast<std::int64_t>(pairs.size());
  // Equal batches of at most `batch` (36 at 16 -> 12, 12, 12 rather than 16, 16, 4).
  const std::int64_t batches = (n + batch - 1) / batch;
  const std::int64_t size = (n + batches - 1) / batches;
  for (std::int64_t i = 0; i < n; i += size) {
    const std::int64_t len = std::min<std::int64_t>(size, n - i);
    std::vector<std::int64_t> ei, si;
    for (std::int64_t k = i; k < i + len; ++k) {
      ei.push_back(pairs[k].first);
      si.push_back(pairs[k].second < 0 ? m : pairs[k].second);
    }
    const auto opts = torch::TensorOptions().dtype(torch::kLong).device(device);
    const torch::Tensor up0 = scene.up0 + e_terms.index_select(0, torch::tensor(ei, opts)) +
                              s_terms.index_select(0, torch::tensor(si, opts));
    torch::Tensor head;
    out.push_back(net.decode(scene, up0, collapse_only, outcomes ? &head : nullptr));
    if (head.defined()) heads.push_back(head);
  }
  torch::Tensor result = torch::cat(out);
  if (outcomes) *outcomes = heads.empty() ? torch::Tensor() : torch::cat(heads);
  if (cuda) torch::cuda::synchronize();
  if (decode_ms) *decode_ms += ms(t1);
  return result;
}

}  // namespace shelfpick::model
