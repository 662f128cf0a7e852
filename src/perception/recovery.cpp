// Stage 5: recovery. Pixels that the earlier stages left without an object go back to one:
// creases and depth steps (no face), the strip the workspace crop cut off a box at the floor or
// back wall, and dropouts (no return) along an object's edges.
#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
#include <map>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

/// Unlabelled in-workspace pixels (steps, creases, small clusters) join the neighbouring label
/// whose point is nearest in 3-D, if within `adjacency` m, up to `passes` pixels deep.
void fill_unlabelled(cv::Mat& label, const cv::Mat& points, const cv::Mat& inside, double adjacency,
                     int passes) {
  const int h = label.rows, w = label.cols;
  auto dist = [&](int v0, int u0, int v1, int u1) {
    const cv::Vec3f d = points.at<cv::Vec3f>(v0, u0) - points.at<cv::Vec3f>(v1, u1);
    return std::sqrt(double(d.dot(d)));
  };
  for (int pass = 0; pass < passes; ++pass) {
    cv::Mat next = label.clone();
    bool changed = false;
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        if (label.at<int>(v, u) >= 0 || !inside.at<std::uint8_t>(v, u)) continue;
        int best = -1;
        double best_d = adjacency;
        const int nb[4][2] = {{0, 1}, {0, -1}, {1, 0}, {-1, 0}};
        for (const auto& o : nb) {
          const int vv = v + o[0], uu = u + o[1];
          if (vv < 0 || uu < 0 || vv >= h || uu >= w || label.at<int>(vv, uu) < 0) continue;
          const double d = dist(v, u, vv, uu);
          if (d <= best_d) best = label.at<int>(vv, uu), best_d = d;
        }
        if (best >= 0) next.at<int>(v, u) = best, changed = true;
      }
    label = next;
    if (!changed) break;
  }
}

/// Pixels without a return (a sensor's dropouts, which line every depth edge) up to `max_px`
/// from an object's return, and nearer to it than to any other return (the shelf, the room, an
/// unassigned pixel), take the object of the nearest object return: a band of dropouts between
/// two objects is shared out from both sides, and a band between an object and the shelf only
/// on the object's side.
void fill_no_return(cv::Mat& object, const cv::Mat& points, double max_px) {
  cv::Mat no_return(object.size(), CV_8UC1), not_object(object.size(), CV_8UC1),
      not_other(object.size(), CV_8UC1);
  for (int v = 0; v < object.rows; ++v)
    for (int u = 0; u < object.cols; ++u) {
      const bool ret = std::isfinite(points.at<cv::Vec3f>(v, u)[2]);
      const bool obj = ret && object.at<int>(v, u) >= 0;
      no_return.at<std::uint8_t>(v, u) = ret ? 0 : 255;
      not_object.at<std::uint8_t>(v, u) = obj ? 0 : 255;
      not_other.at<std::uint8_t>(v, u) = ret && !obj ? 0 : 255;
    }
  cv::Mat to_object, nearest, to_other;
  cv::distanceTransform(not_object, to_object, nearest, cv::DIST_L2, cv::DIST_MASK_5,
                        cv::DIST_LABEL_PIXEL);
  cv::distanceTransform(not_other, to_other, cv::DIST_L2, cv::DIST_MASK_5);
  std::vector<int> object_of(object.total() + 1, -1);  // label of an object return -> object
  for (int v = 0; v < object.rows; ++v)
    for (int u = 0; u < object.cols; ++u)
      if (!not_object.at<std::uint8_t>(v, u))
        object_of[nearest.at<int>(v, u)] = object.at<int>(v, u);
  for (int v = 0; v < object.rows; ++v)
    for (int u = 0; u < object.cols; ++u) {
      const float d = to_object.at<float>(v, u);
      if (no_return.at<std::uint8_t>(v, u) && d <= max_px && d < to_other.at<float>(v, u))
        object.at<int>(v, u) = object_of[nearest.at<int>(v, u)];
    }
}

