#include "perception/scene_fit.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "common/error.hpp"
#include "scene/box_geometry.hpp"

namespace shelfpick::perception {

void FitConfig::validate(const std::string& context) const {
  auto bad = [&](const std::string& what) { throw Error(context + ": fit: " + what); };
  if (!(truncation_mm > 0 && truncation_mm <= 1000)) bad("truncation_mm must be in (0, 1000]");
  if (!(label_weight >= 0 && label_weight <= 100)) bad("label_weight must be in [0, 100]");
  if (!(penetration_weight >= 0 && penetration_weight <= 1e6))
    bad("penetration_weight must be in [0, 1e6]");
  if (!(overlap_m >= 0 && overlap_m < 0.005)) bad("overlap_m must be in [0, 0.005)");
  if (!(tilt_weight >= 0 && tilt_weight <= 1e6 && tilt_prior_deg > 0 && tilt_prior_deg < 45))
    bad("tilt_weight must be in [0, 1e6] and tilt_prior_deg in (0, 45)");
  if (max_pixels < 50 || max_pixels > 1000000) bad("max_pixels must be in [50, 1000000]");
  if (margin_px < 0 || margin_px > 100) bad("margin_px must be in [0, 100]");
  if (!(step_m > 0 && step_m <= 0.05 && min_step_m > 0 && min_step_m <= step_m))
    bad("step_m must be in (0, 0.05] and min_step_m in (0, step_m]");
  if (!(step_deg > 0 && step_deg <= 10 && min_step_deg > 0 && min_step_deg <= step_deg))
    bad("step_deg must be in (0, 10] and min_step_deg in (0, step_deg]");
  if (sweeps < 0 || sweeps > 20) bad("sweeps must be in [0, 20]");
  if (!(noise_mm >= 0 && noise_mm <= 100)) bad("noise_mm must be in [0, 100]");
  if (edge_dropout_px < 0 || edge_dropout_px > 10) bad("edge_dropout_px must be in [0, 10]");
  if (!(edge_jump_mm > 0 && edge_jump_mm <= 1000)) bad("edge_jump_mm must be in (0, 1000]");
  if (!(min_sigma_m >= 0 && max_sigma_m >= min_sigma_m && max_sigma_m < 0.05))
    bad("min_sigma_m and max_sigma_m must satisfy 0 <= min <= max < 0.05");
  if (!(min_sigma_deg >= 0 && max_sigma_deg >= min_sigma_deg && max_sigma_deg < 30))
    bad("min_sigma_deg and max_sigma_deg must satisfy 0 <= min <= max < 30");
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDeg = M_PI / 180;
constexpr int kNoLabel = -1;  ///< a pixel no segment holds
constexpr int kUnboxed = -2;  ///< a pixel of a segment without an estimated box
constexpr int kDofs = 8;      ///< x, y, z (m), about x, y, z (rad), width, height (m)
using Params = std::array<double, kDofs>;

struct Pixel {
  Vec3 dir;      ///< pixel_ray: the entry distance is the depth
  double depth;  ///< observed, m, the depth scale taken out; 0: no return
  int label;     ///< the estimate box of its segment, kNoLabel or kUnboxed
  /// Near a pixel without a return: the sensor's edge dropout is modelled here (its rays at
  /// -e and +e + 1 pixels across and down, and what everything but the fitted box renders there).
  bool band = false;
  std::array<Vec3, 4> off{};
  std::array<double, 4> back_off{};
};

SceneObject moved(const SceneObject& o0, const Params& p) {
  SceneObject o = o0;
  o.pose.position = o0.pose.position + Vec3{p[0], p[1], p[2]};
  const Quat r = Quat::from_axis_angle({0, 0, 1}, p[5]) * Quat::from_axis_angle({0, 1, 0}, p[4]) *
                 Quat::from_axis_angle({1, 0, 0}, p[3]);
  o.pose.orientation = (r * o0.pose.orientation).normalized();
  o.size.x = std::max(0.005, o0.size.x + p[6]);
  o.size.z = std::max(0.005, o0.size.z + p[7]);
  return o;
}

/// The angle (degrees) between the vertical and the box axis nearest to it.
double tilt_deg(const Quat& q) {
  double most = 0;
  for (const Vec3& a : {Vec3{1, 0, 0}, Vec3{0, 1, 0}, Vec3{0, 0, 1}})
    most = std::max(most, std::abs(q.rotate(a).z));
  return std::acos(std::min(1.0, most)) / kDeg;
}

class Fitter {
 public:
  Fitter(SceneEstimate& est, const std::vector<Segment>& segments, const cv::Mat& depth_mm,
         const CameraConfig& camera, const FitConfig& config)
      : est_(est),
        depth_(depth_mm),
        k_(camera.intrinsics),
        pose_(camera_pose(camera)),
        config_(config),
        panels_(shelf_panel_boxes(est.scene.shelf)),
        labels_(depth_mm.size(), CV_32SC1, cv::Scalar(kNoLabel)) {
    if (depth_mm.type() != CV_16UC1 || depth_mm.cols != k_.width || depth_mm.rows != k_.height)
      throw Error("scene fit: the depth image must be 16-bit and of the camera's size");
    for (const Segment& s : segments) {
      const int box = est.object_of_segment(s.id);
      labels_.setTo(box >= 0 ? box : kUnboxed, s.mask);
      if (box >= 0) seg_rect_.emplace_back(box, cv::boundingRect(s.mask));
    }
    // Pixels within 3 pixels of one without a return: where edge dropouts are modelled.
    if (config.edge_dropout_px > 0)
      cv::dilate(depth_mm == 0, near_gap_,
                 cv::getStructuringElement(cv::MORPH_RECT, {2 * config.edge_dropout_px + 5,
                                                            2 * config.edge_dropout_px + 5}));
  }

  /// Observed over rendered depth on the shelf's returns (1 when too few or implausible).
  double measure_scale() const {
    const std::vector<RayBox> boxes = scene_ray_boxes(est_.scene);
    const int stride = stride_for(cv::Rect(0, 0, k_.width, k_.height), 20000);
    std::vector<double> ratio;
    for (int v = stride / 2; v < k_.height; v += stride)
      for (int u = stride / 2; u < k_.width; u += stride) {
        const int d = depth_.at<std::uint16_t>(v, u);
        if (d == 0 || labels_.at<int>(v, u) != kNoLabel) continue;
        const Vec3 dir = pixel_ray(pose_, k_, u, v);
        double best = kInf;
        int value = 0;
        for (const RayBox& b : boxes) {
          const double t = ray_entry(b, pose_.position, dir);
          if (t < best) best = t, value = b.value;
        }
        if (value != kInstanceShelf || !std::isfinite(best)) continue;
        const double r = d / (best * 1000);
        if (r > 0.95 && r < 1.05) ratio.push_back(r);
      }
    if (ratio.size() < 200) return 1;
    std::nth_element(ratio.begin(), ratio.begin() + std::ptrdiff_t(ratio.size() / 2), ratio.end());
    return ratio[ratio.size() / 2];
  }

  void set_scale(double s) { scale_ = s; }

  /// The photo's residual (RMS, mm, over the object pixels) and each box's (over its segment's).
  void measure() {
    const std::vector<RayBox> boxes = scene_ray_boxes(est_.scene);
    const int stride = stride_for(cv::Rect(0, 0, k_.width, k_.height), 40000);
    const std::size_t n = est_.boxes.size();
    std::vector<double> sum(n, 0);
    std::vector<int> count(n, 0);
    double all = 0;
    long long all_count = 0;
    const double tau = config_.truncation_mm;
    for (int v = stride / 2; v < k_.height; v += stride)
      for (int u = stride / 2; u < k_.width; u += stride) {
        const int label = labels_.at<int>(v, u);
        const int d = depth_.at<std::uint16_t>(v, u);
        if (label == kNoLabel || d == 0) continue;
        const Vec3 dir = pixel_ray(pose_, k_, u, v);
        double best = kInf;
        for (const RayBox& b : boxes) best = std::min(best, ray_entry(b, pose_.position, dir));
        const double r =
            std::isfinite(best) ? std::min(tau, std::abs(best * 1000 - d / scale_)) : tau;
        all += r * r, ++all_count;
        if (label >= 0) sum[std::size_t(label)] += r * r, ++count[std::size_t(label)];
      }
    est_.residual_mm = all_count ? std::sqrt(all / double(all_count)) : -1;
    for (std::size_t i = 0; i < n; ++i) {
      est_.boxes[i].residual_mm = count[i] ? std::sqrt(sum[i] / count[i]) : -1;
      est_.boxes[i].residual_pixels = count[i] * stride * stride;
    }
  }

  /// One Gauss-Seidel pass: each seen box fitted against the others as they stand. Returns the
  /// cost evaluations made.
  int sweep(bool last) {
    int evaluations = 0;
    for (std::size_t i = 0; i < est_.boxes.size(); ++i) {
      if (est_.boxes[i].hidden || est_.boxes[i].segment < 0) continue;
      evaluations += fit_box(i, last);
    }
    return evaluations;
  }

 private:
  int stride_for(const cv::Rect& r, int max_pixels) const {
    const double area = double(r.width) * r.height;
    return std::max(1, int(std::ceil(std::sqrt(area / max_pixels))));
  }

  /// The image rectangle of the box's render (its corners projected) and its segment's.
  cv::Rect window_of(std::size_t i) const {
    cv::Rect r;
    for (const auto& [box, rect] : seg_rect_)
      if (box == int(i)) r = r.area() ? (r | rect) : rect;
    int lo_u = k_.width, lo_v = k_.height, hi_u = -1, hi_v = -1;
    for (const Vec3& c : box_corners(est_.scene.objects[i])) {
      const Vec3 p = pose_.to_camera(c);
      if (p.z <= 0.01) continue;
      const int u = int(std::floor(k_.fx * p.x / p.z + k_.cx)),
                v = int(std::floor(k_.fy * p.y / p.z + k_.cy));
      lo_u = std::min(lo_u, u), hi_u = std::max(hi_u, u + 1);
      lo_v = std::min(lo_v, v), hi_v = std::max(hi_v, v + 1);
    }
    if (hi_u >= lo_u && hi_v >= lo_v) {
      const cv::Rect proj(lo_u, lo_v, hi_u - lo_u + 1, hi_v - lo_v + 1);
      r = r.area() ? (r | proj) : proj;
    }
    const int m = int(std::ceil(config_.margin_px * k_.fx / 380.0));
    r = cv::Rect(r.x - m, r.y - m, r.width + 2 * m, r.height + 2 * m);
    return r & cv::Rect(0, 0, k_.width, k_.height);
  }

  int fit_box(std::size_t i, bool last) {
    const cv::Rect win = window_of(i);
    if (win.area() == 0) return 0;
    const int stride = stride_for(win, config_.max_pixels);
    // The window's pixels and what everything but box i renders there.
    std::vector<Pixel> px;
    std::vector<double> back_t;
    std::vector<int> back_owner;
    const std::vector<RayBox> all = scene_ray_boxes(est_.scene);
    std::vector<RayBox> others;
    for (const RayBox& b : all)
      if (b.value != instance_value(int(i))) others.push_back(b);
    const int e = config_.edge_dropout_px;
    auto nearest = [&](const Vec3& dir, int* owner) {
      double best = kInf;
      for (const RayBox& b : others) {
        const double t = ray_entry(b, pose_.position, dir);
        if (t < best) {
          best = t;
          if (owner) *owner = b.value == kInstanceShelf ? -1 : b.value - 1;
        }
      }
      return best;
    };
    for (int v = win.y + stride / 2; v < win.y + win.height; v += stride)
      for (int u = win.x + stride / 2; u < win.x + win.width; u += stride) {
        const int d = depth_.at<std::uint16_t>(v, u);
        const bool band = e > 0 && near_gap_.at<std::uint8_t>(v, u);
        if (d == 0 && !band) continue;
        Pixel p{pixel_ray(pose_, k_, u, v), d / scale_ / 1000.0, labels_.at<int>(v, u)};
        int owner = -1;
        const double best = nearest(p.dir, &owner);
        if (band) {
          p.band = true;
          const double a = -e, b = e + 1;
          p.off = {pixel_ray(pose_, k_, u + a, v), pixel_ray(pose_, k_, u + b, v),
                   pixel_ray(pose_, k_, u, v + a), pixel_ray(pose_, k_, u, v + b)};
          for (int k = 0; k < 4; ++k)
            p.back_off[std::size_t(k)] = nearest(p.off[std::size_t(k)], nullptr);
        }
        px.push_back(p);
        back_t.push_back(best);
        back_owner.push_back(owner);
      }
    if (px.size() < 10) return 0;
    // The other boxes near enough to touch it, for the overlap term.
    const SceneObject o0 = est_.scene.objects[i];
    std::vector<OrientedBox> near = panels_;
    const double reach = o0.size.norm() / 2 + 0.02;
    for (std::size_t j = 0; j < est_.scene.objects.size(); ++j) {
      if (j == i) continue;
      const SceneObject& o = est_.scene.objects[j];
      if ((o.pose.position - o0.pose.position).norm() < reach + o.size.norm() / 2)
        near.push_back(oriented_box(o));
    }
    const bool sizes = config_.fit_view_sizes && !est_.boxes[i].size_from_set;
    const double tau = config_.truncation_mm, tau2 = tau * tau;
    const double label_cost = config_.label_weight * tau2;
    const int self = int(i);
    int evaluations = 0;
    // Cost: robust depth residual and silhouette edges over the window, overlaps, and (view
    // sizes) a weak pull toward the sizes the view gave.
    auto cost = [&](const Params& p) {
      ++evaluations;
      const SceneObject o = moved(o0, p);
      const RayBox rb = ray_box(o.pose.position, o.size * 0.5, o.pose.orientation, 0);
      double c = 0;
      for (std::size_t k = 0; k < px.size(); ++k) {
        const Pixel& q = px[k];
        const double t = ray_entry(rb, pose_.position, q.dir);
        const bool mine = t < back_t[k];
        const double r = mine ? t : back_t[k];
        const int owner = mine ? self : back_owner[k];
        const bool returned = q.depth > 0;
        if (returned) {
          const double e = std::isfinite(r) ? std::min(tau, std::abs(r - q.depth) * 1000) : tau;
          c += e * e;
        }
        const int label = q.label;
        if ((label == self && owner != self) ||
            (owner == self && label != self && label != kNoLabel))
          c += label_cost;
        if (q.band) {
          // The sensor returns nothing where the render has a depth jump within e pixels (the
          // noise model's edge dropout): a return there, or none without a jump, is a mismatch.
          std::array<double, 4> z;
          for (int j = 0; j < 4; ++j)
            z[std::size_t(j)] = std::min(q.back_off[std::size_t(j)],
                                         ray_entry(rb, pose_.position, q.off[std::size_t(j)]));
          auto jump = [&](double a, double b) {
            if (!std::isfinite(a) || !std::isfinite(b)) return std::isfinite(a) != std::isfinite(b);
            return std::abs(a - b) * 1000 > config_.edge_jump_mm;
          };
          const bool dropped = jump(z[0], z[1]) || jump(z[2], z[3]);
          if (dropped == returned) c += label_cost;
        }
      }
      const OrientedBox ob = oriented_box(o);
      // (the overlaps only in the last sweep: before it, a neighbour still off its place must
      // not push the box off its own)
      if (last)
        for (const OrientedBox& b : near) {
          const double pen = (penetration_depth(ob, b) - config_.overlap_m) * 1000;
          if (pen > 0) c += config_.penetration_weight * pen * pen;
        }
      if (sizes) c += 1e6 * (p[6] * p[6] + p[7] * p[7]);
      // Gravity's prior: a box lies flat unless the photo says otherwise (a tilt of a degree
      // or so is noise; beyond tilt_prior_deg the prior is flat and does not pull).
      const double tilt = tilt_deg(o.pose.orientation);
      c += config_.tilt_weight *
           std::min(tilt * tilt, config_.tilt_prior_deg * config_.tilt_prior_deg);
      return c;
    };
    Params p{};
    double cur = cost(p);
    std::array<double, kDofs> step{};
    const double rot = config_.step_deg * kDeg;
    step = {config_.step_m, config_.step_m, config_.step_m, rot, rot, rot,
            config_.step_m, config_.step_m};
    const int dofs = sizes ? 8 : 6;
    for (bool first = true; step[0] >= config_.min_step_m * 0.999; first = false) {
      for (int iter = 0; iter < (first ? 8 : 3); ++iter) {
        bool improved = false;
        for (int k = 0; k < dofs; ++k) {
          if (k >= 3 && k < 6 && step[std::size_t(k)] < config_.min_step_deg * kDeg * 0.999)
            continue;
          for (const double sign : {1.0, -1.0}) {
            Params q = p;
            q[std::size_t(k)] += sign * step[std::size_t(k)];
            double c = cost(q);
            if (c >= cur) continue;
            // Keep going while it improves (at most 4 more steps this way).
            for (int more = 0; more < 4; ++more) {
              Params r = q;
              r[std::size_t(k)] += sign * step[std::size_t(k)];
              const double cr = cost(r);
              if (cr >= c) break;
              q = r, c = cr;
            }
            p = q, cur = c, improved = true;
            break;
          }
        }
        if (!improved) break;
      }
      for (double& s : step) s *= 0.5;
    }
    est_.scene.objects[i] = moved(o0, p);
    est_.boxes[i].object = est_.scene.objects[i];
    if (last) uncertainty(i, cost, p, cur, px, back_t);
    return evaluations;
  }

  /// How well the photo pins box i down: from the residual's curvature along each dof at the
  /// optimum, sigma = noise * sqrt(2 / curvature) (Gauss-Newton), clamped to the config's range.
  template <class Cost>
  void uncertainty(std::size_t i, const Cost& cost, const Params& p, double c0,
                   const std::vector<Pixel>& px, const std::vector<double>& back_t) {
    double noise = config_.noise_mm;
    if (noise <= 0) {
      // The box's own inlier depth residual.
      const SceneObject o = est_.scene.objects[i];
      const RayBox rb = ray_box(o.pose.position, o.size * 0.5, o.pose.orientation, 0);
      double s = 0;
      int n = 0;
      for (std::size_t k = 0; k < px.size(); ++k) {
        const double t = ray_entry(rb, pose_.position, px[k].dir);
        if (px[k].label != int(i) || !(t < back_t[k]) || px[k].depth <= 0) continue;
        const double e = std::abs(t - px[k].depth) * 1000;
        if (e < config_.truncation_mm / 3) s += e * e, ++n;
      }
      noise = n >= 10 ? std::sqrt(s / n) : 1.0;
    }
    noise = std::max(noise, 0.3);
    std::array<double, 6> sigma{};
    for (int k = 0; k < 6; ++k) {
      const double h = k < 3 ? 0.001 : 0.5 * kDeg;  // 1 mm, 0.5 degrees
      const double unit = k < 3 ? 1.0 : 0.5;        // h in mm or degrees
      Params a = p, b = p;
      a[std::size_t(k)] += h, b[std::size_t(k)] -= h;
      const double curvature = (cost(a) + cost(b) - 2 * c0) / (unit * unit);
      sigma[std::size_t(k)] = noise * std::sqrt(2 / std::max(curvature, 1e-9));
    }
    auto clamp = [](double v, double lo, double hi) { return std::min(hi, std::max(lo, v)); };
    EstimatedBox& box = est_.boxes[i];
    box.sigma_position_m = {clamp(sigma[0] / 1000, config_.min_sigma_m, config_.max_sigma_m),
                            clamp(sigma[1] / 1000, config_.min_sigma_m, config_.max_sigma_m),
                            clamp(sigma[2] / 1000, config_.min_sigma_m, config_.max_sigma_m)};
    box.sigma_rotation_deg = {clamp(sigma[3], config_.min_sigma_deg, config_.max_sigma_deg),
                              clamp(sigma[4], config_.min_sigma_deg, config_.max_sigma_deg),
                              clamp(sigma[5], config_.min_sigma_deg, config_.max_sigma_deg)};
  }

  SceneEstimate& est_;
  const cv::Mat& depth_;
  Intrinsics k_;
  CameraPose pose_;
  const FitConfig& config_;
  std::vector<OrientedBox> panels_;
  cv::Mat labels_;
  std::vector<std::pair<int, cv::Rect>> seg_rect_;
  cv::Mat near_gap_;
  double scale_ = 1;
};

}  // namespace

void fit_scene(SceneEstimate& estimate, const std::vector<Segment>& segments,
               const cv::Mat& depth_mm, const CameraConfig& camera, const FitConfig& config) {
  config.validate("scene estimate");
  const auto t0 = std::chrono::steady_clock::now();
  Fitter fitter(estimate, segments, depth_mm, camera, config);
  if (config.depth_scale) estimate.depth_scale = fitter.measure_scale();
  fitter.set_scale(estimate.depth_scale);
  fitter.measure();
  estimate.residual_before_mm = estimate.residual_mm;
  if (config.enabled && !estimate.scene.objects.empty()) {
    for (int s = 0; s < config.sweeps; ++s) fitter.sweep(s + 1 == config.sweeps);
    // The simulator takes overlaps of a fraction of a millimetre (its soft contacts); a deeper
    // one the fit's penalty left is removed by the smallest moves.
    double deepest = 0;
    const std::vector<OrientedBox> panels = shelf_panel_boxes(estimate.scene.shelf);
    for (std::size_t i = 0; i < estimate.scene.objects.size(); ++i) {
      const OrientedBox a = oriented_box(estimate.scene.objects[i]);
      for (const OrientedBox& p : panels) deepest = std::max(deepest, penetration_depth(a, p));
      for (std::size_t j = i + 1; j < estimate.scene.objects.size(); ++j)
        deepest = std::max(deepest, penetration_depth(a, oriented_box(estimate.scene.objects[j])));
    }
    std::vector<bool> trimmable;
    for (const EstimatedBox& b : estimate.boxes) trimmable.push_back(!b.size_from_set);
    if (deepest > 0.001) separate_boxes(estimate.scene, trimmable, 0.0002, 2);
    for (std::size_t i = 0; i < estimate.boxes.size(); ++i)
      estimate.boxes[i].object = estimate.scene.objects[i];
    fitter.measure();
  }
  estimate.fit_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void measure_residual(SceneEstimate& estimate, const std::vector<Segment>& segments,
                      const cv::Mat& depth_mm, const CameraConfig& camera,
                      const FitConfig& config) {
  Fitter fitter(estimate, segments, depth_mm, camera, config);
  fitter.set_scale(estimate.depth_scale);
  fitter.measure();
}

}  // namespace shelfpick::perception
