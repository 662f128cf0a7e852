// One depth image seen from another camera: every return of the `from` camera moved into the
// `to` camera's pixels (both poses relative to the shelf). The planner scores candidates from
// the camera the network was trained with (the simulator's default view), whatever camera took
// the photo, and maps the predicted collapse region back into the photo's pixels.
#pragma once

#include <opencv2/core.hpp>

#include "camera/camera.hpp"

namespace shelfpick {

/// True when both cameras have the same intrinsics and pose (within 0.5 mm, 0.05 degrees).
bool same_view(const CameraConfig& a, const CameraConfig& b);

struct ViewWarp {
  bool identity = true;  ///< same view: nothing moved (depth is the input, maps unused)
  Intrinsics from, to;
  cv::Mat depth;   ///< CV_16UC1 at `to`: the nearest moved return, else the background, else 0
  cv::Mat source;  ///< CV_32SC1 at `to`: index (row * cols + col) of the `from` pixel, -1 none
  /// CV_32FC1 at `from`: where each `from` pixel lands in `to` (-1 where it has no return or is
  /// hidden there), for mapping `to` images back (cv::remap).
  cv::Mat map_x, map_y;
  int moved = 0, hole_filled = 0, background = 0;  ///< `to` pixels of each kind
};

/// Moves `depth_mm` (CV_16UC1 at from's intrinsics) into `to`. Nearest return wins per pixel;
/// pixels that no return reaches but whose 8-neighbours mostly did take their nearest
/// neighbour's (two passes, so sub-sampling gaps close); the rest take `background_mm` (the
/// empty shelf seen from `to`, optional) where `from` saw that shelf point, saw no return there
/// (unless `keep_holes` marks that `from` pixel: a hole inside an object) or could not see it
/// (outside its image). Where `from` saw something nearer in front of it, the pixel stays 0.
ViewWarp warp_depth(const cv::Mat& depth_mm, const CameraConfig& from, const CameraConfig& to,
                    const cv::Mat& background_mm = {}, const cv::Mat& keep_holes = {});

/// An 8-bit mask at `from` -> at `to` (each `to` pixel takes its source pixel's value).
cv::Mat warp_mask(const cv::Mat& mask, const ViewWarp& warp);

/// A CV_32FC1 image at `to` (any size: resized first) -> at `from` (bilinear; 0 where the
/// `from` pixel has no return or is hidden in `to`).
cv::Mat unwarp_image(const cv::Mat& image, const ViewWarp& warp);

}  // namespace shelfpick
