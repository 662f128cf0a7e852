// The shelf frame from a depth image and intrinsics alone (a camera whose pose nobody measured).
//
// Two estimates, the first that the image supports:
//   planes       the shelf's own surfaces, where they return: the floor, the side walls and the
//                back, found as RANSAC planes (PCL) among the points whose normals point the way
//                each surface must face, each checked by what lies beyond it (nothing but the
//                shelf's own edges may lie below the floor, left of the left wall, ...). The
//                floor fixes up and height; the walls (or the back) fix yaw and the lateral
//                offset; the back (or the walls' and floor's front edges) fixes the depth.
//   depth-range  no shelf surface returns (dark or out of the sensor's range): the objects'
//                horizontal top faces (or, without any, the image's down direction) give up,
//                their front faces the direction into the shelf; the lowest return is taken as
//                the floor, the farthest as touching the back wall, the returns' middle as the
//                shelf's middle. Good enough to crop (everything in range is an object), not
//                to place tools to the millimetre: the plan says which estimate it used.
// Every axis of the origin says which surface decided it (ShelfFrame::origin_from).
#pragma once

#include <array>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "camera/camera.hpp"
#include "common/json_util.hpp"
#include "perception/segmenter.hpp"
#include "scene/shelf.hpp"

namespace shelfpick::perception {

/// One plane of the shelf the estimate found and used.
struct ShelfPlaneFit {
  std::string name;   ///< floor, left, right, back
  int points = 0;     ///< inliers (at the estimator's working size)
  double rms_mm = 0;  ///< RMS distance of the inliers from the plane
};

struct ShelfFrame {
  CameraConfig camera;  ///< the intrinsics given, the pose estimated (or given)
  std::string source;   ///< "given", "planes" or "depth-range"
  std::vector<ShelfPlaneFit> planes;
  /// What fixed the origin along shelf x, y and z: "walls", "left wall", "right wall", "back",
  /// "front edges", "floor", "returns" (the depth-range assumptions), or "given".
  std::array<std::string, 3> origin_from;
  /// The estimated frame's roll about the optical axis, degrees: a pose given as position and
  /// look-at keeps the camera's x axis level, so this much is left out (0 for a given pose).
  double roll_deg = 0;
  /// Angle between the up direction found and the image's down direction, degrees.
  double tilt_deg = 0;
};

/// Estimates the camera's pose relative to the shelf (of `shelf`'s interior size) from a depth
/// image (16-bit mm, of the intrinsics' size). Throws Error(`what`: ...) when it cannot: too few
/// returns, or no surface to take a direction from.
ShelfFrame estimate_shelf_frame(const cv::Mat& depth_mm, const Intrinsics& intrinsics,
                                const Shelf& shelf, const std::string& what);

/// A given pose, as a ShelfFrame (source "given").
ShelfFrame given_frame(const CameraConfig& camera);

/// The workspace to segment with in `frame`: `ws` itself, except after a depth-range estimate:
/// the shelf returns nothing there for the crop to remove, and that estimate is up to 0.4 m and
/// 23 degrees off (measured on the real-like photos), so a crop at the walls would cut objects.
/// It is widened by 5 cm at the sides, 10 cm at the back and top and 2 cm below the floor; its
/// front stays (what stands before the opening, a hand, is no candidate).
Workspace workspace_for(const Workspace& ws, const ShelfFrame& frame);

/// The estimate's report (plan JSON's "pose", calibrate's "estimate").
Json frame_json(const ShelfFrame& frame);

}  // namespace shelfpick::perception
