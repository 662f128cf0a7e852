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

torch::Tensor CollapseNetImpl::forward(const torch::Tensor& depth3,
                                       const torch::Tensor& extract_mask,
                                       const torch::Tensor& support_mask) {
  return decode(encode_depth(depth3), extract_mask, support_mask);
}

std::int64_t parameter_count(const torch::nn::Module& m) {
  std::int64_t n = 0;
  for (const auto& p : m.parameters()) n += p.numel();
  return n;
}

}  // namespace shelfpick::model
