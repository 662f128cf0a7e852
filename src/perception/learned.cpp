#include "perception/learned.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "common/error.hpp"
#include "model/input.hpp"
#include "model/precision.hpp"
#include "perception/stages.hpp"

namespace shelfpick::perception {

namespace fs = std::filesystem;

fs::path default_segmenter_path() {
  return fs::path(SHELFPICK_SOURCE_DIR) / "models/segmenter/best.segmenter";
}

LearnedSegmenter::LearnedSegmenter(const fs::path& model, int threads) : path_(model) {
  net_ = model::load_segnet(model);
  config_ = net_->config();
  if (threads > 0) model::set_threads(threads);
  bf16_ = model::cpu_has_bf16();
}

LearnedOutputs LearnedSegmenter::predict(const cv::Mat& depth_mm, const Intrinsics& k,
                                         const std::string& what) const {
  const model::SegInput in = model::segnet_input(depth_mm, k, config_, what);
  torch::Tensor out;
  {
    const std::lock_guard<std::mutex> lock(mu_);
    torch::NoGradGuard no_grad;
    const model::PrecisionGuard autocast(bf16_ ? model::Precision::bf16 : model::Precision::fp32,
                                         torch::kCPU);
    out = net_->forward(in.x);
  }
  out = out.to(torch::kFloat);
  return learned_outputs(in, depth_mm.size(), torch::sigmoid(out[0][0]), torch::sigmoid(out[0][4]),
                         out[0].narrow(0, 1, 3), config_.scale_m);
}

LearnedOutputs learned_outputs(const model::SegInput& in, const cv::Size& input,
                               const torch::Tensor& foreground, const torch::Tensor& boundary,
                               const torch::Tensor& offset, double scale_m) {
  const int h = in.scaled.height, w = in.scaled.width;
  LearnedOutputs o;
  o.input = input;
  o.foreground = cv::Mat(h, w, CV_32FC1);
  o.boundary = cv::Mat(h, w, CV_32FC1);
  o.votes = cv::Mat(h, w, CV_32FC3);
  o.depth = cv::Mat(h, w, CV_32FC1, cv::Scalar(0));
  const torch::Tensor fg = foreground.to(torch::kFloat).contiguous(),
                      bd = boundary.to(torch::kFloat).contiguous(),
                      off = offset.to(torch::kFloat).contiguous();
  auto f = fg.accessor<float, 2>(), b = bd.accessor<float, 2>();
  auto a = off.accessor<float, 3>();
  const float s = static_cast<float>(scale_m);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      o.foreground.at<float>(v, u) = f[v][u];
      o.boundary.at<float>(v, u) = b[v][u];
      const cv::Vec3f& p = in.points.at<cv::Vec3f>(v, u);
      if (std::isfinite(p[2])) o.depth.at<float>(v, u) = p[2];
      o.votes.at<cv::Vec3f>(v, u) = {p[0] + a[0][v][u] * s, p[1] + a[1][v][u] * s,
                                     p[2] + a[2][v][u] * s};
    }
  return o;
}

