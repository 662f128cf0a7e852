// Known answers on issue 40's real development set (tests/data/real: real depth photos of the
// paper's authors, boxes marked by hand in marks.json), planned as a user plans them: the pose
// estimated from the shelf, `--depth-range 600,800`, the intrinsics estimate of the README.
// Each answer is what a person sees in the photo (the marks), not what the code printed; each of
// the three failed before issue 40's changes (the flush pair was one segment at 1/5 of the
// photo's size, the band cut the box in two, the hand was a segment).
#include <gtest/gtest.h>

#include "perception/segment_count.hpp"
#include "real_photo.hpp"

using namespace shelfpick;

namespace {

perception::BoxCount box(const test::MarkedPhoto& photo,
                         const std::vector<perception::Segment>& segs, std::size_t index) {
  return perception::count_boxes(photo.boxes, segs).at(index);
}

}  // namespace

// test_001: three flat boxes stacked with flush fronts (boxes 3, 4, 5 of the marks, 24-32 px
// high at 608 x 486); what parts them is a seam 2-6 px wide without returns, which a working
// size of 1/5 averaged away. Each must be a segment of its own.
TEST(RealSet, AFlushStackOfBoxesIsOneSegmentEach) {
  const test::MarkedPhoto photo = test::real_development_set("test_001.jpg").at(0);
  const auto segs =
      test::plan_segments(photo, perception::SegmenterBackend::kRegionGrowing, {}, {});
  for (std::size_t b : {2u, 3u, 4u}) {
    if (b < 4) ASSERT_NE(photo.notes[b].find("flush"), std::string::npos) << "box " << b + 1;
    const perception::BoxCount c = box(photo, segs, b);
    EXPECT_TRUE(c.own) << "box " << b + 1 << ": best IoU " << c.best_iou;
    EXPECT_FALSE(c.merged) << "box " << b + 1;
  }
}

// depth6 box 3 and depth8 box 3: a dark band without returns crosses each along its length (a
// third to half of its width); the returns on either side lie on one plane and the band holds
// a few returns on that plane too. One box, so one segment.
TEST(RealSet, ABoxCrossedByABandWithoutReturnsIsOneSegment) {
  for (const char* name : {"depth6.jpg", "depth8.jpg"}) {
    const test::MarkedPhoto photo = test::real_development_set(name).at(0);
    ASSERT_NE(photo.notes[2].find("band without returns"), std::string::npos) << name;
    const auto segs =
        test::plan_segments(photo, perception::SegmenterBackend::kRegionGrowing, {}, {});
    const perception::BoxCount c = box(photo, segs, 2);
    EXPECT_TRUE(c.own) << name << ": best IoU " << c.best_iou;
    EXPECT_FALSE(c.split) << name;
  }
}

// depth3: the robot's hand fills a quarter of the photo, 97 % of its returns at the sensor's
// near limit (the brightest value: nearer than 600 mm, clipped), the rest a curved glove. It
// is not a box: no segment may lie on it (half its pixels on the marked outline), and the
// boxes beside it stay boxes.
TEST(RealSet, AHandIsNotABox) {
  const test::MarkedPhoto photo = test::real_development_set("depth3.jpg").at(0);
  ASSERT_EQ(photo.not_boxes.size(), 1u);
  const auto segs =
      test::plan_segments(photo, perception::SegmenterBackend::kRegionGrowing, {}, {});
  const perception::SegmentCounts c =
      perception::count_segments(photo.boxes, photo.not_boxes, segs);
  EXPECT_EQ(c.on_not_boxes, 0);
  EXPECT_TRUE(box(photo, segs, 0).own);  // the two flat boxes below the hand
  EXPECT_TRUE(box(photo, segs, 1).own);
}

namespace {

/// The segmenter with straight seams on (SegmenterConfig::seam_mm; docs/segmenter.md).
Json with_seams() {
  return Json::parse(R"({"segmentation": {"seam_mm": 1.5, "seam_fraction": 0.6}})");
}

}  // namespace

// depth8 boxes 1 and 2: two boxes stacked with flush fronts (the marks: one on the other, their
// fronts at one depth), parted by a seam 2-4 px high that has no returns along most of its
// length; the region growing at its working size saw one face. Two boxes, so two segments.
// Failed before the seams (one segment for both).
TEST(RealSet, TwoFlushBoxesWithASeamAreTwoSegments) {
  const test::MarkedPhoto photo = test::real_development_set("depth8.jpg").at(0);
  const auto segs =
      test::plan_segments(photo, perception::SegmenterBackend::kRegionGrowing, {}, with_seams());
  for (std::size_t b : {0u, 1u}) {
    const perception::BoxCount c = box(photo, segs, b);
    EXPECT_TRUE(c.own) << "box " << b + 1 << ": best IoU " << c.best_iou;
    EXPECT_FALSE(c.merged) << "box " << b + 1;
  }
}

// test_003 boxes 2 and 3: two boxes leaning side by side at one tilt (the marks' note: "leaning
// pair"), their fronts continuing each other; what parts them is a faint dip and the outline,
// whose ends are offset along the boxes' length (two concave corners). Two segments. Failed
// before the seams (one segment for both).
TEST(RealSet, TwoLeaningBoxesOfOneTiltSideBySideAreTwoSegments) {
  const test::MarkedPhoto photo = test::real_development_set("test_003.jpg").at(0);
  ASSERT_NE(photo.notes[1].find("leaning pair"), std::string::npos);
  ASSERT_NE(photo.notes[2].find("leaning pair"), std::string::npos);
  const auto segs =
      test::plan_segments(photo, perception::SegmenterBackend::kRegionGrowing, {}, with_seams());
  for (std::size_t b : {1u, 2u}) {
    const perception::BoxCount c = box(photo, segs, b);
    EXPECT_TRUE(c.own) << "box " << b + 1 << ": best IoU " << c.best_iou;
    EXPECT_FALSE(c.merged) << "box " << b + 1;
  }
}

// The band's box of depth6 and depth8 stays one segment with the seams on: a band is no seam
// (too wide a run without returns, its edges without a return on one side).
TEST(RealSet, ABandIsNoSeam) {
  for (const char* name : {"depth6.jpg", "depth8.jpg"}) {
    const test::MarkedPhoto photo = test::real_development_set(name).at(0);
    const auto segs =
        test::plan_segments(photo, perception::SegmenterBackend::kRegionGrowing, {}, with_seams());
    const perception::BoxCount c = box(photo, segs, 2);
    EXPECT_TRUE(c.own) << name << ": best IoU " << c.best_iou;
    EXPECT_FALSE(c.split) << name;
  }
}
