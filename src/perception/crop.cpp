// Stage 2: the workspace crop. Points outside the shelf's interior (its floor, walls, back, and
// the room) are not objects.
#include <algorithm>
#include <cmath>
#include <tuple>

#include "perception/stages.hpp"

namespace shelfpick::perception {

Workspace shelf_workspace(const Shelf& shelf, double margin, double front, double back_margin) {
  Workspace w;
  w.min = {-shelf.width / 2 + margin, -front, margin};
  w.max = {shelf.width / 2 - margin, shelf.depth - std::max(margin, back_margin),
           shelf.height - margin};
  return w;
}

namespace stages {

cv::Mat inside_workspace(const cv::Mat& points, const CameraConfig& camera, const Workspace& ws) {
  const CameraPose pose = camera_pose(camera);
  cv::Mat inside = cv::Mat::zeros(points.size(), CV_8UC1);
  for (int v = 0; v < points.rows; ++v)
    for (int u = 0; u < points.cols; ++u) {
      const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
      if (std::isfinite(p[2]) && ws.contains(pose.to_shelf(to_vec(p))))
        inside.at<std::uint8_t>(v, u) = 1;
    }
  return inside;
}

int drop_shelf_remnants(std::vector<Segment>& segments, const cv::Mat& depth_mm,
                        const CameraConfig& camera, const Workspace& ws, double tol_m) {
  if (!(tol_m > 0)) return 0;
  const CameraPose pose = camera_pose(camera);
  const Intrinsics& k = camera.intrinsics;
  // The workspace's faces a shelf panel lies behind, as (inward normal, the face's offset along
  // it, how far inside): the side walls and the top, and the back at half the distance (a box
  // upright against the back shows its front at least its depth before it, and the back's
  // margin is 12 mm). Not the floor: a flat box 15 mm high on it shows a face parallel to it
  // that near.
  const std::tuple<Vec3, double, double> faces[] = {{{1, 0, 0}, ws.min.x, tol_m},
                                                    {{-1, 0, 0}, -ws.max.x, tol_m},
                                                    {{0, 0, -1}, -ws.max.z, tol_m},
                                                    {{0, -1, 0}, -ws.max.y, tol_m / 2}};
  const int before = static_cast<int>(segments.size());
  segments.erase(
      std::remove_if(
          segments.begin(), segments.end(),
          [&](const Segment& seg) {
            const Vec3 normal = pose.direction_to_shelf(seg.front_normal);
            for (const auto& [n, offset, within] : faces) {
              // A panel's face, seen from inside, faces inward; parallel within 20 deg.
              if (normal.dot(n) < std::cos(20 * kDeg)) continue;
              int near = 0, all = 0;
              for (int v = 0; v < depth_mm.rows; v += 2)
                for (int u = 0; u < depth_mm.cols; u += 2) {
                  const int d = depth_mm.at<std::uint16_t>(v, u);
                  if (d == 0 || !seg.mask.at<std::uint8_t>(v, u)) continue;
                  const double z = d / 1000.0;
                  const Vec3 p = pose.to_shelf({(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z});
                  ++all;
                  near += p.dot(n) - offset < within;
                }
              if (all > 0 && near >= 0.8 * all) return true;
            }
            return false;
          }),
      segments.end());
  return before - static_cast<int>(segments.size());
}

}  // namespace stages
}  // namespace shelfpick::perception
