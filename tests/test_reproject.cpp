// camera/reproject: a depth image moved into another camera's view. The answers come from
// geometry alone: the same scene rendered directly from the second camera (exact ray casting),
// and a flat wall seen by a camera moved sideways (pixels shift by fx * dx / Z).
#include <gtest/gtest.h>

#include "camera/camera.hpp"
#include "camera/reproject.hpp"
#include "common/rng.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {

Scene pile(std::uint64_t seed) {
  const ObjectSet set =
      load_object_set(std::filesystem::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json");
  PileConfig p;
  p.num_objects = 6;
  return sim::make_pile(set, Shelf{}, Material{}, p, PhysicsSettings{}, sim::PileSettleConfig{},
                        seed)
      .scene;
}

// A pile photographed from a hand-placed camera (640 x 512, 0.4-0.8 m, +-10 degrees) and moved
// into the simulator's default camera matches that camera's own render: depth within 10 mm on
// >= 95 % of the pixels both see, >= 90 % of the objects' pixels reached, each object's pixels
// (IoU >= 0.8) where it is clearly visible in both, and the shelf the photo saw as the shelf.
TEST(Reproject, APhotoMovedIntoTheTrainingViewMatchesThatViewsRender) {
  const CameraConfig to;  // the simulator's default camera
  const Scene empty;
  const cv::Mat background = render(empty, to).depth;
  for (std::uint64_t seed : {41u, 42u, 43u}) {
    const Scene scene = pile(seed);
    Rng rng(seed);
    const CameraConfig from =
        random_front_camera({640, 512, 550, 550, 319.5, 255.5}, FrontPoseRange{}, rng);
    const Observation a = render(scene, from), b = render(scene, to);
    const cv::Mat objects = (a.instance > 0) & (a.instance < kInstanceShelf);
    const ViewWarp w = warp_depth(a.depth, from, to, background, objects);
    ASSERT_FALSE(w.identity);
    int both = 0, close = 0, object_px = 0, reached = 0;
    for (int v = 0; v < b.depth.rows; ++v)
      for (int u = 0; u < b.depth.cols; ++u) {
        const int d = b.depth.at<std::uint16_t>(v, u), e = w.depth.at<std::uint16_t>(v, u);
        const int inst = b.instance.at<std::uint8_t>(v, u);
        if (inst > 0 && inst < kInstanceShelf) {
          ++object_px;
          reached += w.source.at<int>(v, u) >= 0;
        }
        if (!d || !e) continue;
        ++both;
        close += std::abs(d - e) <= 10;
      }
    EXPECT_GE(close, 0.95 * both) << seed;
    EXPECT_GE(reached, 0.9 * object_px) << seed;
    const cv::Mat moved = warp_mask(a.instance, w);
    for (int id = 0; id < static_cast<int>(scene.objects.size()); ++id) {
      const cv::Mat in_a = a.instance == instance_value(id),
                    in_b = b.instance == instance_value(id);
      if (cv::countNonZero(in_a) < 2000 || cv::countNonZero(in_b) < 1000) continue;
      EXPECT_GE(test::iou(moved == instance_value(id), in_b), 0.8) << seed << " object " << id;
    }
  }
}

// The same camera is no move at all: the depth is passed through.
TEST(Reproject, TheSameCameraIsTheIdentity) {
  const CameraConfig c;
  const Observation o = render(pile(7), c);
  const ViewWarp w = warp_depth(o.depth, c, c);
  EXPECT_TRUE(w.identity);
  EXPECT_EQ(cv::countNonZero(w.depth != o.depth), 0);
  EXPECT_EQ(cv::countNonZero(warp_mask(o.instance, w) != o.instance), 0);
}

// A wall 0.8 m away, fronto-parallel; the second camera stands 2 cm to the right: every return
// lands fx * 0.02 / 0.8 = 10 px to the left, at the same depth, and maps back there.
TEST(Reproject, AWallSeenFromACameraMovedSidewaysShiftsByFocalTimesBaselineOverDepth) {
  CameraConfig from;
  from.intrinsics = {320, 240, 400, 400, 159.5, 119.5};
  from.position = {0, -0.5, 0.2};
  from.look_at = {0, 0.5, 0.2};
  CameraConfig to = from;
  to.position.x += 0.02, to.look_at.x += 0.02;
  const cv::Mat wall(240, 320, CV_16UC1, cv::Scalar(800));
  const ViewWarp w = warp_depth(wall, from, to);
  for (int v : {20, 120, 220})
    for (int u : {40, 160, 300}) {
      EXPECT_NEAR(w.map_x.at<float>(v, u), u - 10.0, 1e-3) << u << "," << v;
      EXPECT_NEAR(w.map_y.at<float>(v, u), v, 1e-3);
      EXPECT_EQ(w.depth.at<std::uint16_t>(v, u - 10), 800);
    }
  // The 10 columns on the right that the first camera never saw have no depth (no background).
  EXPECT_EQ(cv::countNonZero(w.depth.colRange(311, 320)), 0);
  // Back: column u of `to` is column u + 10 of `from`.
  cv::Mat ramp(240, 320, CV_32FC1);
  for (int v = 0; v < 240; ++v)
    for (int u = 0; u < 320; ++u) ramp.at<float>(v, u) = static_cast<float>(u);
  const cv::Mat back = unwarp_image(ramp, w);
  EXPECT_NEAR(back.at<float>(100, 150), 140.0, 1e-3);
  EXPECT_FLOAT_EQ(back.at<float>(100, 5), 0.0f);  // landed outside `to`: nothing to map back
}

}  // namespace
}  // namespace shelfpick
