#include "perception/box_estimate.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <opencv2/imgproc.hpp>

#include "common/error.hpp"
#include "common/rng.hpp"
#include "scene/box_geometry.hpp"

namespace shelfpick::perception {

void BoxEstimateConfig::validate(const std::string& context) const {
  auto bad = [&](const std::string& what) { throw Error(context + ": " + what); };
  for (const Vec3& s : box_sizes)
    if (!(s.x > 0 && s.y > 0 && s.z > 0)) bad("box sizes must be > 0");
  if (!(size_tolerance_m >= 0 && size_tolerance_m < 0.1))
    bad("size_tolerance_m must be in [0, 0.1)");
  if (!(min_depth_m > 0 && min_depth_m < 1)) bad("min_depth_m must be in (0, 1)");
  if (!(edge_percentile >= 0 && edge_percentile < 0.5)) bad("edge_percentile must be in [0, 0.5)");
  if (!(occluded_fraction > 0 && occluded_fraction <= 1))
    bad("occluded_fraction must be in (0, 1]");
  if (!(gap_m >= 0 && gap_m < 0.01)) bad("gap_m must be in [0, 0.01)");
}

void HypothesisConfig::validate(const std::string& context) const {
  auto bad = [&](const std::string& what) { throw Error(context + ": " + what); };
  if (count < 1 || count > 64) bad("hypotheses must be in [1, 64]");
  if (!(position_sigma_m >= 0 && position_sigma_m < 0.05))
    bad("position_sigma_m must be in [0, 0.05)");
  if (!(yaw_sigma_deg >= 0 && yaw_sigma_deg < 30)) bad("yaw_sigma_deg must be in [0, 30)");
  if (spread != "fit" && spread != "fixed") bad("spread must be \"fit\" or \"fixed\"");
}

int SceneEstimate::object_of_segment(int id) const {
  for (std::size_t i = 0; i < boxes.size(); ++i)
    if (boxes[i].segment == id) return static_cast<int>(i);
  return -1;
}

namespace {

/// Rotation whose columns are the axes x, y, z (orthonormal, right-handed).
Quat quat_from_axes(const Vec3& x, const Vec3& y, const Vec3& z) {
  // m(r, c) = row r of column c: m00 = x.x, m10 = x.y, m01 = y.x, ...
  const double m00 = x.x, m10 = x.y, m20 = x.z, m01 = y.x, m11 = y.y, m21 = y.z, m02 = z.x,
               m12 = z.y, m22 = z.z;
  const double tr = m00 + m11 + m22;
  Quat q;
  if (tr > 0) {
    const double s = std::sqrt(tr + 1.0) * 2;
    q = {0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s};
  } else if (m00 > m11 && m00 > m22) {
    const double s = std::sqrt(1.0 + m00 - m11 - m22) * 2;
    q = {(m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s};
  } else if (m11 > m22) {
    const double s = std::sqrt(1.0 + m11 - m00 - m22) * 2;
    q = {(m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s};
  } else {
    const double s = std::sqrt(1.0 + m22 - m00 - m11) * 2;
    q = {(m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s};
  }
  return q.normalized();
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

/// Fractions of a mask's border pixels (left, right, top, bottom ends of its rows and columns)
/// with another segment's return nearer than the pixel by more than 10 mm within 3 pixels
/// beyond (`owner`: CV_32SC1 segment index + 1 per pixel, 0 none).
std::array<double, 4> occlusion_fractions(const cv::Mat& mask, const cv::Mat& depth,
                                          const cv::Mat& owner) {
  std::array<int, 4> hit{{0, 0, 0, 0}}, all{{0, 0, 0, 0}};
  auto nearer = [&](int v, int u, int dv, int du) {
    const int d0 = depth.at<std::uint16_t>(v, u);
    for (int k = 1; k <= 3; ++k) {
      const int vv = v + dv * k, uu = u + du * k;
      if (vv < 0 || uu < 0 || vv >= depth.rows || uu >= depth.cols) return false;
      if (mask.at<std::uint8_t>(vv, uu)) continue;
      if (owner.at<int>(vv, uu) == 0) continue;  // the shelf or nothing: not an occluder
      const int d = depth.at<std::uint16_t>(vv, uu);
      if (d > 0 && d0 > 0 && d < d0 - 10) return true;
    }
    return false;
  };
  for (int v = 0; v < mask.rows; ++v) {
    int lo = -1, hi = -1;
    for (int u = 0; u < mask.cols; ++u)
      if (mask.at<std::uint8_t>(v, u)) {
        if (lo < 0) lo = u;
        hi = u;
      }
    if (lo < 0) continue;
    ++all[0], ++all[1];
    hit[0] += nearer(v, lo, 0, -1);
    hit[1] += nearer(v, hi, 0, 1);
  }
  for (int u = 0; u < mask.cols; ++u) {
    int lo = -1, hi = -1;
    for (int v = 0; v < mask.rows; ++v)
      if (mask.at<std::uint8_t>(v, u)) {
        if (lo < 0) lo = v;
        hi = v;
      }
    if (lo < 0) continue;
    ++all[2], ++all[3];
    hit[2] += nearer(lo, u, -1, 0);
    hit[3] += nearer(hi, u, 1, 0);
  }
  std::array<double, 4> f{};
  for (int k = 0; k < 4; ++k) f[k] = all[k] ? double(hit[k]) / all[k] : 0.0;
  return f;
}

/// The extent of a box of `known` size (width, height) placed over the visible interval
/// [lo, hi]: kept at the unoccluded edge, centred when both or neither are occluded.
std::pair<double, double> place(double lo, double hi, double known, bool lo_hidden,
                                bool hi_hidden) {
  const double extra = known - (hi - lo);
  if (extra <= 0) {
    const double c = (lo + hi) / 2;
    return {c - known / 2, c + known / 2};
  }
  if (lo_hidden && !hi_hidden) return {hi - known, hi};
  if (hi_hidden && !lo_hidden) return {lo, lo + known};
  return {lo - extra / 2, hi + extra / 2};
}

/// The orientation of the box whose visible surfaces are `pts` (shelf frame): the rotation
/// (yaw within 15 degrees: piles are spawned within 5; pitch and roll within 45 degrees, a
/// box's 90-degree symmetry covering the rest) whose
/// axis-aligned extents of the points enclose the smallest volume (each extent plus 2 mm, so a
/// face seen alone still counts), coarse (5 degrees) then fine (1 degree). Returns the axes
/// nearest to the shelf's x, y and z, right-handed.
std::array<Vec3, 3> box_axes(const std::vector<Vec3>& all) {
  std::vector<Vec3> pts;
  const std::size_t stride = std::max<std::size_t>(1, all.size() / 200);
  for (std::size_t i = 0; i < all.size(); i += stride) pts.push_back(all[i]);
  auto axes_of = [](double yaw, double pitch, double roll) {
    const Quat q = Quat::from_axis_angle({0, 0, 1}, yaw) * Quat::from_axis_angle({1, 0, 0}, pitch) *
                   Quat::from_axis_angle({0, 1, 0}, roll);
    return std::array<Vec3, 3>{{q.rotate({1, 0, 0}), q.rotate({0, 1, 0}), q.rotate({0, 0, 1})}};
  };
  auto volume = [&](const std::array<Vec3, 3>& ax) {
    double v = 1;
    for (const Vec3& a : ax) {
      double lo = 1e9, hi = -1e9;
      for (const Vec3& p : pts) {
        const double d = p.dot(a);
        lo = std::min(lo, d), hi = std::max(hi, d);
      }
      v *= hi - lo + 0.002;
    }
    return v;
  };
  const double deg = M_PI / 180;
  double best = 1e18, by = 0, bp = 0, br = 0;
  for (int y = -15; y <= 15; y += 5)
    for (int p = -45; p < 45; p += 5)
      for (int r = -45; r < 45; r += 5) {
        const double v = volume(axes_of(y * deg, p * deg, r * deg));
        if (v < best) best = v, by = y, bp = p, br = r;
      }
  const double cy = by, cp = bp, cr = br;
  for (int y = -4; y <= 4; ++y)
    for (int p = -4; p <= 4; ++p)
      for (int r = -4; r <= 4; ++r) {
        const double v = volume(axes_of((cy + y) * deg, (cp + p) * deg, (cr + r) * deg));
        if (v < best) best = v, by = cy + y, bp = cp + p, br = cr + r;
      }
  std::array<Vec3, 3> ax = axes_of(by * deg, bp * deg, br * deg);
  // Name them by the shelf axes they are nearest to.
  std::array<Vec3, 3> out;
  std::array<bool, 3> used{{false, false, false}};
  for (int k : {2, 1, 0}) {  // up first, then into the shelf
    const Vec3 e = k == 0 ? Vec3{1, 0, 0} : k == 1 ? Vec3{0, 1, 0} : Vec3{0, 0, 1};
    int pick = -1;
    double most = -1;
    for (int j = 0; j < 3; ++j)
      if (!used[j] && std::abs(ax[j].dot(e)) > most) most = std::abs(ax[j].dot(e)), pick = j;
    used[pick] = true;
    out[k] = ax[pick].dot(e) < 0 ? ax[pick] * -1.0 : ax[pick];
  }
  out[0] = out[1].cross(out[2]);
  return out;
}

/// Axes from the segment's faces: y against the face looking most toward the open front (a
/// fifth of the pixels at least), z the normal of a top face seen well (within 50 degrees of
/// vertical, 30 % of the front's pixels), else the roll from the front's outline (the smallest
/// rectangle around its points in its plane).
std::array<Vec3, 3> face_axes(const Segment& seg, const std::vector<Vec3>& pts,
                              const std::vector<bool>& on_front_of, const CameraPose& pose,
                              int front_face) {
  Vec3 n = pose.direction_to_shelf(seg.faces.empty() ? seg.front_normal
                                                     : seg.faces[std::size_t(front_face)].normal)
               .normalized();
  if (n.y > 0) n = n * -1.0;
  Vec3 y_axis = n * -1.0;
  if (y_axis.y < 0.5) y_axis = {0, 1, 0};
  Vec3 z_axis = (Vec3{0, 0, 1} - y_axis * y_axis.z).normalized();
  Vec3 x_axis = y_axis.cross(z_axis).normalized();
  z_axis = x_axis.cross(y_axis).normalized();
  int top_face = -1;
  for (std::size_t f = 0; f < seg.faces.size(); ++f) {
    if (static_cast<int>(f) == front_face) continue;
    Vec3 fn = pose.direction_to_shelf(seg.faces[f].normal).normalized();
    if (fn.z < 0) fn = fn * -1.0;
    if (fn.z > std::cos(50 * M_PI / 180) &&
        seg.faces[f].pixels * 10 >= seg.faces[std::size_t(front_face)].pixels * 3 &&
        (top_face < 0 || seg.faces[f].pixels > seg.faces[std::size_t(top_face)].pixels))
      top_face = static_cast<int>(f);
  }
  if (top_face >= 0) {
    Vec3 up = pose.direction_to_shelf(seg.faces[std::size_t(top_face)].normal).normalized();
    if (up.z < 0) up = up * -1.0;
    const Vec3 y = (y_axis - up * y_axis.dot(up)).normalized();
    if (y.norm() > 0.5 && y.y > 0.5) {
      z_axis = up;
      y_axis = y;
      x_axis = y_axis.cross(z_axis).normalized();
    }
    return {{x_axis, y_axis, z_axis}};
  }
  std::vector<cv::Point2f> flat;
  for (std::size_t i = 0; i < pts.size(); ++i)
    if (on_front_of[i])
      flat.emplace_back(static_cast<float>(pts[i].dot(x_axis) * 1000),
                        static_cast<float>(pts[i].dot(z_axis) * 1000));
  if (flat.size() >= 20) {
    cv::Point2f corner[4];
    cv::minAreaRect(flat).points(corner);
    const cv::Point2f e = corner[1] - corner[0];
    double theta = std::atan2(e.y, e.x);
    while (theta > M_PI / 4) theta -= M_PI / 2;
    while (theta <= -M_PI / 4) theta += M_PI / 2;
    const Vec3 x0 = x_axis, z0 = z_axis;
    x_axis = x0 * std::cos(theta) + z0 * std::sin(theta);
    z_axis = x0 * -std::sin(theta) + z0 * std::cos(theta);
  }
  return {{x_axis, y_axis, z_axis}};
}

/// Mean distance of the points to the surface of the box with these axes around them (each
/// point to the nearest of the six face planes at the 2 % / 98 % extents): visible points lie
/// on faces of the right box.
double face_residual(const std::vector<Vec3>& pts, const std::array<Vec3, 3>& ax) {
  if (pts.empty()) return 0;
  std::array<double, 3> lo{}, hi{};
  for (int k = 0; k < 3; ++k) {
    std::vector<double> d;
    for (const Vec3& p : pts) d.push_back(p.dot(ax[k]));
    lo[k] = percentile(d, 0.02);
    hi[k] = percentile(d, 0.98);
  }
  double sum = 0;
  for (const Vec3& p : pts) {
    double best = 1e9;
    for (int k = 0; k < 3; ++k) {
      const double d = p.dot(ax[k]);
      best = std::min({best, std::abs(d - lo[k]), std::abs(d - hi[k])});
    }
    sum += best;
  }
  return sum / pts.size();
}

}  // namespace

SceneEstimate estimate_scene(const std::vector<Segment>& segments, const cv::Mat& depth_mm,
                             const CameraConfig& camera, const Shelf& shelf,
                             const BoxEstimateConfig& config) {
  config.validate("scene estimate");
  const auto t0 = std::chrono::steady_clock::now();
  SceneEstimate est;
  est.scene.shelf = shelf;
  est.scene.style = "estimate";
  const CameraPose pose = camera_pose(camera);
  const cv::Mat points = depth_to_points(depth_mm, camera.intrinsics);
  std::vector<bool> trimmable;
  cv::Mat owner = cv::Mat::zeros(depth_mm.size(), CV_32SC1);
  for (std::size_t i = 0; i < segments.size(); ++i)
    owner.setTo(static_cast<int>(i) + 1, segments[i].mask);
  for (const Segment& seg : segments) {
    int front_face = seg.front_face;
    double most_front = 0.5;
    for (std::size_t f = 0; f < seg.faces.size(); ++f) {
      const Vec3 fn = pose.direction_to_shelf(seg.faces[f].normal).normalized();
      if (seg.faces[f].pixels * 5 < seg.area) continue;
      if (std::abs(fn.y) > most_front)
        most_front = std::abs(fn.y), front_face = static_cast<int>(f);
    }
    std::vector<Vec3> pts;
    std::vector<bool> on_front;
    const cv::Mat& front_mask =
        seg.faces.empty() ? seg.mask : seg.faces[static_cast<std::size_t>(front_face)].mask;
    for (int v = 0; v < seg.mask.rows; ++v)
      for (int u = 0; u < seg.mask.cols; ++u) {
        if (!seg.mask.at<std::uint8_t>(v, u)) continue;
        const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
        if (!std::isfinite(p[2])) continue;
        pts.push_back(pose.to_shelf({p[0], p[1], p[2]}));
        on_front.push_back(front_mask.at<std::uint8_t>(v, u) != 0);
      }
    if (pts.size() < 10) continue;
    // Two estimates of the orientation, the faces' and the smallest enclosing box's: the one
    // whose faces the points lie on more closely.
    const std::array<Vec3, 3> by_faces = face_axes(seg, pts, on_front, pose, front_face);
    const std::array<Vec3, 3> by_volume = box_axes(pts);
    const std::array<Vec3, 3> axes =
        face_residual(pts, by_faces) <= face_residual(pts, by_volume) ? by_faces : by_volume;
    const Vec3 &x_axis = axes[0], &y_axis = axes[1], &z_axis = axes[2];

    std::vector<double> ax, ay, az;
    for (const Vec3& p : pts)
      ax.push_back(p.dot(x_axis)), ay.push_back(p.dot(y_axis)), az.push_back(p.dot(z_axis));
    const double q = config.edge_percentile;
    const double x_lo = percentile(ax, q), x_hi = percentile(ax, 1 - q);
    const double z_lo = percentile(az, q), z_hi = percentile(az, 1 - q);
    // The front face: the nearest points along y.
    const double y_front = percentile(ay, q), y_far = percentile(ay, 1 - q);

    EstimatedBox box;
    box.segment = seg.id;
    box.seen = {x_hi - x_lo, std::max(0.0, y_far - y_front), z_hi - z_lo};
    const std::array<double, 4> occ = occlusion_fractions(seg.mask, depth_mm, owner);
    for (int k = 0; k < 4; ++k) box.occluded[k] = occ[k] >= config.occluded_fraction;

    // Behind the front face: to the back wall at most.
    const double room = std::max(config.min_depth_m, shelf.depth - y_front);
    double width = box.seen.x, height = box.seen.z, depth = 0;
    // The object set: the size (in any orientation) whose width and height the visible extents
    // exceed by no more than the tolerance, and whose extents are seen best.
    double best = 1e9;
    for (const Vec3& s : config.box_sizes) {
      const std::array<double, 3> e{{s.x, s.y, s.z}};
      const int perm[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
      for (const auto& p : perm) {
        const double w = e[p[0]], d = e[p[1]], h = e[p[2]];
        const double tol = config.size_tolerance_m;
        if (box.seen.x > w + tol || box.seen.z > h + tol || box.seen.y > d + tol) continue;
        // Overshoots (the view is larger than the box, within the tolerance) count three
        // times, shortfalls where the side is not hidden fully, hidden ones a quarter.
        const bool w_hidden = box.occluded[0] || box.occluded[1];
        const bool h_hidden = box.occluded[2] || box.occluded[3];
        auto miss = [](double seen, double size, bool hidden) {
          return seen > size ? 3 * (seen - size) : (size - seen) * (hidden ? 0.25 : 1);
        };
        const double cost = miss(box.seen.x, w, w_hidden) + miss(box.seen.z, h, h_hidden) +
                            0.1 * std::max(0.0, d - room) +
                            (box.seen.y > d ? 3 * (box.seen.y - d) : 0.0);
        if (cost < best) best = cost, width = w, height = h, depth = d;
      }
    }
    if (best < 1e9) {
      box.size_from_set = true;
      box.size_source = "object set";
      box.depth_min = box.depth_max = depth;
    } else {
      box.size_source = "view";
      box.depth_min = std::min(room, std::max(config.min_depth_m, box.seen.y));
      box.depth_max = room;
      depth = box.depth_max;  // the back wall or the box behind: separate_boxes trims it
    }
    const auto [x0, x1] = place(x_lo, x_hi, width, box.occluded[0], box.occluded[1]);
    // Image top is up: the box hangs from its visible top when its bottom is hidden.
    const auto [z0, z1] = place(z_lo, z_hi, height, box.occluded[3], box.occluded[2]);
    const Vec3 centre =
        x_axis * ((x0 + x1) / 2) + y_axis * (y_front + depth / 2) + z_axis * ((z0 + z1) / 2);
    box.object.type = box.size_from_set ? "estimated" : "estimated-view";
    box.object.size = {x1 - x0, depth, z1 - z0};
    box.object.pose = {centre, quat_from_axes(x_axis, y_axis, z_axis)};
    est.boxes.push_back(box);
    est.scene.objects.push_back(box.object);
    trimmable.push_back(!box.size_from_set);
  }
  separate_boxes(est.scene, trimmable, config.gap_m);
  // Boxes still overlapping by more than the simulator allows (2 mm; two segments of one box,
  // say): the one seen less is left out (its segment's candidates are then not estimated).
  for (;;) {
    double worst = 0.0015;
    std::size_t drop = est.boxes.size();
    for (std::size_t i = 0; i < est.boxes.size(); ++i)
      for (std::size_t j = i + 1; j < est.boxes.size(); ++j) {
        const double d = penetration_depth(oriented_box(est.scene.objects[i]),
                                           oriented_box(est.scene.objects[j]));
        if (d <= worst) continue;
        worst = d;
        const auto seen = [&](std::size_t k) { return est.boxes[k].seen.x * est.boxes[k].seen.z; };
        drop = seen(i) < seen(j) ? i : j;
      }
    if (drop == est.boxes.size()) break;
    est.boxes.erase(est.boxes.begin() + static_cast<std::ptrdiff_t>(drop));
    est.scene.objects.erase(est.scene.objects.begin() + static_cast<std::ptrdiff_t>(drop));
  }
  for (std::size_t i = 0; i < est.boxes.size(); ++i) {
    est.boxes[i].object = est.scene.objects[i];
    if (!est.boxes[i].size_from_set)
      est.boxes[i].depth_max = std::max(est.boxes[i].depth_min, est.scene.objects[i].size.y);
  }
  est.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return est;
}

double separate_boxes(Scene& scene, const std::vector<bool>& trimmable, double gap_m, int rounds) {
  const std::vector<OrientedBox> panels = shelf_panel_boxes(scene.shelf);
  const std::size_t n = scene.objects.size();
  // Bottom-up, as gravity stacks them: each box against the shelf and the boxes placed before it.
  std::vector<std::size_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = i;
  // By the centre's height (a tilted box's lowest corner can lie below the box it leans on).
  auto bottom = [&](std::size_t i) { return scene.objects[i].pose.position.z; };
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return bottom(a) < bottom(b); });
  std::vector<bool> placed(n, false);
  auto overlap_of = [&](std::size_t i, bool all) {
    const OrientedBox a = oriented_box(scene.objects[i]);
    double worst = -1;
    for (const OrientedBox& p : panels) worst = std::max(worst, penetration_depth(a, p) + gap_m);
    for (std::size_t j = 0; j < n; ++j)
      if (j != i && (all || placed[j]))
        worst = std::max(worst, penetration_depth(a, oriented_box(scene.objects[j])) + gap_m);
    return worst;
  };
  // First inside the shelf: a box's corners through a wall, the back or the floor move it back
  // in (a trimmable box loses hidden depth at the back instead of moving forward).
  const Shelf& shelf = scene.shelf;
  for (std::size_t i = 0; i < n; ++i) {
    SceneObject& o = scene.objects[i];
    for (int pass = 0; pass < 2; ++pass) {
      Vec3 lo{1e9, 1e9, 1e9}, hi{-1e9, -1e9, -1e9};
      for (const Vec3& c : box_corners(o))
        lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)},
        hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
      const double g = gap_m;
      if (lo.x < -shelf.width / 2 + g) o.pose.position.x += -shelf.width / 2 + g - lo.x;
      if (hi.x > shelf.width / 2 - g) o.pose.position.x -= hi.x - (shelf.width / 2 - g);
      if (lo.z < g) o.pose.position.z += g - lo.z;
      const double back = hi.y - (shelf.depth - g);
      if (back > 0) {
        const Vec3 y_axis = o.pose.orientation.rotate({0, 1, 0});
        if (i < trimmable.size() && trimmable[i] &&
            o.size.y - back / std::max(0.5, y_axis.y) > 0.01) {
          const double t = back / std::max(0.5, y_axis.y);
          o.size.y -= t;
          o.pose.position = o.pose.position - y_axis * (t / 2);
        } else {
          o.pose.position.y -= back;
        }
      }
    }
  }
  for (int round = 0; round < rounds; ++round) {
    std::fill(placed.begin(), placed.end(), false);
    bool moved = false;
    for (const std::size_t i : order) {
      const double o = overlap_of(i, false);
      if (o > 0) {
        moved = true;
        SceneObject& obj = scene.objects[i];
        const SceneObject original = obj;
        // Candidate fixes: up (as far as needed, within 60 mm), sideways or along y (within
        // 10 mm), less hidden depth at the back (trimmable); the smallest that clears wins.
        // None: the box shrinks until it fits.
        double best_cost = 1e9;
        SceneObject best = original;
        auto try_fix = [&](auto apply, double max_amount, double weight) {
          obj = original;
          apply(obj, max_amount);
          if (overlap_of(i, false) > 0) {
            obj = original;
            return;
          }
          double lo = 0, hi = max_amount;
          for (int it = 0; it < 16; ++it) {
            const double mid = (lo + hi) / 2;
            obj = original;
            apply(obj, mid);
            (overlap_of(i, false) > 0 ? lo : hi) = mid;
          }
          obj = original;
          apply(obj, hi);
          if (hi * weight < best_cost) best_cost = hi * weight, best = obj;
          obj = original;
        };
        const Vec3 y_axis = original.pose.orientation.rotate({0, 1, 0});
        if (i < trimmable.size() && trimmable[i])
          try_fix(
              [&](SceneObject& b, double t) {
                b.size.y = original.size.y - t;
                b.pose.position = original.pose.position - y_axis * (t / 2);
              },
              std::max(0.0, original.size.y - 0.01), 0.5);
        // Up, after a sideways (x) shift of up to 10 mm in 1 mm steps: a box between two
        // neighbours on a lower layer.
        for (int dx = -10; dx <= 10; ++dx)
          try_fix(
              [&](SceneObject& b, double t) {
                b.pose.position.x += dx * 0.001;
                b.pose.position.z += t;
              },
              0.06, 1.0 + 1.5 * std::abs(dx) * 0.001 / 0.06);
        for (const Vec3& dir : {Vec3{1, 0, 0}, Vec3{-1, 0, 0}, Vec3{0, 1, 0}, Vec3{0, -1, 0}})
          try_fix([&](SceneObject& b, double t) { b.pose.position = b.pose.position + dir * t; },
                  0.01, 1.5);
        if (best_cost >= 1e9) {
          // Nothing clears: the box shrinks about its centre (once per box, to 90 % at most;
          // the simulator's soft contacts take what is left).
          best = original;
          if (round == 0)
            for (int it = 0; it < 3 && overlap_of(i, false) > 0; ++it) {
              obj.size = obj.size * 0.965;
              best = obj;
            }
        }
        obj = best;
      }
      placed[i] = true;
    }
    if (!moved) break;
  }
  double left = -1;
  for (std::size_t i = 0; i < n; ++i) left = std::max(left, overlap_of(i, true) - gap_m);
  return left;
}

Scene hypothesis(const SceneEstimate& estimate, const HypothesisConfig& config, int index,
                 std::uint64_t seed) {
  Scene s = estimate.scene;
  if (index == 0) return s;
  Rng rng(derive_seed(seed, static_cast<std::uint64_t>(index)));
  std::vector<bool> trimmable;
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    const EstimatedBox& b = estimate.boxes[i];
    SceneObject& o = s.objects[i];
    const Quat q = o.pose.orientation;
    const Vec3 y_axis = q.rotate({0, 1, 0});
    const Vec3 front = o.pose.position - y_axis * (o.size.y / 2);
    if (!b.size_from_set && b.depth_max > b.depth_min) {
      o.size.y = b.depth_min + rng.uniform() * (b.depth_max - b.depth_min);
    }
    const bool fit = config.spread == "fit";
    const double sx = fit ? b.sigma_position_m.x : config.position_sigma_m;
    const double sy = fit ? b.sigma_position_m.y : config.position_sigma_m;
    const double syaw = fit ? b.sigma_rotation_deg.z : config.yaw_sigma_deg;
    const double yaw = rng.normal() * syaw * M_PI / 180;
    o.pose.orientation = (Quat::from_axis_angle({0, 0, 1}, yaw) * q).normalized();
    const Vec3 y_new = o.pose.orientation.rotate({0, 1, 0});
    o.pose.position =
        front + y_new * (o.size.y / 2) + Vec3{rng.normal() * sx, rng.normal() * sy, 0};
    trimmable.push_back(!b.size_from_set);
  }
  separate_boxes(s, trimmable, 0.0005);
  return s;
}

std::vector<EstimateError> estimate_errors(const SceneEstimate& estimate, const Scene& truth,
                                           const std::vector<Segment>& segments,
                                           const cv::Mat& true_instance) {
  std::vector<EstimateError> out;
  for (std::size_t i = 0; i < estimate.boxes.size(); ++i) {
    const EstimatedBox& b = estimate.boxes[i];
    const Segment* seg = nullptr;
    for (const Segment& s : segments)
      if (s.id == b.segment) seg = &s;
    if (!seg) continue;
    std::map<int, int> votes;
    int total = 0;
    for (int v = 0; v < seg->mask.rows; ++v)
      for (int u = 0; u < seg->mask.cols; ++u) {
        if (!seg->mask.at<std::uint8_t>(v, u)) continue;
        ++total;
        const int k = true_instance.at<std::uint8_t>(v, u);
        if (k > 0 && k != kInstanceShelf) ++votes[k - 1];
      }
    int object = -1, most = 0;
    for (const auto& [id, c] : votes)
      if (c > most) most = c, object = id;
    if (object < 0 || 2 * most < total || object >= static_cast<int>(truth.objects.size()))
      continue;
    const SceneObject& t = truth.objects[static_cast<std::size_t>(object)];
    const SceneObject& e = estimate.scene.objects[i];
    EstimateError err;
    err.segment = b.segment;
    err.object = object;
    err.centre_mm = (t.pose.position - e.pose.position).norm() * 1000;
    // The true box's axis nearest to the estimate's y (into the shelf) and z (up).
    auto nearest_axis = [&](const Vec3& dir, Vec3& extent_axis) {
      Vec3 best{};
      double best_dot = -1;
      const std::array<Vec3, 3> unit{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
      const std::array<double, 3> size{{t.size.x, t.size.y, t.size.z}};
      for (int k = 0; k < 3; ++k) {
        const Vec3 a = t.pose.orientation.rotate(unit[k]);
        const double d = std::abs(a.dot(dir));
        if (d > best_dot)
          best_dot = d, best = a.dot(dir) < 0 ? a * -1.0 : a, extent_axis = {size[k], 0, 0};
      }
      return best;
    };
    Vec3 ey, ez;
    const Vec3 e_y = e.pose.orientation.rotate({0, 1, 0});
    const Vec3 e_z = e.pose.orientation.rotate({0, 0, 1});
    const Vec3 t_y = nearest_axis(e_y, ey);
    const Vec3 t_z = nearest_axis(e_z, ez);
    const double yaw_e = std::atan2(e_y.x, e_y.y), yaw_t = std::atan2(t_y.x, t_y.y);
    double dyaw = std::abs(yaw_e - yaw_t);
    if (dyaw > M_PI) dyaw = 2 * M_PI - dyaw;
    err.yaw_deg = dyaw * 180 / M_PI;
    err.tilt_deg = std::acos(std::min(1.0, std::abs(t_z.dot(e_z)))) * 180 / M_PI;
    std::array<double, 3> se{{e.size.x, e.size.y, e.size.z}}, st{{t.size.x, t.size.y, t.size.z}};
    std::sort(se.begin(), se.end());
    std::sort(st.begin(), st.end());
    err.extent_mm =
        (std::abs(se[0] - st[0]) + std::abs(se[1] - st[1]) + std::abs(se[2] - st[2])) / 3 * 1000;
    err.depth_extent_mm = std::abs(e.size.y - ey.x) * 1000;
    out.push_back(err);
  }
  return out;
}

double depth_iou(const cv::Mat& observed_depth, const cv::Mat& observed_objects,
                 const Observation& rendered, double tolerance_mm) {
  long long uni = 0, inter = 0;
  for (int v = 0; v < observed_depth.rows; ++v)
    for (int u = 0; u < observed_depth.cols; ++u) {
      const bool a = observed_objects.at<std::uint8_t>(v, u) != 0;
      const int k = rendered.instance.at<std::uint8_t>(v, u);
      const bool b = k > 0 && k != kInstanceShelf;
      if (!a && !b) continue;
      ++uni;
      if (a && b &&
          std::abs(int(observed_depth.at<std::uint16_t>(v, u)) -
                   int(rendered.depth.at<std::uint16_t>(v, u))) <= tolerance_mm)
        ++inter;
    }
  return uni ? double(inter) / double(uni) : 1.0;
}

cv::Mat estimate_preview(const cv::Mat& depth_mm, const SceneEstimate& estimate,
                         const std::vector<Segment>& segments, const CameraConfig& camera) {
  cv::Mat out = segments_preview(depth_mm, segments);
  const CameraPose pose = camera_pose(camera);
  const Intrinsics& k = camera.intrinsics;
  const int edges[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                            {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  for (std::size_t i = 0; i < estimate.boxes.size(); ++i) {
    const SceneObject& o = estimate.scene.objects[i];
    const int id = estimate.boxes[i].segment;
    const cv::Scalar colour((id * 97 + 40) % 256, (id * 57 + 160) % 256, (id * 31 + 90) % 256);
    std::vector<cv::Point> px;
    bool ok = true;
    for (int c = 0; c < 8; ++c) {
      const Vec3 local{(c & 1 ? 0.5 : -0.5) * o.size.x, (c & 2 ? 0.5 : -0.5) * o.size.y,
                       (c & 4 ? 0.5 : -0.5) * o.size.z};
      const Vec3 p = pose.to_camera(o.pose.position + o.pose.orientation.rotate(local));
      if (p.z <= 0.01) ok = false;
      px.emplace_back(static_cast<int>(std::lround(k.fx * p.x / p.z + k.cx)),
                      static_cast<int>(std::lround(k.fy * p.y / p.z + k.cy)));
    }
    if (!ok) continue;
    for (const auto& e : edges) cv::line(out, px[e[0]], px[e[1]], colour, 1, cv::LINE_AA);
  }
  return out;
}

}  // namespace shelfpick::perception
