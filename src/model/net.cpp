#include "model/net.hpp"

#include <chrono>

#include <cmath>

#include "common/error.hpp"

namespace shelfpick::model {

namespace nn = torch::nn;

namespace {

std::array<int, 5> scaled(std::array<int, 5> base, double width) {
  for (int& c : base) c = std::max(1, static_cast<int>(std::lround(c * width)));
  return base;
}

nn::Conv2d conv3x3(int in, int out) { return nn::Conv2d(nn::Conv2dOptions(in, out, 3).padding(1)); }

}  // namespace

std::array<int, 5> ModelConfig::vgg_channels() const {
  return scaled({64, 128, 256, 512, 512}, width);
}
std::array<int, 5> ModelConfig::mask_channels() const {
  return scaled({16, 32, 32, 64, 128}, width);
}
std::array<int, 5> ModelConfig::decoder_channels() const {
  return scaled({384, 192, 96, 48, 32}, width);
}

void ModelConfig::validate(const std::string& context) const {
  if (!(width > 0 && width <= 4))
    throw Error(context + ": width must be in (0, 4], got " + std::to_string(width));
  if (input_height < 32 || input_width < 32 || input_height % 32 || input_width % 32)
    throw Error(context + ": input size must be a positive multiple of 32, got " +
                std::to_string(input_width) + " x " + std::to_string(input_height));
  if (!(depth_near_mm >= 0 && depth_far_mm > depth_near_mm))
    throw Error(context + ": depth range must satisfy 0 <= near < far (mm)");
  if (classes != std::vector<std::string>{"B", "E", "S", "C"})
    throw Error(context + ": classes must be [B, E, S, C]");
}

ModelConfig preset_config(const std::string& preset) {
  ModelConfig c;
  if (preset == "paper") {
    c.preset = "paper";
    c.width = 1;
    c.input_height = c.input_width = 256;
  } else if (preset == "lite") {
    c.preset = "lite";
    c.width = 0.25;
    c.input_height = c.input_width = 128;
  } else {
    throw Error("--preset: unknown preset '" + preset + "' (paper or lite)");
  }
  return c;
}

Json to_json(const ModelConfig& c) {
  return {{"preset", c.preset},
          {"width", c.width},
          {"input_height", c.input_height},
          {"input_width", c.input_width},
          {"depth_near_mm", c.depth_near_mm},
          {"depth_far_mm", c.depth_far_mm},
          {"classes", c.classes}};
}

ModelConfig model_config_from_json(const Json& j, const std::string& context) {
  const JsonReader r(j, context);
  ModelConfig c;
  c.preset = r.string("preset");
  c.width = r.number("width");
  c.input_height = static_cast<int>(r.integer("input_height"));
  c.input_width = static_cast<int>(r.integer("input_width"));
  c.depth_near_mm = r.number("depth_near_mm");
  c.depth_far_mm = r.number("depth_far_mm");
  c.classes.clear();
  for (const auto& v : r.array("classes")) {
    if (!v.is_string()) throw Error(context + ": classes must be strings");
    c.classes.push_back(v.get<std::string>());
  }
  r.finish();
  c.validate(context);
  return c;
}

CollapseNetImpl::CollapseNetImpl(const ModelConfig& config) : config_(config) {
  config_.validate("model config");
  // VGG-16 conv part with torchvision's indices: blocks of 2, 2, 3, 3, 3 convs.
  const auto vc = config_.vgg_channels();
  vgg_ = nn::Sequential();
  int in = 3;
  const int convs_per_block[5] = {2, 2, 3, 3, 3};
  for (int b = 0; b < 5; ++b) {
    for (int k = 0; k < convs_per_block[b]; ++k) {
      vgg_->push_back(conv3x3(in, vc[b]));
      vgg_->push_back(nn::ReLU(nn::ReLUOptions(true)));
      in = vc[b];
    }
    vgg_->push_back(nn::MaxPool2d(nn::MaxPool2dOptions(2).stride(2)));
  }
  register_module("vgg", vgg_);

  const auto mc = config_.mask_channels();
  auto mask_encoder = [&]() {
    nn::Sequential s;
    int c_in = 1;
    for (int c : mc) {
      s->push_back(conv3x3(c_in, c));
      s->push_back(nn::BatchNorm2d(c));
      s->push_back(nn::ReLU(nn::ReLUOptions(true)));
      s->push_back(nn::MaxPool2d(nn::MaxPool2dOptions(2).stride(2)));
      c_in = c;
    }
    return s;
  };
  extract_encoder_ = register_module("extract_encoder", mask_encoder());
  support_encoder_ = register_module("support_encoder", mask_encoder());

  // Decoder: five x2 up-sampling stages; stages 0-3 concatenate VGG pool4, pool3, pool2, pool1.
  const auto dc = config_.decoder_channels();
  int c_in = vc[4] + 2 * mc[4];
  for (int s = 0; s < 5; ++s) {
    Stage st;
    st.up = nn::ConvTranspose2d(nn::ConvTranspose2dOptions(c_in, dc[s], 2).stride(2));
    const int skip = s < 4 ? vc[3 - s] : 0;
    st.conv = nn::Sequential(conv3x3(dc[s] + skip, dc[s]), nn::BatchNorm2d(dc[s]),
                             nn::ReLU(nn::ReLUOptions(true)));
    register_module("up" + std::to_string(s), st.up);
    register_module("dec" + std::to_string(s), st.conv);
    stages_.push_back(st);
    c_in = dc[s];
  }
  head_ = register_module("head", nn::Conv2d(nn::Conv2dOptions(c_in, 4, 1)));
}

DepthFeatures CollapseNetImpl::encode_depth(const torch::Tensor& depth3) {
  DepthFeatures f;
  torch::Tensor x = depth3;
  int pool = 0;
  for (auto& layer : *vgg_) {  // layer by layer, capturing each max-pool's output
    x = layer.forward(x);
    if (layer.ptr()->as<nn::MaxPool2d>()) f.pools[pool++] = x;
  }
  return f;
}

torch::Tensor CollapseNetImpl::decode(const DepthFeatures& features,
                                      const torch::Tensor& extract_mask,
                                      const torch::Tensor& support_mask) {
  const auto batch = extract_mask.size(0);
  auto expand = [&](const torch::Tensor& t) {
    return t.size(0) == batch ? t : t.expand({batch, t.size(1), t.size(2), t.size(3)});
  };
  torch::Tensor x = torch::cat({expand(features.pools[4]), extract_encoder_->forward(extract_mask),
                                support_encoder_->forward(support_mask)},
                               1);
  for (int s = 0; s < 5; ++s) {
    x = stages_[s].up->forward(x);
    if (s < 4) x = torch::cat({x, expand(features.pools[3 - s])}, 1);
    x = stages_[s].conv->forward(x);
  }
  return head_->forward(x);
}

namespace {

/// Eval-mode batch norm as y = scale * x + shift.
std::pair<torch::Tensor, torch::Tensor> folded(const nn::BatchNorm2dImpl& bn) {
  const torch::Tensor scale = bn.weight / torch::sqrt(bn.running_var + bn.options.eps());
  return {scale, bn.bias - bn.running_mean * scale};
}

torch::Tensor channels_last(const torch::Tensor& t) {
  return t.contiguous(torch::MemoryFormat::ChannelsLast);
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

}  // namespace

CollapseNetImpl::SceneTerms CollapseNetImpl::scene_terms(const DepthFeatures& f) {
  torch::NoGradGuard no_grad;
  SceneTerms t;
  const auto& up = stages_[0].up;
  const std::int64_t c5 = f.pools[4].size(1);
  t.up0 = torch::conv_transpose2d(f.pools[4], up->weight.narrow(0, 0, c5), up->bias, 2);
  for (int s = 0; s < 5; ++s) {
    auto conv = stages_[s].conv[0]->as<nn::Conv2d>();
    const auto [scale, shift] = folded(*stages_[s].conv[1]->as<nn::BatchNorm2d>());
    const std::int64_t own = stages_[s].up->weight.size(1);
    t.conv[s] = channels_last(conv->weight.narrow(1, 0, own) * scale.view({-1, 1, 1, 1}));
    if (s < 4) {
      const torch::Tensor& skip = f.pools[3 - s];
      const torch::Tensor raw =
          torch::conv2d(skip, conv->weight.narrow(1, own, skip.size(1)), conv->bias, 1, 1);
      t.skip[s] = channels_last(raw * scale.view({1, -1, 1, 1}) + shift.view({1, -1, 1, 1}));
    } else {
      t.conv4_bias = conv->bias * scale + shift;
    }
    if (s > 0) {  // ConvTranspose2d weight [C_in, C_out, 2, 2] -> [C_in, (ky, kx, C_out)]
      const torch::Tensor& w = stages_[s].up->weight;
      t.up[s] = w.permute({0, 2, 3, 1}).reshape({w.size(0), -1}).contiguous();
      t.up_bias[s] = stages_[s].up->bias.repeat({4});
    }
  }
  const torch::Tensor w = head_->weight.flatten(1);  // [4, C]
  t.head = w.t().contiguous();
  t.head_bias = head_->bias;
  // p_C = 1 / (1 + sum_k exp(l_k - l_C)) over k = B, E, S.
  t.collapse = (w.narrow(0, 0, 3) - w.narrow(0, 3, 1)).t().contiguous();
  t.collapse_bias = head_->bias.narrow(0, 0, 3) - head_->bias.narrow(0, 3, 1);
  return t;
}

namespace {
torch::Tensor mask_term(nn::Sequential& encoder, const nn::ConvTranspose2d& up, std::int64_t offset,
                        const torch::Tensor& masks) {
  const torch::Tensor features = encoder->forward(masks);
  return torch::conv_transpose2d(features, up->weight.narrow(0, offset, features.size(1)), {}, 2);
}
}  // namespace

torch::Tensor CollapseNetImpl::extract_term(const torch::Tensor& masks) {
  return mask_term(extract_encoder_, stages_[0].up, config_.vgg_channels()[4], masks);
}

torch::Tensor CollapseNetImpl::support_term(const torch::Tensor& masks) {
  return mask_term(support_encoder_, stages_[0].up,
                   config_.vgg_channels()[4] + config_.mask_channels()[4], masks);
}

torch::Tensor CollapseNetImpl::decode_terms(const SceneTerms& t, const torch::Tensor& up0,
                                            bool collapse_only) {
  torch::NoGradGuard no_grad;
  torch::Tensor x = channels_last(up0);
  for (int s = 0; s < 5; ++s) {
    if (s > 0) x = up2x2(x, t.up[s], t.up_bias[s]);
    if (s < 4)
      x = torch::conv2d(x, t.conv[s], {}, 1, 1).add_(t.skip[s]).relu_();
    else
      x = torch::conv2d(x, t.conv[s], t.conv4_bias, 1, 1).relu_();
  }
  const std::int64_t n = x.size(0), h = x.size(2), w = x.size(3);
  if (collapse_only)
    return torch::addmm(t.collapse_bias, pixel_rows(x), t.collapse)
        .exp_()
        .sum(1)
        .add_(1)
        .reciprocal_()
        .view({n, h, w});
  return torch::softmax(torch::addmm(t.head_bias, pixel_rows(x), t.head).view({n, h, w, 4}), 3)
      .permute({0, 3, 1, 2})
      .contiguous();
}

torch::Tensor CollapseNetImpl::forward(const torch::Tensor& depth3,
                                       const torch::Tensor& extract_mask,
                                       const torch::Tensor& support_mask) {
  return decode(encode_depth(depth3), extract_mask, support_mask);
}

torch::Tensor score_candidates(CollapseNet& net, const torch::Tensor& depth3,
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

torch::Tensor score_pairs(CollapseNet& net, const torch::Tensor& depth3, const torch::Tensor& masks,
                          const std::vector<std::pair<int, int>>& pairs, int batch,
                          bool collapse_only, double* encode_ms, double* decode_ms) {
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
  net->eval();
  c10::InferenceMode inference;  // no autograd bookkeeping at all
  const torch::Device device = net->parameters().front().device();
  const auto scene = net->scene_terms(net->encode_depth(depth3.to(device)));
  const torch::Tensor all = masks.to(device);
  const torch::Tensor e_terms = net->extract_term(all);
  // Row m of the support terms is the empty mask ("no support").
  const torch::Tensor s_terms =
      net->support_term(torch::cat({all, torch::zeros_like(all[0]).unsqueeze(0)}));
  const bool cuda = device.is_cuda();
  if (cuda) torch::cuda::synchronize();
  if (encode_ms) *encode_ms += ms(t0);
  const auto t1 = Clock::now();
  std::vector<torch::Tensor> out;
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
    out.push_back(net->decode_terms(scene, up0, collapse_only));
  }
  torch::Tensor result = torch::cat(out);
  if (cuda) torch::cuda::synchronize();
  if (decode_ms) *decode_ms += ms(t1);
  return result;
}

std::int64_t parameter_count(const torch::nn::Module& m) {
  std::int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

}  // namespace shelfpick::model
