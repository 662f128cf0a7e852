// The real-sensor model: artefacts whose answer the image itself shows (a band leaves speckles,
// a seam between two flush boxes loses its returns), and the real-sensor trials: an 8-bit JPEG
// observation with labels from a pose drawn per trial, which the planner estimates.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "camera/noise.hpp"
#include "camera/sensor.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "perception/learned.hpp"
#include "perception/stages.hpp"
#include "scene/object_set.hpp"
#include "test_util.hpp"
#include "trial/trial.hpp"

namespace shelfpick {
namespace {

/// Two 40 x 40 px boxes flush side by side at 600 mm (ids 1 and 2) on an empty background.
std::pair<cv::Mat, cv::Mat> flush_pair() {
  cv::Mat depth(100, 120, CV_16UC1, cv::Scalar(0)), instance(100, 120, CV_8UC1, cv::Scalar(0));
  depth(cv::Rect(20, 30, 80, 40)).setTo(600);
  instance(cv::Rect(20, 30, 40, 40)).setTo(1);
  instance(cv::Rect(60, 30, 40, 40)).setTo(2);
  return {depth, instance};
}

TEST(SensorModel, ASeamBetweenTwoFlushBoxesLosesItsReturnsAndNothingElseDoes) {
  // The depth has no step between the two boxes: only the instance map knows where one ends.
  const auto [depth, instance] = flush_pair();
  SensorArtefacts a;
  a.seam_px = 2;  // 2 px on each side of the boundary between columns 59 and 60
  Rng rng(1);
  const cv::Mat out = apply_artefacts(depth, instance, 500, a, rng);
  for (int v = 30; v < 70; ++v)
    for (int u = 20; u < 100; ++u) {
      const bool seam = u >= 58 && u <= 61;
      EXPECT_EQ(out.at<std::uint16_t>(v, u) == 0, seam) << u << "," << v;
    }
}

TEST(SensorModel, ABandCrossesTheWholeFaceAndKeepsOnlySpeckles) {
  cv::Mat depth(100, 100, CV_16UC1, cv::Scalar(0)), instance(100, 100, CV_8UC1, cv::Scalar(0));
  depth(cv::Rect(10, 10, 80, 80)).setTo(700);
  instance(cv::Rect(10, 10, 80, 80)).setTo(1);
  SensorArtefacts a;
  a.bands = 1;
  Rng rng(7);
  const cv::Mat out = apply_artefacts(depth, instance, 500, a, rng);
  // The band spans the face from edge to edge (2 px inside the object, as print does) in one
  // direction: some row or column of the face is (almost) all without a return.
  const cv::Mat none = (out == 0) & (instance == 1);
  int full_rows = 0, full_cols = 0;
  for (int i = 12; i < 88; ++i) {
    full_rows += cv::countNonZero(none(cv::Rect(12, i, 76, 1))) >= 0.8 * 76;
    full_cols += cv::countNonZero(none(cv::Rect(i, 12, 1, 76))) >= 0.8 * 76;
  }
  EXPECT_GE(std::max(full_rows, full_cols), 0.25 * 76 - 1);
  EXPECT_LE(std::max(full_rows, full_cols), 0.55 * 76 + 1);
  EXPECT_EQ(std::min(full_rows, full_cols), 0);
  // Speckles: some returns remain inside the band, at the face's depth.
  const int band_px = cv::countNonZero(none);
  EXPECT_GT(band_px, 0);
  const int kept = cv::countNonZero((out == 700) & (instance == 1));
  EXPECT_GT(kept, 80 * 80 - band_px - 1);
}

TEST(SensorModel, The8BitNearClipIsReadAsNoReturn) {
  // 590 mm is nearer than a 600-800 mm range: the sensor clips it to 255, the reader drops it.
  cv::Mat depth(4, 4, CV_16UC1, cv::Scalar(700));
  depth.at<std::uint16_t>(0, 0) = 590;
  const DepthRange range{600, 800};
  const cv::Mat grey = depth_to_8bit(depth, range, true, true);
  EXPECT_EQ(grey.at<std::uint8_t>(0, 0), 255);
  const cv::Mat back = read_8bit_depth(grey, range, false);
  EXPECT_EQ(back.at<std::uint16_t>(0, 0), 0);
  EXPECT_NEAR(back.at<std::uint16_t>(1, 1), 700, 0.5 * 200 / 254.0 + 0.5);
}

TEST(RealSensorTrial, ObservesAn8BitJpegWithLabelsFromADrawnPoseThatThePlannerEstimates) {
  trial::TrialConfig tc;
  tc.world.objects =
      load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json");
  tc.world.pile.num_objects = 5;
  tc.world.pile.style = "flat";
  tc.sensor = RealSensorModel{};
  tc.sensor->max_labels = 2;  // so that some of the few seeds carry a label
  const auto policy = trial::make_policy("random", "", planner::PlannerConfig{});
  std::vector<Vec3> positions;
  int labelled = 0;
  for (std::uint64_t seed = 9810000; seed < 9810003; ++seed) {
    const trial::TrialOutcome t = trial::run_trial(tc, *policy, seed);
    // 8 bits over a range set for the pile, as a JPEG: quantised, and read as plan reads it.
    ASSERT_TRUE(t.range.has_value());
    ASSERT_EQ(t.sensed.type(), CV_8UC1);
    EXPECT_EQ(t.sensed.size(), cv::Size(640, 512));
    EXPECT_GE(t.range->far_mm - t.range->near_mm, 200);
    for (int v = 0; v < t.observation.depth.rows; v += 7)
      for (int u = 0; u < t.observation.depth.cols; u += 7) {
        const int d = t.observation.depth.at<std::uint16_t>(v, u);
        if (d == 0) continue;
        EXPECT_GE(d, t.range->near_mm - 1);
        EXPECT_LE(d, t.range->far_mm + 1);
      }
    // A label: returns missing well inside an object (the render's own map has none there).
    if (t.artefacts.labels > 0) {
      cv::Mat objects = (t.observation.instance >= 1) & (t.observation.instance < 254);
      cv::erode(objects, objects, cv::getStructuringElement(cv::MORPH_RECT, {9, 9}));
      EXPECT_GT(cv::countNonZero(objects & (t.observation.depth == 0)), 50);
      ++labelled;
    }
    // The pose: drawn per trial, away from the simulator's camera; the plan's is estimated.
    positions.push_back(t.camera.position);
    EXPECT_GT((t.camera.position - tc.world.camera.position).norm(), 0.05);
    ASSERT_TRUE(t.decision.plan.has_value()) << t.decision.reason;
    const perception::ShelfFrame& frame = t.decision.plan->frame;
    EXPECT_NE(frame.source, "given");
    EXPECT_LT((frame.camera.position - t.camera.position).norm(), 0.03) << frame.source;
    const Vec3 look = camera_pose(t.camera).z_axis, est = camera_pose(frame.camera).z_axis;
    EXPECT_LT(std::acos(std::min(1.0, look.dot(est))) * 180 / M_PI, 3.0);
  }
  EXPECT_GE(labelled, 1);
  EXPECT_GT((positions[0] - positions[1]).norm(), 0.005);
}

}  // namespace
}  // namespace shelfpick