/// Pixels just outside the workspace (`band`) that continue a face's plane outward join that
/// face and its object: grown from face pixels, 4-connected, a pixel per pass, each step
/// within `adjacency` in 3-D, ending within `plane_tol` of the face's plane, and pointing out
/// across the workspace side the pixel is beyond (mostly down for the floor, back for the back
/// wall), so a line of floor or wall that happens to lie on a face's plane is not taken.
void recover_band(cv::Mat& label, cv::Mat& object, std::vector<Face>& faces,
                  const std::vector<int>& host, const cv::Mat& points, const cv::Mat& band,
                  const CameraPose& pose, const Workspace& ws, double plane_tol, double adjacency,
                  int passes) {
  const int h = label.rows, w = label.cols;
  auto outward = [&](const Vec3& p) {  // shelf frame, unit (zero inside the workspace)
    Vec3 o{p.x < ws.min.x   ? -1.0
           : p.x > ws.max.x ? 1.0
                            : 0.0,
           p.y < ws.min.y   ? -1.0
           : p.y > ws.max.y ? 1.0
                            : 0.0,
           p.z < ws.min.z   ? -1.0
           : p.z > ws.max.z ? 1.0
                            : 0.0};
    const double n = o.norm();
    return n > 0 ? o * (1.0 / n) : o;
  };
  for (int pass = 0; pass < passes; ++pass) {
    std::vector<std::array<int, 4>> added;  // v, u, face, object
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        if (!band.at<std::uint8_t>(v, u) || object.at<int>(v, u) >= 0) continue;
        const Vec3 p = to_vec(points.at<cv::Vec3f>(v, u));
        const Vec3 ps = pose.to_shelf(p);
        const Vec3 out = outward(ps);
        const int nb[4][2] = {{0, 1}, {0, -1}, {1, 0}, {-1, 0}};
        double best = plane_tol;
        std::array<int, 4> pick{-1, -1, -1, -1};
        for (const auto& o : nb) {
          const int vv = v + o[0], uu = u + o[1];
          if (vv < 0 || uu < 0 || vv >= h || uu >= w) continue;
          const int l = label.at<int>(vv, uu), obj = object.at<int>(vv, uu);
          if (l < 0 || obj < 0) continue;
          const Vec3 q = to_vec(points.at<cv::Vec3f>(vv, uu));
          const double step = (p - q).norm();
          if (step > adjacency || (ps - pose.to_shelf(q)).dot(out) < 0.7 * step) continue;
          const Face& f = faces[host[l]];
          const double d = std::abs((p - f.centroid).dot(f.normal));
          if (d <= best) best = d, pick = {v, u, l, obj};
        }
        if (pick[0] >= 0) added.push_back(pick);
      }
    if (added.empty()) break;
    for (const auto& [v, u, l, obj] : added) {
      label.at<int>(v, u) = l, object.at<int>(v, u) = obj;
      cv::Mat& mask = faces[host[l]].mask;
      if (!mask.empty()) mask.at<std::uint8_t>(v, u) = 255;
    }
  }
}

