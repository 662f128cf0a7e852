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
  const auto whole = [](double v, double hi) { return v >= 0 && v <= hi && v == std::floor(v); };
  for (const auto& [term, key, value] : spec_terms(spec, context, "artefact")) {
    if (key == "shadow" && value >= 0 && value <= 1)
      a.shadow_baseline_m = value;
    else if (key == "labels" && whole(value, 254))
      a.labels = static_cast<int>(value);
    else if (key == "dark_shelf" && (value == 0 || value == 1))
      a.dark_shelf = value == 1;
    else if (key == "bands" && whole(value, 254))
      a.bands = static_cast<int>(value);
    else if (key == "marks" && whole(value, 254))
      a.marks = static_cast<int>(value);
    else if (key == "seam" && whole(value, 10))
      a.seam_px = static_cast<int>(value);
    else if (key == "stereo" && value >= 0 && value <= 1)
      a.stereo_baseline_m = value;
    else if (key == "stereo_left" && (value == 0 || value == 1))
      a.stereo_left = value == 1;
    else if (key == "flying" && whole(value, 10))
      a.flying_px = static_cast<int>(value);
    else
      throw Error(context + ": artefact term '" + term +
                  "' is unknown or out of range (known: shadow=M in [0, 1], labels=N in 0..254, "
                  "dark_shelf=0|1, bands=N in 0..254, marks=N in 0..254, seam=PX in 0..10, "
                  "stereo=M in [0, 1], stereo_left=0|1, flying=PX in 0..10)");
  }
  return a;
}

std::string to_string(const SensorArtefacts& a) {
  if (!a.enabled()) return "none";
  std::ostringstream s;
  const char* sep = "";
  const auto term = [&](const char* key, double v) {
    if (v == 0) return;
    s << sep << key << "=" << v;
    sep = ",";
  };
  term("shadow", a.shadow_baseline_m);
  term("labels", a.labels);
  term("dark_shelf", a.dark_shelf ? 1 : 0);
  term("bands", a.bands);
  term("marks", a.marks);
  term("seam", a.seam_px);
  term("stereo", a.stereo_baseline_m);
  term("stereo_left", a.stereo_left ? 1 : 0);
  term("flying", a.flying_px);
  return s.str();
}

namespace {

/// Pixels a second viewpoint `fb` (fx * baseline, px * mm) to the right (or left) cannot see,
/// behind a nearer surface's edge: a point at column u and depth z is seen from there at column
/// u - fb / z; seen along a row from that side, a point whose column there is not beyond every
/// point on that side of it is hidden behind one of them. Cleared in `out`.
void clear_occluded(const cv::Mat& depth_mm, cv::Mat& out, double fb, bool from_left) {
  for (int v = 0; v < out.rows; ++v) {
    const auto* in = depth_mm.ptr<std::uint16_t>(v);
    auto* row = out.ptr<std::uint16_t>(v);
    if (!from_left) {
      double min_up = 1e300;
      for (int u = out.cols - 1; u >= 0; --u) {
        if (in[u] == 0) continue;
        const double up = u - fb / in[u];
        if (up >= min_up) row[u] = 0;
        min_up = std::min(min_up, up);
      }
    } else {
      double max_up = -1e300;
      for (int u = 0; u < out.cols; ++u) {
        if (in[u] == 0) continue;
        const double up = u + fb / in[u];
        if (up <= max_up) row[u] = 0;
        max_up = std::max(max_up, up);
      }
    }
  }
}

/// The ids 1..last of `instance` with at least `min_px` pixels.
std::vector<int> objects_of(const cv::Mat& instance, int min_px, int last) {
  std::vector<int> count(256, 0);
  for (int v = 0; v < instance.rows; ++v) {
    const auto* p = instance.ptr<std::uint8_t>(v);
    for (int u = 0; u < instance.cols; ++u) ++count[p[u]];
  }
  std::vector<int> ids;
  for (int k = 1; k <= last; ++k)
    if (count[k] >= min_px) ids.push_back(k);
  return ids;
}

/// One of `ids` drawn and removed.
int draw_object(std::vector<int>& ids, Rng& rng) {
  const std::size_t pick = static_cast<std::size_t>(rng.uniform() * ids.size()) % ids.size();
  const int id = ids[pick];
  ids.erase(ids.begin() + static_cast<long>(pick));
  return id;
}

}  // namespace