namespace shelfpick {

// The learned boundaries' box-shape prior (perception/boundaries.cpp), on hand-made network
// outputs whose answer the shapes give: a segment the boundary map cuts into two rectangles is
// two boxes; a segment crossed by a band the network sees no boundary in stays one; a cut that
// leaves a sliver (not box-like) is not made.
namespace {
perception::Segment mask_segment(const cv::Mat& mask, int id) {
  perception::Segment s;
  s.id = id;
  s.mask = mask.clone();
  s.area = cv::countNonZero(mask);
  s.front_normal = {0, 0, -1};
  return s;
}
perception::LearnedOutputs outputs_with_boundary(const cv::Mat& boundary) {
  perception::LearnedOutputs o;
  boundary.convertTo(o.boundary, CV_32FC1, 1.0 / 255);
  o.foreground = cv::Mat(boundary.size(), CV_32FC1, cv::Scalar(1));
  o.input = boundary.size();
  return o;
}
}  // namespace

TEST(LearnedBoundaries, ASegmentCutIntoTwoRectanglesIsTwoAndABandStaysOne) {
  const cv::Mat depth(100, 120, CV_16UC1, cv::Scalar(700));
  Intrinsics k;
  k.width = 120, k.height = 100, k.fx = k.fy = 380;
  perception::SegmenterConfig cfg;
  cfg.min_segment_pixels = 150;
  cv::Mat seg = cv::Mat::zeros(depth.size(), CV_8UC1);
  seg(cv::Rect(20, 30, 80, 40)).setTo(255);
  // The network marks column 59-60 as a boundary: two 40 x 40 boxes.
  cv::Mat line = cv::Mat::zeros(depth.size(), CV_8UC1);
  line(cv::Rect(59, 30, 2, 40)).setTo(255);
  const cv::Mat cut = perception::stages::refine_by_learned_boundaries(
      {mask_segment(seg, 0)}, outputs_with_boundary(line), depth, k, cfg);
  ASSERT_FALSE(cut.empty());
  EXPECT_EQ(cut.at<std::uint8_t>(50, 30), 1);
  EXPECT_EQ(cut.at<std::uint8_t>(50, 90), 2);
  EXPECT_EQ(cv::countNonZero(cut == 1) + cv::countNonZero(cut == 2), 80 * 40);
  // No boundary in the map (a band across the box is not one): nothing changes.
  EXPECT_TRUE(perception::stages::refine_by_learned_boundaries(
                  {mask_segment(seg, 0)},
                  outputs_with_boundary(cv::Mat::zeros(depth.size(), CV_8UC1)), depth, k, cfg)
                  .empty());
  // A boundary 3 px from the end would leave a sliver, not a box: no cut.
  cv::Mat near_end = cv::Mat::zeros(depth.size(), CV_8UC1);
  near_end(cv::Rect(96, 30, 1, 40)).setTo(255);
  EXPECT_TRUE(perception::stages::refine_by_learned_boundaries(
                  {mask_segment(seg, 0)}, outputs_with_boundary(near_end), depth, k, cfg)
                  .empty());
  // Cut into an L and a square: the L is not box-like, so the segment stays whole.
  cv::Mat ell = cv::Mat::zeros(depth.size(), CV_8UC1);
  ell(cv::Rect(59, 30, 2, 30)).setTo(255);  // the L fills 60 % of its rectangle
  ell(cv::Rect(59, 60, 41, 2)).setTo(255);
  EXPECT_TRUE(perception::stages::refine_by_learned_boundaries(
                  {mask_segment(seg, 0)}, outputs_with_boundary(ell), depth, k, cfg)
                  .empty());
}

}  // namespace shelfpick