namespace {

int find(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

double dist(const cv::Vec3f& a, const cv::Vec3f& b) { return cv::norm(a - b); }

cv::Vec3f median_of(std::vector<cv::Vec3f> votes) {
  cv::Vec3f m;
  for (int d = 0; d < 3; ++d) {
    std::vector<float> x(votes.size());
    for (std::size_t i = 0; i < votes.size(); ++i) x[i] = votes[i][d];
    std::nth_element(x.begin(), x.begin() + x.size() / 2, x.end());
    m[d] = x[x.size() / 2];
  }
  return m;
}

/// Two-means of `votes` (deterministic: started from the vote farthest from the median and the
/// one farthest from that). Returns each vote's cluster and the two centres.
std::vector<int> two_means(const std::vector<cv::Vec3f>& votes, cv::Vec3f& c0, cv::Vec3f& c1) {
  const cv::Vec3f m = median_of(votes);
  std::size_t a = 0, b = 0;
  for (std::size_t i = 0; i < votes.size(); ++i)
    if (dist(votes[i], m) > dist(votes[a], m)) a = i;
  for (std::size_t i = 0; i < votes.size(); ++i)
    if (dist(votes[i], votes[a]) > dist(votes[b], votes[a])) b = i;
  c0 = votes[a], c1 = votes[b];
  std::vector<int> side(votes.size(), 0);
  for (int it = 0; it < 10; ++it) {
    cv::Vec3d s0(0, 0, 0), s1(0, 0, 0);
    int n0 = 0, n1 = 0;
    for (std::size_t i = 0; i < votes.size(); ++i) {
      side[i] = dist(votes[i], c1) < dist(votes[i], c0);
      (side[i] ? s1 : s0) += cv::Vec3d(votes[i]);
      (side[i] ? n1 : n0)++;
    }
    if (n0 == 0 || n1 == 0) break;
    c0 = cv::Vec3f(s0 / n0), c1 = cv::Vec3f(s1 / n1);
  }
  return side;
}

}  // namespace

cv::Mat group_instances(const LearnedOutputs& out, const LearnedGrouping& g) {
  const cv::Mat fg = out.foreground > 0.5f;
  const cv::Mat seed = fg & (out.boundary <= 0.5f);
  cv::Mat cc, stats, centroids;
  const int n = cv::connectedComponentsWithStats(seed, cc, stats, centroids, 8, CV_32S);
  // 2. Seeds and their centres.
  std::vector<std::vector<cv::Vec3f>> votes(n);
  for (int v = 0; v < cc.rows; ++v)
    for (int u = 0; u < cc.cols; ++u) {
      const int c = cc.at<int>(v, u);
      const cv::Vec3f& p = out.votes.at<cv::Vec3f>(v, u);
      if (c > 0 && std::isfinite(p[2])) votes[c].push_back(p);
    }
  std::vector<bool> is_seed(n, false);
  std::vector<cv::Vec3f> centre(n);
  for (int c = 1; c < n; ++c) {
    is_seed[c] = stats.at<int>(c, cv::CC_STAT_AREA) >= g.min_seed_px;
    if (is_seed[c] && !votes[c].empty()) centre[c] = median_of(votes[c]);
  }
  // 3. Seeds voting for one centre are one object.
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  for (int a = 1; a < n; ++a)
    for (int b = a + 1; b < n; ++b)
      if (is_seed[a] && is_seed[b] && !votes[a].empty() && !votes[b].empty() &&
          dist(centre[a], centre[b]) < g.merge_m)
        parent[find(parent, b)] = find(parent, a);
  std::vector<int> object_of(n, -1);
  int objects = 0;
  for (int c = 1; c < n; ++c)
    if (is_seed[c] && find(parent, c) == c) object_of[c] = objects++;
  cv::Mat label(cc.size(), CV_32SC1, cv::Scalar(-1));
  for (int v = 0; v < cc.rows; ++v)
    for (int u = 0; u < cc.cols; ++u) {
      const int c = cc.at<int>(v, u);
      if (c > 0 && is_seed[c]) label.at<int>(v, u) = object_of[find(parent, c)];
    }
  // 4. An object voting for two centres far apart is two.
  const int before = objects;
  for (int o = 0; o < before; ++o) {
    std::vector<cv::Vec3f> vs;
    std::vector<cv::Point> at;
    for (int v = 0; v < label.rows; ++v)
      for (int u = 0; u < label.cols; ++u) {
        const cv::Vec3f& p = out.votes.at<cv::Vec3f>(v, u);
        if (label.at<int>(v, u) == o && std::isfinite(p[2])) vs.push_back(p), at.emplace_back(u, v);
      }
    if (vs.size() < 40) continue;
    cv::Vec3f c0, c1;
    const std::vector<int> side = two_means(vs, c0, c1);
    const auto ones = static_cast<std::size_t>(std::count(side.begin(), side.end(), 1));
    const double fraction = double(std::min(ones, vs.size() - ones)) / vs.size();
    if (dist(c0, c1) <= g.split_m || fraction < g.split_fraction) continue;
    // The far cluster's pixels become a new object; the object's pixels without a vote are
    // left to step 5.
    for (int v = 0; v < label.rows; ++v)
      for (int u = 0; u < label.cols; ++u)
        if (label.at<int>(v, u) == o) label.at<int>(v, u) = -1;
    for (std::size_t i = 0; i < vs.size(); ++i) label.at<int>(at[i]) = side[i] ? objects : o;
    ++objects;
  }
  // 5. The rest of the foreground joins the nearest object in the image (breadth first).
  stages::spread_labels(label, fg);
  // Objects numbered 0.. in order of first appearance; an emptied one leaves no gap.
  std::vector<int> renumber(objects, -1);
  int next = 0;
  for (int v = 0; v < label.rows; ++v)
    for (int u = 0; u < label.cols; ++u) {
      int& l = label.at<int>(v, u);
      if (l < 0) continue;
      if (renumber[l] < 0) renumber[l] = next++;
      l = renumber[l];
    }
  return label;
}

cv::Mat LearnedSegmenter::instances(const cv::Mat& depth_mm, const Intrinsics& k,
                                    const LearnedGrouping& grouping,
                                    const std::string& what) const {
  const LearnedOutputs out = predict(depth_mm, k, what);
  return labels_at_input(group_instances(out, grouping), out, depth_mm);
}

cv::Mat labels_at_input(const cv::Mat& label, const LearnedOutputs& out, const cv::Mat& depth_mm) {
  cv::Mat full(depth_mm.size(), CV_8UC1, cv::Scalar(0));
  const double fx = double(label.cols) / depth_mm.cols, fy = double(label.rows) / depth_mm.rows;
  for (int v = 0; v < full.rows; ++v)
    for (int u = 0; u < full.cols; ++u) {
      const double uw = (u + 0.5) * fx - 0.5, vw = (v + 0.5) * fy - 0.5;
      const int u0 = std::clamp(static_cast<int>(std::lround(uw)), 0, label.cols - 1);
      const int v0 = std::clamp(static_cast<int>(std::lround(vw)), 0, label.rows - 1);
      int l = label.at<int>(v0, u0);
      const int d = depth_mm.at<std::uint16_t>(v, u);
      if (d > 0) {  // the neighbour on the same surface
        double best = 1e9;
        for (int dv = -1; dv <= 1; ++dv)
          for (int du = -1; du <= 1; ++du) {
            const int uu = u0 + du, vv = v0 + dv;
            if (uu < 0 || vv < 0 || uu >= label.cols || vv >= label.rows) continue;
            const float z = out.depth.at<float>(vv, uu);
            if (z <= 0) continue;
            const double e =
                std::abs(z * 1000.0 - d) + 0.5 * (std::abs(uu - uw) + std::abs(vv - vw));
            if (e < best) best = e, l = label.at<int>(vv, uu);
          }
      }
      if (l >= 0) full.at<std::uint8_t>(v, u) = static_cast<std::uint8_t>(std::min(l + 1, 254));
    }
  return full;
}

}  // namespace shelfpick::perception
