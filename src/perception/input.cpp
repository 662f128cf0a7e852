#include "perception/input.hpp"

#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "perception/cloud_header.hpp"

namespace shelfpick::perception {

namespace fs = std::filesystem;

namespace {

std::string lower_extension(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e;
}

void check_size(const cv::Mat& img, const Intrinsics& k, const std::string& what) {
  if (img.cols != k.width || img.rows != k.height)
    throw Error(what + ": image is " + std::to_string(img.cols) + " x " + std::to_string(img.rows) +
                " but the camera intrinsics say " + std::to_string(k.width) + " x " +
                std::to_string(k.height));
}

}  // namespace

DepthRange parse_depth_range(const std::string& text, const std::string& what) {
  DepthRange r;
  char tail = 0;
  if (std::sscanf(text.c_str(), "%lf,%lf%c", &r.near_mm, &r.far_mm, &tail) != 2)
    throw Error(what + ": expected NEAR,FAR in mm (e.g. 400,900), got '" + text + "'");
  if (!(r.near_mm > 0 && r.far_mm > r.near_mm && r.far_mm < 65535))
    throw Error(what + ": need 0 < NEAR < FAR < 65535 mm, got '" + text + "'");
  return r;
}

SegmenterConfig settings_for_8bit(SegmenterConfig c, const DepthRange& r) {
  const double step = (r.far_mm - r.near_mm) / 254;
  if (c.smooth_radius_px < 0) {  // auto: the 8-bit smoothing
    c.smooth_radius_px = 3;
    c.smooth_range_mm = std::max(5.0, 3 * step);
  }
  // Faces within 1.5 steps of one plane are one plane. The 16-bit default (1.5 mm) is no floor:
  // over a 200 mm range (0.79 mm steps, issue 40's real photos) flush boxes whose fronts differ
  // by 1.2-1.5 mm were joined (with it 39 of 56 boxes one segment, with 1.5 steps 41). A value
  // set otherwise stays the least.
  const double default_mm = SegmenterConfig{}.coplanar_mm;
  c.coplanar_mm = std::max(c.coplanar_mm == default_mm ? 0.0 : c.coplanar_mm, 1.5 * step);
  // Seams between flush boxes are a few pixels wide: segment at the size bound only.
  if (c.working_focal_px < 0) c.working_focal_px = 0;
  // Quantised (>= 2 mm steps) and smoothed planes: split faces only above planarity_mm, as
  // measured on the test photo (split_rms_mm's default was measured on 16-bit depth).
  c.split_rms_mm = std::max(c.split_rms_mm, c.planarity_mm);
  return c;
}

cv::Mat depth_from_cloud_file(const fs::path& path, const Intrinsics& k) {
  const std::string what = path.string();
  if (!fs::exists(path)) throw Error(what + ": no such file");
  pcl::PointCloud<pcl::PointXYZ> cloud;
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);  // our message names the file
  const std::string ext = lower_extension(path);
  check_cloud_header(path, ext);  // before PCL, which trusts the header
  int rc = -1;
  try {
    rc = ext == ".pcd" ? pcl::io::loadPCDFile(path.string(), cloud)
                       : pcl::io::loadPLYFile(path.string(), cloud);
  } catch (const std::exception& e) {
    throw Error(what + ": not a readable point cloud (" + e.what() + ")");
  }
  if (rc < 0) throw Error(what + ": not a readable " + ext.substr(1) + " point cloud");
  cv::Mat depth = cv::Mat::zeros(k.height, k.width, CV_16UC1);
  const bool organized = cloud.height > 1 && static_cast<int>(cloud.width) == k.width &&
                         static_cast<int>(cloud.height) == k.height;
  if (cloud.height > 1 && !organized)
    throw Error(what + ": organized cloud is " + std::to_string(cloud.width) + " x " +
                std::to_string(cloud.height) + " but the camera intrinsics say " +
                std::to_string(k.width) + " x " + std::to_string(k.height));
  auto mm = [](float z) { return static_cast<int>(std::lround(z * 1000.0)); };
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const pcl::PointXYZ& p = cloud[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z) || p.z <= 0) continue;
    const int d = mm(p.z);
    if (d <= 0 || d > 65535) continue;
    int u, v;
    if (organized) {
      u = static_cast<int>(i % cloud.width), v = static_cast<int>(i / cloud.width);
    } else {
      u = static_cast<int>(std::lround(k.fx * p.x / p.z + k.cx));
      v = static_cast<int>(std::lround(k.fy * p.y / p.z + k.cy));
      if (u < 0 || v < 0 || u >= k.width || v >= k.height) continue;
    }
    std::uint16_t& px = depth.at<std::uint16_t>(v, u);
    if (px == 0 || d < px) px = static_cast<std::uint16_t>(d);
  }
  if (cv::countNonZero(depth) == 0)
    throw Error(what + ": point cloud has no valid point in front of the camera");
  return depth;
}

