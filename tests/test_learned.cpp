// The learned segmentation backend with the shipped model (models/segmenter): known answers on
// rendered scenes, through the same pipeline as the rules (segment_depth).
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "perception/learned.hpp"
#include "perception/segmenter.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {

using test::iou;

perception::SegmenterConfig learned_config() {
  perception::SegmenterConfig cfg;
  cfg.backend = perception::SegmenterBackend::kLearned;
  cfg.learned =
      std::make_shared<const perception::LearnedSegmenter>(perception::default_segmenter_path());
  return cfg;
}

Scene box_scene(const std::vector<std::pair<Vec3, Vec3>>& boxes) {
  Scene s;
  for (const auto& [size, centre] : boxes) s.objects.push_back({"b", size, {centre, Quat{}}});
  return s;
}

/// The sensor's image: the render with the default depth noise (the network was trained on
/// noisy images only; docs/segmenter.md says what it does on noise-free ones).
cv::Mat sensor_depth(const Observation& obs) {
  Rng rng(3);
  return apply_noise(obs.depth, parse_noise("default", "noise"), rng);
}

/// The segment of `segs` best matching object `id` of `instance`, and its IoU.
std::pair<int, double> best_match(const std::vector<perception::Segment>& segs,
                                  const cv::Mat& instance, int id) {
  const cv::Mat truth = instance == instance_value(id);
  std::pair<int, double> best{-1, 0.0};
  for (std::size_t i = 0; i < segs.size(); ++i)
    if (iou(truth, segs[i].mask) > best.second)
      best = {static_cast<int>(i), iou(truth, segs[i].mask)};
  return best;
}

// Two boxes of one size side by side, touching, their fronts on one plane and their tops at
// one height: no depth step, no normal change, nothing in the geometry of the visible surfaces
// separates them but the seam. Mechanics needs two objects (either can be pulled alone), so
// two segments, each its own box (IoU >= 0.75).
TEST(LearnedSegmenter, TwoFlushBoxesOfTheSameSizeAreTwoSegments) {
  const Scene scene =
      box_scene({{{0.1, 0.1, 0.06}, {-0.05, 0.2, 0.03}}, {{0.1, 0.1, 0.06}, {0.05, 0.2, 0.03}}});
  const CameraConfig camera;
  const Observation obs = render(scene, camera);
  const auto segs =
      perception::segment_depth(sensor_depth(obs), camera, learned_config(), "flush pair");
  ASSERT_EQ(segs.size(), 2u);
  const auto [a, iou_a] = best_match(segs, obs.instance, 0);
  const auto [b, iou_b] = best_match(segs, obs.instance, 1);
  EXPECT_NE(a, b);
  EXPECT_GE(iou_a, 0.75);
  EXPECT_GE(iou_b, 0.75);
}

// A box turned by 35 degrees shows its front and one side face, meeting at a convex 90-degree
// edge: one object, so one segment covering both faces (IoU >= 0.75 with all of the box seen).
TEST(LearnedSegmenter, ABoxsSideFaceJoinsItsFront) {
  Scene scene;
  SceneObject box{
      "b", {0.12, 0.08, 0.1}, {{0.0, 0.18, 0.05}, Quat::from_axis_angle({0, 0, 1}, 0.61)}};
  scene.objects.push_back(box);
  const CameraConfig camera;
  const Observation obs = render(scene, camera);
  const auto segs =
      perception::segment_depth(sensor_depth(obs), camera, learned_config(), "turned box");
  ASSERT_EQ(segs.size(), 1u);
  EXPECT_GE(best_match(segs, obs.instance, 0).second, 0.75);
}

// A dark printed label on a box's front returns nothing: a hole inside the box, not the end of
// it. The box is one segment whose mask covers the label (IoU >= 0.75 with the whole box, the
// label's pixels included), and no segment is made of the label's rim.
TEST(LearnedSegmenter, ADarkLabelStaysInsideItsBox) {
  const Scene scene = box_scene({{{0.16, 0.1, 0.12}, {0.0, 0.2, 0.06}}});
  const CameraConfig camera;
  const Observation obs = render(scene, camera);
  cv::Mat depth = sensor_depth(obs);
  // A patch in the middle of the front face's width, below the top face (checked below).
  const cv::Rect bb = cv::boundingRect(obs.instance == instance_value(0));
  const cv::Rect label(bb.x + bb.width * 3 / 8, bb.y + bb.height * 5 / 8, bb.width / 4,
                       bb.height / 6);
  ASSERT_EQ(cv::countNonZero(obs.instance(label) != instance_value(0)), 0);
  depth(label).setTo(0);
  const auto segs = perception::segment_depth(depth, camera, learned_config(), "labelled box");
  ASSERT_EQ(segs.size(), 1u);
  EXPECT_GE(best_match(segs, obs.instance, 0).second, 0.75);
  EXPECT_GE(cv::countNonZero(segs[0].mask(label)), 0.9 * label.area());
}

TEST(LearnedSegmenter, AMissingOrWrongModelFileIsAClearError) {
  EXPECT_THROW(perception::LearnedSegmenter("/nonexistent/x.segmenter"), Error);
  const auto dir = test::work_dir("learned_bad");
  write_file_atomic(dir / "bad.segmenter", "not a model");
  try {
    perception::LearnedSegmenter s(dir / "bad.segmenter");
    FAIL() << "a text file loaded as a model";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.segmenter"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace shelfpick
