#include "train/evaluate.hpp"

#include <torch/torch.h>

#include <chrono>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/labels.hpp"
#include "dataset/reader.hpp"
#include "model/input.hpp"
#include "model/model_file.hpp"
#include "model/precision.hpp"
#include "train/trainer.hpp"

namespace shelfpick::train {

namespace fs = std::filesystem;

namespace {

/// BGR heat map of a probability image in [0, 1].
cv::Mat heatmap(const cv::Mat& p) {
  cv::Mat u8, colour;
  p.convertTo(u8, CV_8UC1, 255.0);
  cv::applyColorMap(u8, colour, cv::COLORMAP_JET);
  return colour;
}

void caption(cv::Mat& img, const std::string& text) {
  cv::putText(img, text, {4, 14}, cv::FONT_HERSHEY_SIMPLEX, 0.4, {255, 255, 255}, 1, cv::LINE_AA);
}

}  // namespace

EvalResult evaluate(const EvalConfig& c) {
  if (!(c.threshold > 0 && c.threshold < 1)) throw Error("--threshold: must be in (0, 1)");
  const torch::Device device = model::parse_device(c.device);
  model::set_threads(c.threads);
  model::CollapseNet net = model::load_model(c.model);
  net->to(device);
  net->eval();
  const Dataset data(c.data);
  if (data.size() == 0) throw Error(c.data.string() + ": the dataset has no samples");
  std::vector<std::size_t> chosen(data.size());
  for (std::size_t i = 0; i < chosen.size(); ++i) chosen[i] = i;
  if (c.samples > 0 && c.samples < chosen.size()) {
    Rng rng(derive_seed(c.seed, 0xe7a1));
    for (std::size_t i = chosen.size(); i > 1; --i) std::swap(chosen[i - 1], chosen[rng.below(i)]);
    chosen.resize(c.samples);
    std::sort(chosen.begin(), chosen.end());
  }
  if (!c.out.empty()) {
    std::error_code ec;
    fs::create_directories(c.out, ec);
    if (!fs::is_directory(c.out)) throw Error(c.out.string() + ": cannot create output folder");
  }

  EvalResult result;
  result.model_preset = net->config().preset;
  const model::PrecisionChoice precision = model::choose_precision(c.precision, device);
  result.precision = precision.reason;
  const model::PrecisionGuard autocast(precision.precision, device);
  const auto t0 = std::chrono::steady_clock::now();
  torch::NoGradGuard no_grad;
  int written = 0;
  for (std::size_t i : chosen) {
    const Sample s = data.sample(i);
    const std::string what = c.data.string() + " sample " + std::to_string(i);
    const torch::Tensor logits =
        net->forward(model::depth_input(s.depth, net->config(), what).to(device),
                     model::mask_input(s.extract_mask, net->config(), what).to(device),
                     model::mask_input(s.support_mask, net->config(), what).to(device))
            .to(torch::kFloat32);
    const torch::Tensor up = torch::nn::functional::interpolate(
        logits, torch::nn::functional::InterpolateFuncOptions()
                    .size(std::vector<std::int64_t>{s.label.rows, s.label.cols})
                    .mode(torch::kBilinear)
                    .align_corners(false));
    const torch::Tensor pred = predict_classes(up, c.threshold)[0].contiguous();
    const cv::Mat truth = s.label.isContinuous() ? s.label : s.label.clone();
    result.metrics.add(truth.ptr<std::uint8_t>(), pred.data_ptr<std::uint8_t>(), truth.total());
    if (!c.out.empty() && written < c.images) {
      const cv::Mat p_c = model::probability_image(torch::softmax(up, 1)[0][3], s.label.size());
      cv::Mat predicted(s.label.size(), CV_8UC1, pred.data_ptr<std::uint8_t>());
      cv::Mat shown = predicted.clone();  // E and S from the inputs, C from the prediction
      shown.setTo(kBackground, shown != kCollapse);
      shown.setTo(kSupport, s.support_mask > 0);
      shown.setTo(kExtract, s.extract_mask > 0);
      cv::Mat a = label_preview(s.depth, shown), b = heatmap(p_c),
              g = label_preview(s.depth, s.label);
      caption(a, "predicted C (p_C > " + std::to_string(c.threshold).substr(0, 4) + ")");
      caption(b, "p_C");
      caption(g, "ground truth");
      cv::Mat row;
      cv::hconcat(std::vector<cv::Mat>{a, b, g}, row);
      char name[64];
      std::snprintf(name, sizeof name, "sample_%06zu.png", i);
      write_png_atomic(c.out / name, row);
      ++written;
    }
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  result.images_per_s = chosen.size() / std::max(result.seconds, 1e-9);
  return result;
}

std::string format_table(const EvalResult& r) {
  const CollapseMetrics& m = r.metrics;
  std::ostringstream o;
  char line[256];
  std::snprintf(line, sizeof line, "samples %lld (%lld with no collapse in the ground truth)\n",
                static_cast<long long>(m.samples()), static_cast<long long>(m.empty_truth()));
  o << line;
  o << "class C           precision  recall     IoU\n";
  std::snprintf(line, sizeof line,
                "mean over samples %-10.3f %-10.3f %-10.3f (over %lld / %lld / %lld samples)\n",
                m.mean_precision(), m.mean_recall(), m.mean_iou(),
                static_cast<long long>(m.precision_samples()),
                static_cast<long long>(m.recall_samples()),
                static_cast<long long>(m.iou_samples()));
  o << line;
  const auto pooled = m.pooled();
  auto v = [](std::optional<double> x) { return x ? *x : 0.0; };
  std::snprintf(line, sizeof line, "pooled pixels     %-10.3f %-10.3f %-10.3f\n",
                v(pooled.precision()), v(pooled.recall()), v(pooled.iou()));
  o << line;
  std::snprintf(line, sizeof line, "false alarms on collapse-free samples: %lld of %lld\n",
                static_cast<long long>(m.empty_truth_false_alarms()),
                static_cast<long long>(m.empty_truth()));
  o << line << "confusion (rows: truth, columns: predicted; pixels)\n";
  const char* names = "BESC";
  o << "        B           E           S           C\n";
  for (int t = 0; t < 4; ++t) {
    std::snprintf(
        line, sizeof line, "%c  %11lld %11lld %11lld %11lld\n", names[t],
        static_cast<long long>(m.confusion()[t][0]), static_cast<long long>(m.confusion()[t][1]),
        static_cast<long long>(m.confusion()[t][2]), static_cast<long long>(m.confusion()[t][3]));
    o << line;
  }
  std::snprintf(line, sizeof line, "%.1f images/s, precision %s\n", r.images_per_s,
                r.precision.c_str());
  o << line;
  return o.str();
}

Json to_json(const EvalResult& r, const EvalConfig& c) {
  return {{"model", c.model.string()},      {"data", c.data.string()},
          {"threshold", c.threshold},       {"preset", r.model_preset},
          {"metrics", r.metrics.to_json()}, {"seconds", r.seconds},
          {"images_per_s", r.images_per_s}, {"precision", r.precision}};
}

}  // namespace shelfpick::train
