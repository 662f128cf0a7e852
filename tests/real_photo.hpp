// Issue 18's real-like photos, shared by the tests that use them (test_real_photos.cpp has
// the sensor model's description).
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "common/json_util.hpp"
#include "perception/segmenter.hpp"

#include "camera/camera.hpp"
#include "perception/input.hpp"
#include "scene/scene.hpp"

namespace shelfpick::test {

struct Photo {
  Scene scene;         ///< the pile (without the hand)
  CameraConfig truth;  ///< the camera's true pose
  cv::Mat depth;       ///< 16-bit mm as `plan` reads the 8-bit/JPEG file
  cv::Mat instance;    ///< the render's instance map (hand included)
  cv::Mat grey;        ///< the sensor's 8-bit image (after JPEG where asked)
  int hand = -1;       ///< instance value of the hand, -1 = none
  perception::DepthRange range;
};

/// A 1280 x 1024 8-bit photo of a settled `style` pile of 6 `set_name` boxes from a random
/// front camera (seeded by `seed`), with the sensor's artefacts; `SHELFPICK_PHOTO_DIR` set:
/// also written there.
Photo real_like_photo(const std::string& set_name, const std::string& style, std::uint64_t seed,
                      bool dark_shelf, bool jpeg, bool hand);

inline const char* const kStyles[] = {"flat", "upright", "leaning", "books"};

/// A photo of issue 40's real development set (tests/data/real) with its hand marks.
struct MarkedPhoto {
  std::string name;       ///< file name in tests/data/real
  Intrinsics intrinsics;  ///< the estimate of its README: fx = fy = 2000 px at 1280 px wide
  perception::DepthRange range{600, 800};
  cv::Mat depth;                   ///< as `plan --depth-range 600,800` reads it
  std::vector<cv::Mat> boxes;      ///< marked boxes (0/255: their polygons' pixels with a return)
  std::vector<cv::Mat> outlines;   ///< the same polygons, every pixel
  std::vector<std::string> notes;  ///< per box ("" where none)
  std::vector<cv::Mat> not_boxes;  ///< the hand or tool
};
/// Every photo of the set, in marks.json's order; only `name`, if given.
std::vector<MarkedPhoto> real_development_set(const std::string& name = "");

/// The segments the planner finds on a marked photo as a user plans it (the pose estimated
/// from the shelf, the 8-bit settings), with `settings` (planner JSON) applied after them.
std::vector<perception::Segment> plan_segments(
    const MarkedPhoto& photo, perception::SegmenterBackend backend,
    const std::shared_ptr<const perception::LearnedSegmenter>& learned, const Json& settings,
    double* ms = nullptr);

}  // namespace shelfpick::test