namespace {

/// An 8-bit/16-bit/float depth image (decoded; `jpeg`: it came from a JPEG) -> 16-bit mm.
cv::Mat depth_from_any_image(cv::Mat img, bool jpeg, const std::optional<DepthRange>& range,
                             const Intrinsics& k, const std::string& what) {
  cv::Mat depth;
  if (jpeg) {
    // Real datasets ship depth as 8-bit JPEG, often as three equal channels. JPEG's ringing
    // turns the black (no return) around every object and wall into small values: those below
    // 8 are no return (read_8bit_depth; the far end of the range loses 8 / 254 of its span).
    if (img.channels() == 3) {
      std::vector<cv::Mat> c;
      cv::split(img, c);
      cv::Mat d1, d2;
      cv::absdiff(c[0], c[1], d1);
      cv::absdiff(c[1], c[2], d2);
      double hi1 = 0, hi2 = 0;
      cv::minMaxLoc(d1, nullptr, &hi1);
      cv::minMaxLoc(d2, nullptr, &hi2);
      if (std::max(hi1, hi2) > 16)
        throw Error(what + ": a colour JPEG, not a depth image (its channels differ)");
      cv::cvtColor(img, img, cv::COLOR_BGR2GRAY);
    }
  }
  if (img.channels() != 1)
    throw Error(what + ": depth must be a single-channel image (got " +
                std::to_string(img.channels()) + " channels)");
  if (img.depth() == CV_16U) {
    if (range)
      throw Error(what + ": is a 16-bit image (mm); --depth-range is only for 8-bit images");
    depth = img;
  } else if (img.depth() == CV_8U) {
    if (!range)
      throw Error(what + ": is an 8-bit image; give its depth range with --depth-range NEAR,FAR");
    // A sensor clips what is nearer than NEAR to the brightest value (issue 40's real photos: a
    // hand or tool held before the shelf, 77-97 % of its pixels at 250-255, almost none at
    // 240-249): not a depth but "at NEAR or nearer", so no return, as in the sensor model. JPEG
    // spreads the 255 down to 250 (the near end loses 6 / 254 of the span): read_8bit_depth.
    depth = read_8bit_depth(img, *range, jpeg);
  } else if (img.depth() == CV_32F) {
    // 32-bit float images (metres, as some ROS drivers publish); NaN = no data.
    depth = cv::Mat::zeros(img.size(), CV_16UC1);
    for (int v = 0; v < img.rows; ++v)
      for (int u = 0; u < img.cols; ++u) {
        const float z = img.at<float>(v, u);
        if (std::isfinite(z) && z > 0 && z < 65.0f)
          depth.at<std::uint16_t>(v, u) = static_cast<std::uint16_t>(std::lround(z * 1000));
      }
  } else {
    throw Error(what + ": depth must be 16-bit (mm), 8-bit with --depth-range, or float (m)");
  }
  check_size(depth, k, what);
  if (cv::countNonZero(depth) == 0) throw Error(what + ": depth image has no valid pixel (all 0)");
  return depth;
}

/// The image in `bytes` (any format OpenCV reads), or Error naming `what` and `formats`.
cv::Mat decode_image(const std::string& bytes, const std::string& what, const char* formats) {
  cv::Mat img;
  if (!bytes.empty()) {
    const cv::Mat raw(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data()));
    try {
      img = cv::imdecode(raw, cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception&) {
      img.release();
    }
  }
  if (img.empty())
    throw Error(what + (bytes.empty()
                            ? std::string(": empty (no image data)")
                            : std::string(": not an image OpenCV can decode (") + formats + ")"));
  return img;
}

}  // namespace

cv::Mat depth_from_image(const cv::Mat& image, const std::optional<DepthRange>& range,
                         const Intrinsics& k, const std::string& what) {
  return depth_from_any_image(image, false, range, k, what);
}

