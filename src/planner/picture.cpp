#include "planner/picture.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <set>

#include "common/error.hpp"
#include "scene/box_geometry.hpp"

namespace shelfpick::planner {

void CompletionConfig::validate(const std::string& context) const {
  auto bad = [&](const std::string& what) { throw Error(context + ": completion: " + what); };
  if (!(motion_m > 0 && motion_m < 0.1)) bad("motion_m must be in (0, 0.1)");
  if (max_completions < 1 || max_completions > 16) bad("max_completions must be in [1, 16]");
  if (proposals < 1 || proposals > 16) bad("proposals must be in [1, 16]");
  if (!(weight_motion_m > 0 && weight_motion_m < 1)) bad("weight_motion_m must be in (0, 1)");
}

int ScenePicture::usable_hypotheses() const {
  return static_cast<int>(std::count_if(hypotheses.begin(), hypotheses.end(),
                                        [](const SettledHypothesis& h) { return h.usable; }));
}

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// The six orientations' (width, depth, height) of a box size, without repeats.
std::vector<Vec3> orientations(const Vec3& s) {
  std::vector<Vec3> out;
  for (const Vec3& o : {Vec3{s.x, s.y, s.z}, Vec3{s.y, s.x, s.z}, Vec3{s.x, s.z, s.y},
                        Vec3{s.z, s.x, s.y}, Vec3{s.y, s.z, s.x}, Vec3{s.z, s.y, s.x}}) {
    bool seen = false;
    for (const Vec3& p : out) seen = seen || (p - o).norm() < 1e-6;
    if (!seen) out.push_back(o);
  }
  return out;
}

/// How many of a proposed box's sampled pixels the camera would see with a depth the photo
/// does not have (more than 10 mm off; pixels without a return do not count).
int seen_pixels(const SceneObject& box, const Scene& scene, const cv::Mat& depth,
                const CameraConfig& camera) {
  const CameraPose pose = camera_pose(camera);
  const Intrinsics& k = camera.intrinsics;
  int lo_u = k.width, lo_v = k.height, hi_u = -1, hi_v = -1;
  for (const Vec3& c : box_corners(box)) {
    const Vec3 p = pose.to_camera(c);
    if (p.z <= 0.01) return 1 << 20;
    lo_u = std::min(lo_u, int(std::floor(k.fx * p.x / p.z + k.cx)));
    hi_u = std::max(hi_u, int(std::ceil(k.fx * p.x / p.z + k.cx)));
    lo_v = std::min(lo_v, int(std::floor(k.fy * p.y / p.z + k.cy)));
    hi_v = std::max(hi_v, int(std::ceil(k.fy * p.y / p.z + k.cy)));
  }
  const cv::Rect r =
      cv::Rect(lo_u, lo_v, hi_u - lo_u + 1, hi_v - lo_v + 1) & cv::Rect(0, 0, k.width, k.height);
  if (r.area() == 0) return 0;
  const int stride = std::max(1, int(std::ceil(std::sqrt(double(r.area()) / 600))));
  const RayBox mine = ray_box(box.pose.position, box.size * 0.5, box.pose.orientation, 0);
  const std::vector<RayBox> others = scene_ray_boxes(scene);
  int seen = 0;
  for (int v = r.y + stride / 2; v < r.y + r.height; v += stride)
    for (int u = r.x + stride / 2; u < r.x + r.width; u += stride) {
      const Vec3 dir = pixel_ray(pose, k, u, v);
      const double t = ray_entry(mine, pose.position, dir);
      if (!std::isfinite(t)) continue;
      bool hidden = false;
      for (const RayBox& o : others)
        if (ray_entry(o, pose.position, dir) < t) {
          hidden = true;
          break;
        }
      if (hidden) continue;
      const int d = depth.at<std::uint16_t>(v, u);
      if (d > 0 && std::abs(t * 1000 - d) > 10) seen += stride * stride;
    }
  return seen;
}

/// The farthest a seen box of the fitted estimate `fitted` lies from its fitted pose at rest
/// (the seen boxes come first in every completion).
double seen_motion(const perception::SceneEstimate& fitted, const SettledHypothesis& rest) {
  double m = 0;
  for (std::size_t i = 0; i < fitted.boxes.size() && i < rest.scene.objects.size(); ++i)
    if (!fitted.boxes[i].hidden)
      m = std::max(
          m, (rest.scene.objects[i].pose.position - fitted.scene.objects[i].pose.position).norm());
  return m;
}

}  // namespace