int fill_planar_holes(cv::Mat& depth, const Intrinsics& k, double tol_mm, int max_pixels) {
  const cv::Mat none = depth == 0;
  cv::Mat cc;
  const int n = cv::connectedComponents(none, cc, 4, CV_32S);
  std::vector<int> size(n, 0);
  std::vector<bool> at_border(n, false);
  for (int v = 0; v < cc.rows; ++v)
    for (int u = 0; u < cc.cols; ++u) {
      if (!none.at<std::uint8_t>(v, u)) continue;
      const int c = cc.at<int>(v, u);
      ++size[c];
      if (v == 0 || u == 0 || v == cc.rows - 1 || u == cc.cols - 1) at_border[c] = true;
    }
  // Each hole's rim: the returns 1.5-3.5 px from it (the pixels right at its edge carry the
  // sensor's and the compression's edge errors), as points (m).
  cv::Mat dist, nearest;
  cv::distanceTransform(~none, dist, nearest, cv::DIST_L2, cv::DIST_MASK_5, cv::DIST_LABEL_PIXEL);
  std::vector<int> component_of_pixel_label(static_cast<std::size_t>(cc.total()) + 1, 0);
  for (int v = 0; v < cc.rows; ++v)
    for (int u = 0; u < cc.cols; ++u)
      if (none.at<std::uint8_t>(v, u))
        component_of_pixel_label[nearest.at<int>(v, u)] = cc.at<int>(v, u);
  std::vector<std::vector<Eigen::Vector3d>> rim(n);
  for (int v = 0; v < cc.rows; ++v)
    for (int u = 0; u < cc.cols; ++u) {
      const float d = dist.at<float>(v, u);
      if (none.at<std::uint8_t>(v, u) || d <= 1.5f || d > 3.5f) continue;
      const int c = component_of_pixel_label[nearest.at<int>(v, u)];
      if (c <= 0 || at_border[c] || size[c] > max_pixels) continue;
      const double z = depth.at<float>(v, u) / 1000.0;
      rim[c].emplace_back((u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z);
    }
  int filled = 0;
  const double tol = tol_mm / 1000.0;
  for (int c = 1; c < n; ++c) {
    if (at_border[c] || size[c] > max_pixels || rim[c].size() < 12) continue;
    // The rim's least-squares plane; a hole inside one face has (nearly) its whole rim on it:
    // 90 % of the rim within tol.
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : rim[c]) mean += p;
    mean /= static_cast<double>(rim[c].size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : rim[c]) cov += (p - mean) * (p - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    const Eigen::Vector3d nrm = eig.eigenvectors().col(0);
    std::vector<double> off;
    for (const auto& p : rim[c]) off.push_back(std::abs((p - mean).dot(nrm)));
    auto q90 = off.begin() + static_cast<long>(off.size() * 9 / 10);
    std::nth_element(off.begin(), q90, off.end());
    if (*q90 > tol) continue;  // a gap between surfaces (a shadow, an edge), not a hole in one
    for (int v = 0; v < cc.rows; ++v)
      for (int u = 0; u < cc.cols; ++u) {
        if (cc.at<int>(v, u) != c || !none.at<std::uint8_t>(v, u)) continue;
        const Eigen::Vector3d ray((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        const double along = nrm.dot(ray);
        if (std::abs(along) < 1e-6) continue;
        const double z = nrm.dot(mean) / along;
        if (z > 0) depth.at<float>(v, u) = static_cast<float>(z * 1000.0), ++filled;
      }
  }
  return filled;
}

}  // namespace shelfpick::perception::stages

namespace shelfpick::perception::stages {

int fill_shadows_and_holes(std::vector<Segment>& segments, const cv::Mat& depth_mm,
                           ProjectorSide projector, int max_shadow_px, int max_hole_px,
                           double jump_mm) {
  CV_Assert(depth_mm.type() == CV_16UC1);
  const int h = depth_mm.rows, w = depth_mm.cols;
  cv::Mat label(depth_mm.size(), CV_32SC1, cv::Scalar(-1));
  for (std::size_t i = 0; i < segments.size(); ++i)
    label.setTo(static_cast<int>(i), segments[i].mask);
  int filled = 0;
  const auto z = [&](int v, int u) { return depth_mm.at<std::uint16_t>(v, u); };
  // Shadows: a run without a return between a nearer and a farther surface, along a row or a
  // column, is what the camera sees of the farther one where the projector cannot light it.
  if (max_shadow_px > 0 && projector != ProjectorSide::kNone) {
    // Along the baseline, a shadow lies on the side of a nearer surface's edge away from the
    // projector: with the projector right of the camera, left of the edge (the far end of the
    // run is its first pixel); above, below the edge.
    const bool along_rows = projector == ProjectorSide::kLeft || projector == ProjectorSide::kRight;
    const bool far_first = projector == ProjectorSide::kRight || projector == ProjectorSide::kBelow;
    const int lines = along_rows ? h : w, length = along_rows ? w : h;
    const auto at = [&](int line, int i) {
      return along_rows ? cv::Point(i, line) : cv::Point(line, i);
    };
    for (int line = 0; line < lines; ++line) {
      int last = -1;  // last position with a return
      for (int i = 0; i < length; ++i) {
        if (z(at(line, i).y, at(line, i).x) == 0) continue;
        const int n = i - last - 1;
        // Runs of 1-2 px are a depth edge's dropouts (fill_no_return shares them out).
        if (last >= 0 && n >= 3 && n <= max_shadow_px) {
          const cv::Point far = at(line, far_first ? last : i),
                          near = at(line, far_first ? i : last);
          const double zf = z(far.y, far.x), zn = z(near.y, near.x);
          // A step, not one slanted surface with a gap: the far surface continued across the
          // run (from its last two returns) passes the near end by more than jump_mm.
          bool step = zf - zn > jump_mm;
          const int f1 = far_first ? last - 1 : i + 1;
          if (step && f1 >= 0 && f1 < length) {
            const cv::Point q = at(line, f1);
            const double zq = z(q.y, q.x);
            if (zq > 0) step = std::abs(zn - (zf + (zf - zq) * (n + 1))) > jump_mm;
          }
          const int l = label.at<int>(far);
          if (step && l >= 0)
            for (int j = last + 1; j < i; ++j) {
              int& t = label.at<int>(at(line, j));
              if (t < 0) t = l, ++filled;
            }
        }
        last = i;
      }
    }
  }
  // Holes: a component without a return, not at the image's border, whose rim is (90 % of it)
  // one object's, is a dark patch on that object (a printed label).
  if (max_hole_px > 0) {
    const cv::Mat open = (depth_mm == 0) & (label < 0);
    cv::Mat comp, stats, centroids;
    const int n = cv::connectedComponentsWithStats(open, comp, stats, centroids, 4, CV_32S);
    std::vector<std::map<int, int>> rim(static_cast<std::size_t>(n));
    std::vector<bool> border(static_cast<std::size_t>(n), false);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        const int c = comp.at<int>(v, u);
        if (c == 0) continue;
        if (u == 0 || v == 0 || u == w - 1 || v == h - 1) border[c] = true;
        const int du[] = {1, -1, 0, 0}, dv[] = {0, 0, 1, -1};
        for (int k = 0; k < 4; ++k) {
          const int uu = u + du[k], vv = v + dv[k];
          if (uu < 0 || vv < 0 || uu >= w || vv >= h || comp.at<int>(vv, uu) == c) continue;
          ++rim[c][label.at<int>(vv, uu)];
        }
      }
    std::vector<int> owner(static_cast<std::size_t>(n), -1);
    for (int c = 1; c < n; ++c) {
      if (border[c] || stats.at<int>(c, cv::CC_STAT_AREA) > max_hole_px) continue;
      int total = 0, best = -1, best_count = 0;
      for (const auto& [l, count] : rim[c]) {
        total += count;
        if (l >= 0 && count > best_count) best = l, best_count = count;
      }
      if (best >= 0 && best_count >= 0.9 * total) owner[c] = best;
    }
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        const int c = comp.at<int>(v, u);
        if (c > 0 && owner[c] >= 0) label.at<int>(v, u) = owner[c], ++filled;
      }
  }
  for (std::size_t i = 0; i < segments.size(); ++i) {
    segments[i].mask = label == static_cast<int>(i);
    segments[i].area = cv::countNonZero(segments[i].mask);
  }
  return filled;
}

}  // namespace shelfpick::perception::stages