cv::Mat load_depth(const fs::path& path, const std::optional<DepthRange>& range,
                   const Intrinsics& k) {
  const std::string what = path.string();
  const std::string ext = lower_extension(path);
  if (ext == ".pcd" || ext == ".ply") {
    if (range) throw Error(what + ": --depth-range is for 8-bit images, not point clouds");
    return depth_from_cloud_file(path, k);
  }
  return depth_from_any_image(read_png(path), is_jpeg(path), range, k, what);  // any OpenCV format
}

cv::Mat decode_depth(const std::string& bytes, const std::optional<DepthRange>& range,
                     const Intrinsics& k, const std::string& what) {
  const cv::Mat img = decode_image(bytes, what, "PNG, TIFF, JPEG");
  const bool jpeg = bytes.size() > 2 && static_cast<unsigned char>(bytes[0]) == 0xFF &&
                    static_cast<unsigned char>(bytes[1]) == 0xD8;
  return depth_from_any_image(img, jpeg, range, k, what);
}

CameraConfig load_camera(const fs::path& path, bool* pose_known) {
  return camera_from_json_value(read_json_file(path), path.string(), pose_known);
}

CameraConfig camera_from_json_value(Json j, const std::string& what, bool* pose_known) {
  if (!j.is_object()) throw Error(what + ": camera file must be a JSON object");
  // ROS CameraInfo: K = [fx 0 cx; 0 fy cy; 0 0 1] (row-major); other fields are not used.
  for (const char* key : {"K", "k"}) {
    if (!j.contains(key)) continue;
    const Json& m = j[key];
    if (!m.is_array() || m.size() != 9 ||
        !std::all_of(m.begin(), m.end(), [](const Json& x) { return x.is_number(); }))
      throw Error(what + ": " + key + " must be an array of 9 numbers (row-major 3 x 3)");
    j["fx"] = m[0], j["cx"] = m[2], j["fy"] = m[4], j["cy"] = m[5];
    j.erase(key);
  }
  for (const char* key : {"header", "distortion_model", "D", "d", "R", "r", "P", "p", "binning_x",
                          "binning_y", "roi", "estimate"})  // estimate: calibrate's report
    j.erase(key);
  if (pose_known) *pose_known = j.contains("position_m") || j.contains("look_at_m");
  for (const char* key : {"width", "height", "fx", "fy", "cx", "cy"})
    if (!j.contains(key)) throw Error(what + ": missing intrinsics field '" + key + "'");
  return camera_from_json(j, what);
}

cv::Mat load_instance_mask(const fs::path& path, const cv::Size& size) {
  return instance_from_image(read_png(path), size, path.string());
}

cv::Mat decode_instance_mask(const std::string& bytes, const cv::Size& size,
                             const std::string& what) {
  return instance_from_image(decode_image(bytes, what, "PNG"), size, what);
}

cv::Mat instance_from_image(const cv::Mat& img, const cv::Size& size, const std::string& what) {
  if (img.channels() != 1 || (img.depth() != CV_8U && img.depth() != CV_16U))
    throw Error(what + ": instance mask must be a single-channel 8- or 16-bit image");
  if (img.size() != size)
    throw Error(what + ": mask is " + std::to_string(img.cols) + " x " + std::to_string(img.rows) +
                " but the depth image is " + std::to_string(size.width) + " x " +
                std::to_string(size.height));
  // In an 8-bit map 255 is the shelf (what `render --instance` writes): no object, like 0.
  cv::Mat objects = img;
  if (img.depth() == CV_8U) {
    objects = img.clone();
    objects.setTo(0, img == kInstanceShelf);
  }
  double hi = 0;
  cv::minMaxLoc(objects, nullptr, &hi);
  if (hi < 1) throw Error(what + ": instance mask has no object (all 0 or 255)");
  if (hi > 254)
    throw Error(what + ": object values must be 1..254 (found " +
                std::to_string(static_cast<int>(hi)) + ")");
  cv::Mat out;
  objects.convertTo(out, CV_8UC1);
  return out;
}

cv::Point parse_pixel(const std::string& text, const std::string& what) {
  int u = 0, v = 0;
  char comma = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%d %c %d %c", &u, &comma, &v, &extra) != 3 || comma != ',')
    throw Error(what + ": expected U,V (column,row in pixels), got '" + text + "'");
  return {u, v};
}

}  // namespace shelfpick::perception
