#include "model/segnet.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "common/atomic_file.hpp"
#include "common/error.hpp"

namespace shelfpick::model {

namespace fs = std::filesystem;

namespace {
constexpr int kMaxWorkingPx = 2048;  ///< a larger working image is refused (memory, time)
}

void SegNetConfig::validate(const std::string& context) const {
  if (!(focal_px >= 50 && focal_px <= 2000))
    throw Error(context + ": focal_px must be in 50..2000");
  if (channels < 4 || channels > 64) throw Error(context + ": channels must be in 4..64");
  if (!(scale_m > 0.01 && scale_m < 10)) throw Error(context + ": scale_m must be in 0.01..10");
}

Json to_json(const SegNetConfig& c) {
  return Json{{"focal_px", c.focal_px}, {"channels", c.channels}, {"scale_m", c.scale_m}};
}

SegNetConfig segnet_config_from_json(const Json& j, const std::string& context) {
  SegNetConfig c;
  try {
    c.focal_px = j.at("focal_px").get<double>();
    c.channels = j.at("channels").get<int>();
    c.scale_m = j.at("scale_m").get<double>();
  } catch (const Json::exception& e) {
    throw Error(context + ": not a segmenter config (" + e.what() + ")");
  }
  c.validate(context);
  return c;
}

namespace {

torch::nn::Sequential double_conv(int in, int out) {
  namespace nn = torch::nn;
  return nn::Sequential(nn::Conv2d(nn::Conv2dOptions(in, out, 3).padding(1).bias(false)),
                        nn::BatchNorm2d(out), nn::ReLU(true),
                        nn::Conv2d(nn::Conv2dOptions(out, out, 3).padding(1).bias(false)),
                        nn::BatchNorm2d(out), nn::ReLU(true));
}

constexpr int kLevels = 4;

}  // namespace

SegNetImpl::SegNetImpl(const SegNetConfig& config) : config_(config) {
  config_.validate("segmenter");
  int in = 4;
  for (int l = 0; l < kLevels; ++l) {
    const int out = config_.channels << l;
    down_.push_back(register_module("down" + std::to_string(l), double_conv(in, out)));
    in = out;
  }
  for (int l = kLevels - 2; l >= 0; --l) {
    const int out = config_.channels << l;
    up_.push_back(register_module("up" + std::to_string(l), double_conv(in + out, out)));
    in = out;
  }
  head_ = register_module("head", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, 5, 1)));
}

torch::Tensor SegNetImpl::forward(const torch::Tensor& x) {
  std::vector<torch::Tensor> skips;
  torch::Tensor h = x;
  for (int l = 0; l < kLevels; ++l) {
    if (l > 0) h = torch::max_pool2d(h, 2);
    h = down_[l]->forward(h);
    skips.push_back(h);
  }
  for (int i = 0; i < kLevels - 1; ++i) {
    const torch::Tensor& skip = skips[kLevels - 2 - i];
    h = torch::upsample_nearest2d(h, {skip.size(2), skip.size(3)});
    h = up_[i]->forward(torch::cat({h, skip.to(h.scalar_type())}, 1));
  }
  return head_->forward(h);
}

cv::Size segnet_working_size(int width, int height, double fx, const SegNetConfig& c) {
  const double f = c.focal_px / fx;
  return {std::max(1, static_cast<int>(std::lround(width * f))),
          std::max(1, static_cast<int>(std::lround(height * f)))};
}