std::vector<HiddenSupport> hidden_supports(const perception::SceneEstimate& estimate, int box,
                                           const cv::Mat& depth_mm, const CameraConfig& camera,
                                           const std::vector<Vec3>& box_sizes, int max) {
  const Scene& scene = estimate.scene;
  const SceneObject& u = scene.objects.at(std::size_t(box));
  const Shelf& shelf = scene.shelf;
  constexpr double gap = 0.0005, margin = 0.01, max_lift = 0.003, max_drop = 0.012;
  constexpr int max_stack = 2;
  double bottom = 1e9;
  for (const Vec3& c : box_corners(u)) bottom = std::min(bottom, c.z);
  const Vec3 com = u.pose.position;
  // What the support stands on: the floor, or the highest box under the centre of mass whose
  // top lies below the box.
  double base = 0;
  for (std::size_t j = 0; j < scene.objects.size(); ++j) {
    if (int(j) == box) continue;
    Vec3 lo{1e9, 1e9, 1e9}, hi{-1e9, -1e9, -1e9};
    for (const Vec3& c : box_corners(scene.objects[j]))
      lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)},
      hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
    if (com.x > lo.x && com.x < hi.x && com.y > lo.y && com.y < hi.y && hi.z < bottom - 0.005)
      base = std::max(base, hi.z);
  }
  const double room = bottom - base - gap;  // the support's height at most, unless the box rises
  if (room < 0.01) return {};
  // Sizes (width, depth, height of one box) and how many stacked, whose height fits under it.
  std::vector<std::pair<Vec3, int>> sizes;
  if (box_sizes.empty()) {
    sizes.push_back({{std::min(0.08, u.size.x), 0.06, room - gap}, 1});
  } else {
    for (const Vec3& s : box_sizes)
      for (const Vec3& o : orientations(s))
        for (int n = 1; n <= max_stack; ++n) {
          const double h = n * o.z + (n - 1) * gap;
          if (h + gap <= room + max_lift && h + gap >= room - max_drop) sizes.push_back({o, n});
        }
  }
  auto height = [&](const std::pair<Vec3, int>& s) {
    return s.second * s.first.z + (s.second - 1) * gap;
  };
  // Best first: the height nearest the gap, then fewer boxes.
  std::sort(sizes.begin(), sizes.end(), [&](const auto& a, const auto& b) {
    const double da = std::abs(room - gap - height(a)), db = std::abs(room - gap - height(b));
    return std::abs(da - db) > 1e-6 ? da < db : a.second < b.second;
  });
  const std::vector<OrientedBox> panels = shelf_panel_boxes(shelf);
  std::vector<HiddenSupport> out;
  for (const auto& size : sizes) {
    if (int(out.size()) >= max) break;
    const Vec3& s = size.first;
    const double lift = std::max(0.0, height(size) + 2 * gap - room);
    // The seen box raised by the lift (when it must) is what the support must not touch.
    Scene raised = scene;
    raised.objects[std::size_t(box)].pose.position.z += lift;
    // Under the centre of mass (within `margin` of the support's edges), as far back as the
    // shelf allows: the camera sees least there.
    const double y_hi = std::min(com.y + s.y / 2 - margin, shelf.depth - s.y / 2 - gap);
    const double y_lo = std::max(com.y - s.y / 2 + margin, s.y / 2 + gap);
    bool placed = false;
    for (const double dx : {0.0, -0.25, 0.25}) {
      const double x = std::clamp(com.x + dx * s.x, -shelf.width / 2 + s.x / 2 + gap,
                                  shelf.width / 2 - s.x / 2 - gap);
      if (std::abs(x - com.x) > s.x / 2 - margin) continue;
      for (double y = y_hi; y >= y_lo - 1e-9 && !placed; y -= 0.005) {
        HiddenSupport hs;
        hs.lift_m = lift;
        bool clear = true;
        for (int k = 0; k < size.second && clear; ++k) {
          SceneObject h;
          h.type = "hidden";
          h.size = s;
          h.pose.position = {x, y, base + gap + k * (s.z + gap) + s.z / 2};
          const OrientedBox hb = oriented_box(h);
          for (const OrientedBox& p : panels) clear = clear && penetration_depth(hb, p) < 0;
          for (const SceneObject& o : raised.objects)
            clear = clear && penetration_depth(hb, oriented_box(o)) < 0;
          if (clear && seen_pixels(h, raised, depth_mm, camera) > 8) clear = false;
          hs.boxes.push_back(h);
        }
        if (!clear) continue;
        out.push_back(std::move(hs));
        placed = true;
      }
      if (placed) break;
    }
  }
  return out;
}

