#include "camera/noise.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <tuple>
#include <vector>

#include "camera/camera.hpp"
#include "common/error.hpp"

namespace shelfpick {

namespace {
/// The terms of a spec "NAME=NUMBER,NAME=NUMBER,...", in order; `kind` names them in errors.
std::vector<std::tuple<std::string, std::string, double>> spec_terms(const std::string& spec,
                                                                     const std::string& context,
                                                                     const char* kind) {
  std::vector<std::tuple<std::string, std::string, double>> out;  // term, key, value
  std::stringstream ss(spec);
  std::string term;
  while (std::getline(ss, term, ',')) {
    const auto eq = term.find('=');
    double value = 0;
    try {
      if (eq == std::string::npos) throw std::invalid_argument("no value");
      std::size_t used = 0;
      value = std::stod(term.substr(eq + 1), &used);
      if (used != term.size() - eq - 1) throw std::invalid_argument("trailing characters");
    } catch (const std::exception&) {
      throw Error(context + ": " + kind + " term '" + term + "' must look like NAME=NUMBER");
    }
    out.emplace_back(term, term.substr(0, eq), value);
  }
  return out;
}
}  // namespace

NoiseModel parse_noise(const std::string& spec, const std::string& context) {
  NoiseModel m;
  if (spec.empty() || spec == "none") return m;
  if (spec == "default")
    return parse_noise("gaussian=1.5,dropout=0.01,scale=0.003,edge=1", context);
  for (const auto& [term, key, value] : spec_terms(spec, context, "noise")) {
    if (value < 0) throw Error(context + ": noise term '" + term + "' must not be negative");
    if (key == "gaussian")
      m.gaussian_mm = value;
    else if (key == "dropout" && value <= 1)
      m.dropout = value;
    else if (key == "scale")
      m.scale = value;
    else if (key == "edge")
      m.edge_px = static_cast<int>(value);
    else if (key == "edge_jump")
      m.edge_jump_mm = value;
    else
      throw Error(context + ": unknown noise term '" + term +
                  "' (known: gaussian=MM, dropout=P<=1, scale=S, edge=PX, edge_jump=MM)");
  }
  return m;
}

NoiseModel noise_from_zero(const NoiseModel& max, Rng& rng) {
  NoiseModel n = max;
  n.gaussian_mm *= rng.uniform();
  n.dropout *= rng.uniform();
  n.scale *= rng.uniform();
  n.edge_px = static_cast<int>(rng.below(static_cast<std::uint64_t>(max.edge_px) + 1));
  return n;
}

std::string to_string(const NoiseModel& m) {
  if (!m.enabled()) return "none";
  std::ostringstream s;
  s << "gaussian=" << m.gaussian_mm << ",dropout=" << m.dropout << ",scale=" << m.scale
    << ",edge=" << m.edge_px << ",edge_jump=" << m.edge_jump_mm;
  return s.str();
}

cv::Mat apply_noise(const cv::Mat& depth_mm, const NoiseModel& m, Rng& rng) {
  CV_Assert(depth_mm.type() == CV_16UC1);
  cv::Mat out = depth_mm.clone();
  if (!m.enabled()) return out;
  const double factor = 1.0 + m.scale * rng.normal();
  cv::Mat edges = cv::Mat::zeros(depth_mm.size(), CV_8UC1);
  if (m.edge_px > 0) {
    for (int v = 0; v < depth_mm.rows; ++v)
      for (int u = 0; u < depth_mm.cols; ++u) {
        const int d = depth_mm.at<std::uint16_t>(v, u);
        const int r = u + 1 < depth_mm.cols ? depth_mm.at<std::uint16_t>(v, u + 1) : d;
        const int b = v + 1 < depth_mm.rows ? depth_mm.at<std::uint16_t>(v + 1, u) : d;
        if (std::abs(d - r) > m.edge_jump_mm || std::abs(d - b) > m.edge_jump_mm)
          edges.at<std::uint8_t>(v, u) = 255;
      }
    const int k = 2 * m.edge_px + 1;
    cv::dilate(edges, edges, cv::getStructuringElement(cv::MORPH_RECT, {k, k}));
  }
  for (int v = 0; v < out.rows; ++v) {
    auto* row = out.ptr<std::uint16_t>(v);
    for (int u = 0; u < out.cols; ++u) {
      // Draw every random number for every pixel so the stream does not depend on the image.
      const double g = rng.normal();
      const double drop = rng.uniform();
      if (row[u] == 0) continue;
      if (drop < m.dropout || edges.at<std::uint8_t>(v, u)) {
        row[u] = 0;
        continue;
      }
      const double z = row[u] / 1000.0;
      const double mm = row[u] * factor + g * m.gaussian_mm * z * z;
      row[u] = static_cast<std::uint16_t>(std::clamp(std::lround(mm), 1L, 65535L));
    }
  }
  return out;
}

SensorArtefacts parse_artefacts(const std::string& spec, const std::string& context) {
  SensorArtefacts a;
  if (spec.empty() || spec == "none") return a;
  for (const auto& [term, key, value] : spec_terms(spec, context, "artefact")) {
    if (key == "shadow" && value >= 0 && value <= 1)
      a.shadow_baseline_m = value;
    else if (key == "labels" && value >= 0 && value <= 254 && value == std::floor(value))
      a.labels = static_cast<int>(value);
    else if (key == "dark_shelf" && (value == 0 || value == 1))
      a.dark_shelf = value == 1;
    else
      throw Error(context + ": artefact term '" + term +
                  "' is unknown or out of range (known: shadow=M in [0, 1], labels=N in 0..254, "
                  "dark_shelf=0|1)");
  }
  return a;
}

cv::Mat apply_artefacts(const cv::Mat& depth_mm, const cv::Mat& instance, double fx,
                        const SensorArtefacts& a, Rng& rng) {
  CV_Assert(depth_mm.type() == CV_16UC1);
  cv::Mat out = depth_mm.clone();
  if (a.dark_shelf && !instance.empty()) {
    CV_Assert(instance.type() == CV_8UC1 && instance.size() == depth_mm.size());
    out.setTo(0, instance == kInstanceShelf);
  }
  if (a.shadow_baseline_m > 0) {
    // A point at column u and depth z is lit by the projector's column u - fx * b / z. Seen
    // along a row from the right, a point whose projector column is not left of every point to
    // its right is behind one of them from the projector: in its shadow.
    const double fb = fx * a.shadow_baseline_m * 1000.0;  // px * mm
    for (int v = 0; v < out.rows; ++v) {
      const auto* in = depth_mm.ptr<std::uint16_t>(v);
      auto* row = out.ptr<std::uint16_t>(v);
      double min_up = 1e300;
      for (int u = out.cols - 1; u >= 0; --u) {
        if (in[u] == 0) continue;
        const double up = u - fb / in[u];
        if (up >= min_up) row[u] = 0;
        min_up = std::min(min_up, up);
      }
    }
  }
  if (a.labels > 0 && !instance.empty()) {
    CV_Assert(instance.type() == CV_8UC1 && instance.size() == depth_mm.size());
    std::vector<int> ids;  // objects big enough to carry a label
    for (int k = 1; k < 255; ++k)
      if (cv::countNonZero(instance == k) >= 400) ids.push_back(k);
    for (int n = 0; n < a.labels && !ids.empty(); ++n) {
      const std::size_t pick = static_cast<std::size_t>(rng.uniform() * ids.size()) % ids.size();
      const int id = ids[pick];
      ids.erase(ids.begin() + static_cast<long>(pick));
      cv::Mat obj = instance == id;
      cv::erode(obj, obj, cv::getStructuringElement(cv::MORPH_RECT, {5, 5}));
      const cv::Rect box = cv::boundingRect(obj);
      if (box.area() == 0) continue;
      const int w = std::max(2, static_cast<int>(box.width * (0.3 + 0.3 * rng.uniform())));
      const int h = std::max(2, static_cast<int>(box.height * (0.3 + 0.3 * rng.uniform())));
      const int x = box.x + static_cast<int>((box.width - w) * rng.uniform());
      const int y = box.y + static_cast<int>((box.height - h) * rng.uniform());
      cv::Mat patch = cv::Mat::zeros(out.size(), CV_8UC1);
      patch(cv::Rect(x, y, w, h)).setTo(255);
      out.setTo(0, patch & obj);
    }
  }
  return out;
}

cv::Mat depth_from_8bit(const cv::Mat& grey, const DepthRange& r) {
  cv::Mat out(grey.size(), CV_16UC1);
  for (int v = 0; v < grey.rows; ++v)
    for (int u = 0; u < grey.cols; ++u) {
      const int g = grey.at<std::uint8_t>(v, u);
      out.at<std::uint16_t>(v, u) =
          g == 0 ? 0
                 : static_cast<std::uint16_t>(
                       std::lround(r.far_mm - (g - 1) / 254.0 * (r.far_mm - r.near_mm)));
    }
  return out;
}

cv::Mat depth_to_8bit(const cv::Mat& depth, const DepthRange& r, bool outside_is_no_return) {
  cv::Mat out(depth.size(), CV_8UC1);
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const int d = depth.at<std::uint16_t>(v, u);
      if (d == 0 || (outside_is_no_return && (d < r.near_mm || d > r.far_mm))) {
        out.at<std::uint8_t>(v, u) = 0;
        continue;
      }
      const double t = std::clamp((r.far_mm - d) / (r.far_mm - r.near_mm), 0.0, 1.0);
      out.at<std::uint8_t>(v, u) = static_cast<std::uint8_t>(1 + std::lround(t * 254));
    }
  return out;
}

}  // namespace shelfpick
