// What the planner reads from disk: depth images (16-bit mm, or 8-bit with a depth range),
// point clouds (PCD, PLY), camera intrinsics (ROS CameraInfo fields) and instance masks.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "perception/segmenter.hpp"

namespace shelfpick::perception {

// DepthRange, depth_from_8bit and depth_to_8bit are the sensor model's (camera/noise.hpp).
using shelfpick::depth_from_8bit;
using shelfpick::depth_to_8bit;
using shelfpick::DepthRange;

/// "NEAR,FAR" in mm, 0 < NEAR < FAR; throws Error naming `what`.
DepthRange parse_depth_range(const std::string& text, const std::string& what);

/// Segmentation settings for 8-bit depth, which comes in steps of (FAR - NEAR) / 254 mm:
/// with `smooth_radius_px` auto (-1), an edge-preserving mean of radius 3 px within 3 steps
/// (at least 5 mm); coplanar_mm 1.5 steps (or the value set, if larger and not the 16-bit
/// default); split_rms_mm raised to planarity_mm; working_focal_px auto (-1) off: segmented at
/// the max_width_px x max_height_px bound, where the seams between flush boxes survive.
SegmenterConfig settings_for_8bit(SegmenterConfig config, const DepthRange& range);

/// A point cloud in the camera's optical frame (m) -> 16-bit depth image of the intrinsics'
/// size: organized clouds of that size map point (row, col) to pixel (row, col); others are
/// projected, keeping the nearest point per pixel. Throws Error if no point is valid.
cv::Mat depth_from_cloud_file(const std::filesystem::path& path, const Intrinsics& k);

/// Loads a depth image: 16-bit PNG/TIFF in mm, or 8-bit with `range` (required for 8-bit,
/// refused for 16-bit); .pcd and .ply files go through depth_from_cloud_file. Checks the size
/// against the intrinsics and that some depth is valid (not all 0).
cv::Mat load_depth(const std::filesystem::path& path, const std::optional<DepthRange>& range,
                   const Intrinsics& k);

/// The same from the bytes of an image file (PNG, TIFF, JPEG: JPEG is told by its first bytes),
/// named `what` in errors: what `serve` receives.
cv::Mat decode_depth(const std::string& bytes, const std::optional<DepthRange>& range,
                     const Intrinsics& k, const std::string& what);

/// The same checks for an image already in memory (16-bit mm, 8-bit with `range`, or 32-bit
/// float metres; NaN = no data): what the Python bindings receive.
cv::Mat depth_from_image(const cv::Mat& image, const std::optional<DepthRange>& range,
                         const Intrinsics& k, const std::string& what);

/// "U,V" (column, row in pixels); throws Error naming `what`.
cv::Point parse_pixel(const std::string& text, const std::string& what);

/// Camera JSON: the fields width, height, fx, fy, cx, cy (or a ROS CameraInfo with K/k; its
/// header, distortion and projection fields are accepted and ignored: images are taken as
/// rectified), and optionally position_m / look_at_m (the pose relative to the shelf).
/// `pose_known` is set when the file gives the pose.
CameraConfig load_camera(const std::filesystem::path& path, bool* pose_known);
/// The same from a parsed JSON value, named `what` in errors.
CameraConfig camera_from_json_value(Json j, const std::string& what, bool* pose_known);

/// Instance mask (8- or 16-bit PNG, 0 = none, k = object k, values up to 254) -> CV_8UC1 of
/// `size`; throws Error for a wrong size or no object.
cv::Mat load_instance_mask(const std::filesystem::path& path, const cv::Size& size);
/// The same from the bytes of a PNG file, named `what` in errors.
cv::Mat decode_instance_mask(const std::string& bytes, const cv::Size& size,
                             const std::string& what);
/// The same for a single-channel 8- or 16-bit image in memory.
cv::Mat instance_from_image(const cv::Mat& image, const cv::Size& size, const std::string& what);

}  // namespace shelfpick::perception