std::optional<SegInput> segnet_input_if_any(const cv::Mat& depth_mm, const Intrinsics& k,
                                            const SegNetConfig& c, const std::string& what) {
  if (depth_mm.empty() || depth_mm.type() != CV_16UC1)
    throw Error(what + ": depth must be a 16-bit single-channel image (mm)");
  SegInput in;
  if (!(k.fx > 0)) throw Error(what + ": focal length must be > 0");
  in.scaled = segnet_working_size(depth_mm.cols, depth_mm.rows, k.fx, c);
  if (in.scaled.width > kMaxWorkingPx || in.scaled.height > kMaxWorkingPx)
    throw Error(what + ": at the segmenter's focal length (" + std::to_string(c.focal_px) +
                " px) the image would be " + std::to_string(in.scaled.width) + " x " +
                std::to_string(in.scaled.height) + " px, more than " +
                std::to_string(kMaxWorkingPx));
  in.factor = double(in.scaled.width) / depth_mm.cols;
  cv::Mat small;
  cv::resize(depth_mm, small, in.scaled, 0, 0, cv::INTER_NEAREST);
  const int padded = (in.scaled.height + 15) / 16 * 16;
  const int padded_w = (in.scaled.width + 15) / 16 * 16;
  // The working camera: pixel (u, v) of the scaled image looks along the input's pixel centre
  // ((u + 0.5) / f - 0.5, ...).
  const double fx = k.fx * in.factor, fy = k.fy * in.factor;
  const double cx = (k.cx + 0.5) * in.factor - 0.5, cy = (k.cy + 0.5) * in.factor - 0.5;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  in.points = cv::Mat(small.size(), CV_32FC3, cv::Scalar(nan, nan, nan));
  std::vector<float> xs, ys, zs;
  for (int v = 0; v < small.rows; ++v)
    for (int u = 0; u < small.cols; ++u) {
      const int d = small.at<std::uint16_t>(v, u);
      if (d == 0) continue;
      const float z = d / 1000.0f;
      const cv::Vec3f p{float((u - cx) * z / fx), float((v - cy) * z / fy), z};
      in.points.at<cv::Vec3f>(v, u) = p;
      xs.push_back(p[0]), ys.push_back(p[1]), zs.push_back(p[2]);
    }
  if (zs.empty()) return std::nullopt;
  const auto median = [](std::vector<float>& a) {
    std::nth_element(a.begin(), a.begin() + a.size() / 2, a.end());
    return double(a[a.size() / 2]);
  };
  in.centre = {median(xs), median(ys), median(zs)};
  torch::Tensor x = torch::zeros({1, 4, padded, padded_w});
  auto a = x.accessor<float, 4>();
  const float s = static_cast<float>(1.0 / c.scale_m);
  for (int v = 0; v < small.rows; ++v)
    for (int u = 0; u < small.cols; ++u) {
      const cv::Vec3f& p = in.points.at<cv::Vec3f>(v, u);
      if (!std::isfinite(p[2])) continue;
      a[0][0][v][u] = (p[0] - float(in.centre.x)) * s;
      a[0][1][v][u] = (p[1] - float(in.centre.y)) * s;
      a[0][2][v][u] = (p[2] - float(in.centre.z)) * s;
      a[0][3][v][u] = 1;
    }
  in.x = x;
  return in;
}

SegInput segnet_input(const cv::Mat& depth_mm, const Intrinsics& k, const SegNetConfig& c,
                      const std::string& what) {
  std::optional<SegInput> in = segnet_input_if_any(depth_mm, k, c, what);
  if (!in) {
    const cv::Size scaled = segnet_working_size(depth_mm.cols, depth_mm.rows, k.fx, c);
    throw Error(what + ": depth image has no valid pixel at the segmenter's working size (" +
                std::to_string(scaled.width) + " x " + std::to_string(scaled.height) +
                " px): all 0, or too few returns");
  }
  return std::move(*in);
}

namespace {
constexpr const char* kFormat = "shelfpick-segmenter";
constexpr std::int64_t kVersion = 1;
}  // namespace

void save_segnet(SegNet& net, const fs::path& path) {
  torch::serialize::OutputArchive archive;
  archive.write("format", c10::IValue(std::string(kFormat)));
  archive.write("version", c10::IValue(kVersion));
  archive.write("config", c10::IValue(to_json(net->config()).dump()));
  torch::serialize::OutputArchive weights;
  net->to(torch::kCPU);
  net->save(weights);
  archive.write("net", weights);
  std::ostringstream bytes;
  archive.save_to(bytes);
  write_file_atomic(path, bytes.str());
}

SegNet load_segnet(const fs::path& path) {
  const std::string what = path.string();
  if (!fs::exists(path)) throw Error(what + ": no such file");
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(what);
  } catch (const c10::Error&) {
    throw Error(what + ": not a LibTorch archive (not a segmenter model)");
  }
  c10::IValue format, config;
  if (!archive.try_read("format", format) || !format.isString() || format.toStringRef() != kFormat)
    throw Error(what + ": not a shelfpick segmenter model (format is not '" + std::string(kFormat) +
                "')");
  if (!archive.try_read("config", config) || !config.isString())
    throw Error(what + ": segmenter model has no config");
  SegNet net(segnet_config_from_json(parse_json(config.toStringRef(), what), what));
  torch::serialize::InputArchive weights;
  if (!archive.try_read("net", weights)) throw Error(what + ": segmenter model has no weights");
  try {
    net->load(weights);
  } catch (const c10::Error& e) {
    throw Error(what + ": segmenter weights do not match its config (" +
                std::string(e.what_without_backtrace()).substr(0, 120) + ")");
  }
  net->eval();
  return net;
}

}  // namespace shelfpick::model