cv::Mat apply_artefacts(const cv::Mat& depth_mm, const cv::Mat& instance, double fx,
                        const SensorArtefacts& a, Rng& rng) {
  CV_Assert(depth_mm.type() == CV_16UC1);
  cv::Mat out = depth_mm.clone();
  if (a.dark_shelf && !instance.empty()) {
    CV_Assert(instance.type() == CV_8UC1 && instance.size() == depth_mm.size());
    out.setTo(0, instance == kInstanceShelf);
  }
  // The projector (to the right, +x) cannot light what lies behind a nearer surface's left edge
  // as the camera sees it.
  if (a.shadow_baseline_m > 0)
    clear_occluded(depth_mm, out, fx * a.shadow_baseline_m * 1000.0, false);
  if (a.stereo_baseline_m > 0)
    clear_occluded(depth_mm, out, fx * a.stereo_baseline_m * 1000.0, a.stereo_left);
  if (a.seam_px > 0 && !instance.empty()) {
    CV_Assert(instance.type() == CV_8UC1 && instance.size() == depth_mm.size());
    cv::Mat seam = cv::Mat::zeros(instance.size(), CV_8UC1);
    const auto object = [](int id) { return id >= 1 && id < 254; };
    for (int v = 0; v < instance.rows; ++v)
      for (int u = 0; u < instance.cols; ++u) {
        const int id = instance.at<std::uint8_t>(v, u);
        if (!object(id)) continue;
        const int r = u + 1 < instance.cols ? instance.at<std::uint8_t>(v, u + 1) : id;
        const int b = v + 1 < instance.rows ? instance.at<std::uint8_t>(v + 1, u) : id;
        if (object(r) && r != id)
          seam.at<std::uint8_t>(v, u) = seam.at<std::uint8_t>(v, u + 1) = 255;
        if (object(b) && b != id)
          seam.at<std::uint8_t>(v, u) = seam.at<std::uint8_t>(v + 1, u) = 255;
      }
    if (a.seam_px > 1) {
      const int k = 2 * (a.seam_px - 1) + 1;
      cv::dilate(seam, seam, cv::getStructuringElement(cv::MORPH_RECT, {k, k}));
    }
    out.setTo(0, seam & (instance > 0) & (instance < 254));
  }
  if ((a.labels > 0 || a.bands > 0 || a.marks > 0) && !instance.empty()) {
    CV_Assert(instance.type() == CV_8UC1 && instance.size() == depth_mm.size());
    // Objects big enough to carry print (the labels' list is the one they always drew from,
    // so that images made before bands and marks stay as they were).
    std::vector<int> ids = objects_of(instance, 400, 254);
    // The object's pixels, a little inside its outline, and their bounding box.
    const auto inside = [&](int id, cv::Rect& box) {
      cv::Mat obj = instance == id;
      cv::erode(obj, obj, cv::getStructuringElement(cv::MORPH_RECT, {5, 5}));
      box = cv::boundingRect(obj);
      return obj;
    };
    for (int n = 0; n < a.labels && !ids.empty(); ++n) {
      const int id = draw_object(ids, rng);
      cv::Rect box;
      const cv::Mat obj = inside(id, box);
      if (box.area() == 0) continue;
      const int w = std::max(2, static_cast<int>(box.width * (0.3 + 0.3 * rng.uniform())));
      const int h = std::max(2, static_cast<int>(box.height * (0.3 + 0.3 * rng.uniform())));
      const int x = box.x + static_cast<int>((box.width - w) * rng.uniform());
      const int y = box.y + static_cast<int>((box.height - h) * rng.uniform());
      cv::Mat patch = cv::Mat::zeros(out.size(), CV_8UC1);
      patch(cv::Rect(x, y, w, h)).setTo(255);
      out.setTo(0, patch & obj);
    }
    ids = objects_of(instance, 400, 253);
    // A band across the whole face, with the speckles a dark print still returns.
    for (int n = 0; n < a.bands && !ids.empty(); ++n) {
      const int id = draw_object(ids, rng);
      cv::Rect box;
      const cv::Mat obj = inside(id, box);
      if (box.area() == 0) continue;
      const bool across = rng.uniform() < 0.6;  // horizontal: the real photos' bands
      const double share = rng.uniform(0.25, 0.55), speckle = rng.uniform(0.02, 0.15);
      cv::Rect band = box;
      if (across) {
        band.height = std::max(2, static_cast<int>(box.height * share));
        band.y = box.y + static_cast<int>((box.height - band.height) * rng.uniform());
      } else {
        band.width = std::max(2, static_cast<int>(box.width * share));
        band.x = box.x + static_cast<int>((box.width - band.width) * rng.uniform());
      }
      for (int v = band.y; v < band.y + band.height; ++v)
        for (int u = band.x; u < band.x + band.width; ++u)
          if (obj.at<std::uint8_t>(v, u) && rng.uniform() >= speckle)
            out.at<std::uint16_t>(v, u) = 0;
    }
    // Text: short dark strokes.
    for (int n = 0; n < a.marks && !ids.empty(); ++n) {
      const int id = draw_object(ids, rng);
      cv::Rect box;
      const cv::Mat obj = inside(id, box);
      if (box.area() == 0) continue;
      const int strokes = 3 + static_cast<int>(rng.below(10));
      cv::Mat patch = cv::Mat::zeros(out.size(), CV_8UC1);
      for (int n = 0; n < strokes; ++n) {
        const int h = 2 + static_cast<int>(rng.below(7));
        const int w = 3 + static_cast<int>(rng.below(38));
        const bool upright = rng.uniform() < 0.3;
        const int sw = std::min(upright ? h : w, box.width),
                  sh = std::min(upright ? w : h, box.height);
        const int x = box.x + static_cast<int>((box.width - sw) * rng.uniform());
        const int y = box.y + static_cast<int>((box.height - sh) * rng.uniform());
        patch(cv::Rect(x, y, sw, sh)).setTo(255);
      }
      out.setTo(0, patch & obj);
    }
  }
  if (a.flying_px > 0) {
    // The nearest return around each pixel; a pixel well behind it, beside the edge, flies.
    cv::Mat far = depth_mm.clone();
    far.setTo(65535, depth_mm == 0);
    cv::Mat nearest;
    const int k = 2 * a.flying_px + 1;
    cv::erode(far, nearest, cv::getStructuringElement(cv::MORPH_RECT, {k, k}));
    for (int v = 0; v < out.rows; ++v)
      for (int u = 0; u < out.cols; ++u) {
        const double blend = rng.uniform(), pick = rng.uniform();
        auto& d = out.at<std::uint16_t>(v, u);
        const int n = nearest.at<std::uint16_t>(v, u);
        if (d == 0 || n == 65535 || d - n <= 15 || pick >= 0.5) continue;
        d = static_cast<std::uint16_t>(std::lround(n + blend * (d - n)));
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

cv::Mat depth_to_8bit(const cv::Mat& depth, const DepthRange& r, bool outside_is_no_return,
                      bool near_clips) {
  cv::Mat out(depth.size(), CV_8UC1);
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const int d = depth.at<std::uint16_t>(v, u);
      if (d > 0 && near_clips && d < r.near_mm) {
        out.at<std::uint8_t>(v, u) = 255;
        continue;
      }
      if (d == 0 || (outside_is_no_return && (d < r.near_mm || d > r.far_mm))) {
        out.at<std::uint8_t>(v, u) = 0;
        continue;
      }
      const double t = std::clamp((r.far_mm - d) / (r.far_mm - r.near_mm), 0.0, 1.0);
      out.at<std::uint8_t>(v, u) = static_cast<std::uint8_t>(1 + std::lround(t * 254));
    }
  return out;
}

double far_end_for_objects(double far_mm, const cv::Mat& depth_mm, const cv::Mat& instance,
                           int end) {
  std::vector<int> objects;
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u) {
      const int id = instance.at<std::uint8_t>(v, u);
      if (id >= 1 && id < end && depth_mm.at<std::uint16_t>(v, u) > 0)
        objects.push_back(depth_mm.at<std::uint16_t>(v, u));
    }
  if (objects.empty()) return far_mm;
  const std::size_t k = objects.size() * 99 / 100;
  std::nth_element(objects.begin(), objects.begin() + static_cast<long>(k), objects.end());
  return std::max(far_mm, objects[k] + 10.0);
}

cv::Mat read_8bit_depth(cv::Mat grey, const DepthRange& range, bool jpeg) {
  CV_Assert(grey.type() == CV_8UC1);
  constexpr int kJpegBlack = 8;
  if (jpeg) grey.setTo(0, grey < kJpegBlack);
  grey.setTo(0, grey >= (jpeg ? 250 : 255));
  return depth_from_8bit(grey, range);
}

}  // namespace shelfpick
