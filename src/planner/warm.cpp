// Warm planners: the network run at every input shape before the first real plan.
#include "planner/planner.hpp"

#include <algorithm>
#include <vector>

#include "camera/camera.hpp"

namespace shelfpick::planner {

namespace {

/// A rendered pile of three boxes from the training camera: what warms each worker.
PlanInput warm_up_input(const CameraConfig& camera) {
  Scene s;
  s.objects = {{"box", {0.08, 0.1, 0.06}, {{-0.06, 0.15, 0.03}, Quat{}}},
               {"box", {0.08, 0.1, 0.06}, {{0.03, 0.15, 0.03}, Quat{}}},
               {"box", {0.08, 0.1, 0.06}, {{-0.015, 0.15, 0.09}, Quat{}}}};
  PlanInput in;
  in.camera = camera;
  in.depth = render(s, camera).depth;
  return in;
}

/// The network's first pass at each input shape is slow and allocates (oneDNN builds and caches
/// a primitive per shape): a service would get slower and grow for its first requests. So each
/// worker's network runs once at every mask-encoder batch (1 to kMaxWarmMasks segments) and
/// every decoder batch (1 to `batch` candidates) before the first request.
constexpr int kMaxWarmMasks = 12;
void warm_up_shapes(CandidateScorer& scorer, const cv::Mat& depth, int batch) {
  std::vector<cv::Mat> masks;
  for (int k = 0; k < kMaxWarmMasks; ++k) {
    cv::Mat m = cv::Mat::zeros(depth.size(), CV_8UC1);
    const int w = std::max(1, depth.cols / (2 * kMaxWarmMasks));
    m(cv::Rect(k * depth.cols / kMaxWarmMasks, depth.rows / 2, w, std::min(w, depth.rows / 2)))
        .setTo(255);
    masks.push_back(m);
  }
  Timing t;
  for (int k = 1; k <= kMaxWarmMasks; ++k)
    scorer.score(depth, std::vector<cv::Mat>(masks.begin(), masks.begin() + k), {{0, -1}}, t);
  std::vector<std::pair<int, int>> pairs;
  for (int b = 1; b <= batch; ++b) {
    pairs.emplace_back(b % 2, (b + 1) % 3 - 1);
    scorer.score(depth, {masks[0], masks[1]}, pairs, t);
  }
}

}  // namespace

std::unique_ptr<Planner> warm_planner(const std::string& model_path, const std::string& device,
                                      model::Precision precision, const PlannerConfig& config) {
  auto scorer = network_scorer(model_path, device, config.batch, true, precision);
  const PlanInput warm = warm_up_input(config.training_camera);
  warm_up_shapes(*scorer, warm.depth, config.batch);
  auto planner = std::make_unique<Planner>(std::move(scorer), config);
  // And whole plans (segmentation, pictures' buffers).
  for (int i = 0; i < 2; ++i) planner->plan(warm);
  return planner;
}

}  // namespace shelfpick::planner
