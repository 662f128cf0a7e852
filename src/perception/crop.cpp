// Stage 2: the workspace crop. Points outside the shelf's interior (its floor, walls, back, and
// the room) are not objects.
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

}  // namespace stages
}  // namespace shelfpick::perception