ScenePicture build_picture(const std::vector<perception::Segment>& segments,
                           const cv::Mat& depth_mm, const CameraConfig& camera,
                           const VerifyConfig& config, int hypotheses) {
  const auto t0 = Clock::now();
  ScenePicture pic;
  VerifyConfig rest = config;
  rest.settle = "held";
  if (rest.settle_time_s <= 0) rest.settle_time_s = 0.5;
  perception::SceneEstimate est =
      perception::estimate_scene(segments, depth_mm, camera, Shelf{}, config.estimate);
  perception::fit_scene(est, segments, depth_mm, camera, config.fit);
  pic.fit_ms = ms_since(t0);
  const auto deadline_passed = [&] {
    return config.deadline_ms > 0 && ms_since(t0) > config.deadline_ms;
  };

  // The fitted estimate released: which seen boxes need support the view does not show.
  const auto tr = Clock::now();
  Completion plain;
  plain.estimate = est;
  plain.rest = settle_hypothesis(est, rest, 0);
  plain.seen_motion_m = plain.rest.usable ? seen_motion(est, plain.rest) : 1.0;
  pic.rest_ms = ms_since(tr);
  for (std::size_t i = 0; i < est.boxes.size() && i < plain.rest.moved.size(); ++i)
    if (plain.rest.moved[i] > config.completion.motion_m) pic.unsupported.push_back(int(i));
  std::vector<Completion> completions;
  completions.push_back(std::move(plain));

  // Completions: the k-th proposal under every box that needs support (bottom boxes first, so
  // that a proposal does not stand where an earlier one does).
  const auto tc = Clock::now();
  if (config.completion.enabled && !pic.unsupported.empty() && !deadline_passed()) {
    std::vector<int> order = pic.unsupported;
    std::sort(order.begin(), order.end(), [&](int a, int b) {
      return est.scene.objects[std::size_t(a)].pose.position.z <
             est.scene.objects[std::size_t(b)].pose.position.z;
    });
    std::vector<std::vector<HiddenSupport>> proposals;
    for (const int b : order)
      proposals.push_back(hidden_supports(est, b, depth_mm, camera, config.estimate.box_sizes,
                                          config.completion.proposals));
    std::vector<perception::SceneEstimate> variants;
    std::set<std::vector<double>> distinct;
    for (int k = 0; k < config.completion.proposals; ++k) {
      perception::SceneEstimate v = est;
      std::vector<double> key;
      for (std::size_t b = 0; b < proposals.size(); ++b) {
        const auto& options = proposals[b];
        if (options.empty()) continue;
        const HiddenSupport& hs =
            options[std::min<std::size_t>(std::size_t(k), options.size() - 1)];
        bool clear = true;
        for (const SceneObject& h : hs.boxes)
          for (std::size_t j = est.scene.objects.size(); j < v.scene.objects.size(); ++j)
            clear =
                clear && penetration_depth(oriented_box(h), oriented_box(v.scene.objects[j])) < 0;
        if (!clear) continue;
        for (const SceneObject& h : hs.boxes) {
          perception::EstimatedBox eb;
          eb.hidden = true;
          eb.object = h;
          eb.size_from_set = !config.estimate.box_sizes.empty();
          eb.size_source = eb.size_from_set ? "object set (hidden)" : "gap (hidden)";
          eb.depth_min = eb.depth_max = h.size.y;
          eb.sigma_position_m = {0.005, 0.005, 0.001};
          eb.sigma_rotation_deg = {0.5, 0.5, 2};
          v.boxes.push_back(eb);
          v.scene.objects.push_back(h);
          for (double x : {h.size.x, h.size.y, h.size.z, h.pose.position.x, h.pose.position.y,
                           h.pose.position.z})
            key.push_back(std::round(x * 1e4));
        }
        v.scene.objects[std::size_t(order[b])].pose.position.z += hs.lift_m;
      }
      if (v.scene.objects.size() > est.scene.objects.size() && distinct.insert(key).second) {
        // A lifted box may now touch the one above it: the smallest moves part them.
        perception::separate_boxes(v.scene, std::vector<bool>(v.scene.objects.size(), false),
                                   0.0003, 2);
        for (std::size_t i = 0; i < v.boxes.size(); ++i) v.boxes[i].object = v.scene.objects[i];
        variants.push_back(std::move(v));
      }
    }
    std::vector<Completion> done(variants.size());
    parallel_jobs(config.threads, int(variants.size()), [&](int j) {
      Completion& c = done[std::size_t(j)];
      c.estimate = std::move(variants[std::size_t(j)]);
      c.hidden = int(c.estimate.scene.objects.size() - est.scene.objects.size());
      c.rest = settle_hypothesis(c.estimate, rest, 0);
      c.seen_motion_m = c.rest.usable ? seen_motion(est, c.rest) : 1.0;
    });
    for (Completion& c : done) completions.push_back(std::move(c));
  }
  pic.completion_ms = ms_since(tc);
  // Best first: the seen boxes moving least on the way to rest; usable before not.
  std::stable_sort(completions.begin(), completions.end(),
                   [](const Completion& a, const Completion& b) {
                     if (a.rest.usable != b.rest.usable) return a.rest.usable;
                     return a.seen_motion_m < b.seen_motion_m;
                   });
  if (int(completions.size()) > config.completion.max_completions)
    completions.resize(std::size_t(config.completion.max_completions));
  double total = 0;
  for (Completion& c : completions) {
    c.weight = c.rest.usable ? std::exp(-c.seen_motion_m / config.completion.weight_motion_m) : 0;
    total += c.weight;
  }
  for (Completion& c : completions) c.weight = total > 0 ? c.weight / total : 0;
  // Each completion's estimate with its scene at rest (the sigmas and ranges stay the fit's).
  for (Completion& c : completions) {
    if (c.rest.usable) c.estimate.scene = c.rest.scene;
    for (std::size_t i = 0; i < c.estimate.boxes.size(); ++i)
      c.estimate.boxes[i].object = c.estimate.scene.objects[i];
  }
  pic.estimate = completions.front().estimate;
  perception::measure_residual(pic.estimate, segments, depth_mm, camera, config.fit);

  // Hypotheses: the completions at rest first, then spread copies of them in turn.
  const auto th = Clock::now();
  if (hypotheses > 0) {
    const int nc = int(completions.size());
    pic.hypotheses.resize(std::size_t(hypotheses));
    pic.completion_of.resize(std::size_t(hypotheses));
    std::vector<char> ran(std::size_t(hypotheses), 0);
    parallel_jobs(config.threads, hypotheses, [&](int k) {
      const int c = k % nc;
      pic.completion_of[std::size_t(k)] = c;
      if (k < nc) {
        pic.hypotheses[std::size_t(k)] = completions[std::size_t(c)].rest;
        ran[std::size_t(k)] = 1;
        return;
      }
      if (deadline_passed()) return;
      pic.hypotheses[std::size_t(k)] =
          settle_hypothesis(completions[std::size_t(c)].estimate, config, k);
      ran[std::size_t(k)] = 1;
    });
    // Hypotheses the deadline left unsettled are not usable.
    for (int k = 0; k < hypotheses; ++k)
      if (!ran[std::size_t(k)]) pic.hypotheses[std::size_t(k)].usable = false;
    // Weights: each completion's weight shared by its usable hypotheses.
    std::vector<int> per(std::size_t(nc), 0);
    for (int k = 0; k < hypotheses; ++k)
      per[std::size_t(pic.completion_of[std::size_t(k)])] += pic.hypotheses[std::size_t(k)].usable;
    pic.weights.assign(std::size_t(hypotheses), 0);
    double sum = 0;
    for (int k = 0; k < hypotheses; ++k) {
      const int c = pic.completion_of[std::size_t(k)];
      if (!pic.hypotheses[std::size_t(k)].usable) continue;
      pic.weights[std::size_t(k)] = completions[std::size_t(c)].weight / per[std::size_t(c)];
      sum += pic.weights[std::size_t(k)];
    }
    // (every usable completion has weight 0 only when none came to rest: equal weights)
    for (int k = 0; k < hypotheses; ++k)
      pic.weights[std::size_t(k)] =
          sum > 0 ? pic.weights[std::size_t(k)] / sum
                  : (pic.hypotheses[std::size_t(k)].usable ? 1.0 / pic.usable_hypotheses() : 0);
  }
  pic.hypotheses_ms = ms_since(th);
  pic.completions = std::move(completions);
  pic.ms = ms_since(t0);
  return pic;
}

}  // namespace shelfpick::planner
