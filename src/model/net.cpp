#include "model/net.hpp"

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

/// The outcome heads' logits from the decoder's first stage: its mean and max per channel.
torch::Tensor outcome_logits(nn::Sequential& heads, const torch::Tensor& stage0) {
  return heads->forward(torch::cat({stage0.mean({2, 3}), stage0.amax({2, 3})}, 1));
}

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
    throw Error(context + ": width must be in (0, 4], got " + number_text(width));
  if (input_height < 32 || input_width < 32 || input_height % 32 || input_width % 32)
    throw Error(context + ": input size must be a positive multiple of 32, got " +
                std::to_string(input_width) + " x " + std::to_string(input_height));
  if (!(depth_near_mm >= 0 && depth_far_mm > depth_near_mm))
    throw Error(context + ": depth range must satisfy 0 <= near < far (mm)");
  if (classes != std::vector<std::string>{"B", "E", "S", "C"})
    throw Error(context + ": classes must be [B, E, S, C]");
  if (outcomes < 0 || outcomes > static_cast<int>(kOutcomes.size()))
    throw Error(context + ": outcomes must be in [0, 3], got " + std::to_string(outcomes));
  if (outcome_hidden < 1 || outcome_hidden > 4096)
    throw Error(context + ": outcome_hidden must be in [1, 4096]");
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
          {"classes", c.classes},
          {"outcomes", c.outcomes},
          {"outcome_hidden", c.outcome_hidden}};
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
  // Absent in the model files before issue 38: no outcome heads.
  c.outcomes = r.int_in("outcomes", 0, 0, static_cast<long long>(kOutcomes.size()));
  c.outcome_hidden = r.int_in("outcome_hidden", 64, 1, 4096);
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
  if (config_.outcomes > 0)  // registered last: older models' tensors keep their order
    outcome_ = register_module(
        "outcome", nn::Sequential(nn::Linear(2 * dc[0], config_.outcome_hidden),
                                  nn::ReLU(nn::ReLUOptions(true)),
                                  nn::Linear(config_.outcome_hidden, config_.outcomes)));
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

NetOutput CollapseNetImpl::decode_from(torch::Tensor x, const std::array<torch::Tensor, 4>& skips) {
  NetOutput out;
  for (int s = 0; s < 5; ++s) {
    x = stages_[s].up->forward(x);
    if (s < 4) x = torch::cat({x, skips[s]}, 1);
    x = stages_[s].conv->forward(x);
    if (s == 0 && outcome_) out.outcome = outcome_logits(outcome_, x);
  }
  out.logits = head_->forward(x);
  return out;
}

NetOutput CollapseNetImpl::decode_all(const DepthFeatures& features,
                                      const torch::Tensor& extract_mask,
                                      const torch::Tensor& support_mask) {
  const auto batch = extract_mask.size(0);
  auto expand = [&](const torch::Tensor& t) {
    return t.size(0) == batch ? t : t.expand({batch, t.size(1), t.size(2), t.size(3)});
  };
  const torch::Tensor x =
      torch::cat({expand(features.pools[4]), extract_encoder_->forward(extract_mask),
                  support_encoder_->forward(support_mask)},
                 1);
  std::array<torch::Tensor, 4> skips;
  for (int s = 0; s < 4; ++s) skips[s] = expand(features.pools[3 - s]);
  return decode_from(x, skips);
}

torch::Tensor CollapseNetImpl::decode(const DepthFeatures& features,
                                      const torch::Tensor& extract_mask,
                                      const torch::Tensor& support_mask) {
  return decode_all(features, extract_mask, support_mask).logits;
}

torch::Tensor CollapseNetImpl::forward(const torch::Tensor& depth3,
                                       const torch::Tensor& extract_mask,
                                       const torch::Tensor& support_mask) {
  return decode(encode_depth(depth3), extract_mask, support_mask);
}

NetOutput CollapseNetImpl::forward_all(const torch::Tensor& depth3,
                                       const torch::Tensor& extract_mask,
                                       const torch::Tensor& support_mask) {
  return decode_all(encode_depth(depth3), extract_mask, support_mask);
}

NetOutput CollapseNetImpl::forward_pairs(const PairBatch& b) {
  const std::size_t n = b.pile.size();
  if (n == 0 || b.extract.size() != n || b.support.size() != n)
    throw Error("pile batch: as many piles, targets and supports as candidates are needed");
  const std::int64_t m = b.masks.size(0);
  for (std::size_t i = 0; i < n; ++i)
    if (b.pile[i] < 0 || b.pile[i] >= b.depth3.size(0) || b.extract[i] < 0 || b.extract[i] >= m ||
        b.support[i] < -1 || b.support[i] >= m)
      throw Error("pile batch: an index is out of range");
  const torch::Device device = b.depth3.device();
  auto index = [&](const std::vector<std::int64_t>& v) {
    return torch::tensor(v, torch::TensorOptions().dtype(torch::kLong)).to(device);
  };
  const DepthFeatures f = encode_depth(b.depth3);
  const torch::Tensor pile = index(b.pile);
  // Row m of the masks is the empty one (no support).
  const torch::Tensor masks = torch::cat({b.masks, torch::zeros_like(b.masks[0]).unsqueeze(0)});
  std::vector<std::int64_t> support = b.support;
  for (auto& s : support)
    if (s < 0) s = m;
  const torch::Tensor e = extract_encoder_->forward(masks).index_select(0, index(b.extract));
  const torch::Tensor s = support_encoder_->forward(masks).index_select(0, index(support));
  torch::Tensor x = torch::cat({f.pools[4].index_select(0, pile), e, s}, 1);
  // Each stage's conv acts linearly on [up-sampled x, skip]: its skip part is convolved once
  // per pile and gathered per candidate (the split InferenceNet makes for scoring), the rest
  // per candidate. The same sums as decode_from's, in fewer operations.
  namespace F = torch::nn::functional;
  NetOutput out;
  for (int k = 0; k < 5; ++k) {
    Stage& st = stages_[k];
    x = st.up->forward(x);
    auto& conv = *st.conv[0]->as<nn::Conv2d>();
    if (k < 4) {
      const std::int64_t own = x.size(1);
      const torch::Tensor pool = f.pools[3 - k];
      const torch::Tensor skip = F::conv2d(pool, conv.weight.narrow(1, own, pool.size(1)),
                                           F::Conv2dFuncOptions().padding(1))
                                     .index_select(0, pile);
      x = F::conv2d(x, conv.weight.narrow(1, 0, own),
                    F::Conv2dFuncOptions().bias(conv.bias).padding(1)) +
          skip;
    } else {
      x = conv.forward(x);
    }
    x = st.conv[2]->as<nn::ReLU>()->forward(st.conv[1]->as<nn::BatchNorm2d>()->forward(x));
    if (k == 0 && outcome_) out.outcome = outcome_logits(outcome_, x);
  }
  out.logits = head_->forward(x);
  return out;
}

std::int64_t parameter_count(const torch::nn::Module& m) {
  std::int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

}  // namespace shelfpick::model
