// Stage 5: recovery. Pixels that the earlier stages left without an object go back to one:
// creases and depth steps (no face), the strip the workspace crop cut off a box at the floor or
// back wall, and dropouts (no return) along an object's edges.
#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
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
