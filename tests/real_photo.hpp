// Issue 18's real-like photos, shared by the tests that use them (test_real_photos.cpp has
// the sensor model's description).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>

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

}  // namespace shelfpick::test
