// Segmentation counted box by box against marked boxes (issue 40): the real development set's
// hand marks (tests/data/real/marks.json) and the simulator's instance maps.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "perception/segmenter.hpp"

namespace shelfpick::perception {

struct SegmentCounts {
  int boxes = 0;     ///< marked boxes
  int own = 0;       ///< boxes that are one segment of their own (IoU >= the threshold)
  int merged = 0;    ///< boxes with half their pixels in a segment holding half of another box
  int split = 0;     ///< boxes of which two or more segments each hold a fifth
  int segments = 0;  ///< segments in the image
  /// Segments with half their pixels on something marked as not a box (a hand, a tool).
  int on_not_boxes = 0;
  bool count_exact() const { return segments == boxes; }
};

/// One box against the segments.
struct BoxCount {
  double best_iou = 0;  ///< its best segment's IoU with it
  bool own = false;     ///< best_iou >= the threshold and that segment's best box is this one
  bool merged = false;  ///< half of it in a segment that holds half of another box
  bool split = false;   ///< two or more segments each hold a fifth of it
};
/// Each of `boxes` (0/255 masks) against `segments`, by the rules of SegmentCounts; a box with
/// no pixel counts as nothing (all false).
std::vector<BoxCount> count_boxes(const std::vector<cv::Mat>& boxes,
                                  const std::vector<Segment>& segments, double iou = 0.75);

/// Counts `segments` against `boxes` (one 0/255 mask per box: its pixels with a return) and
/// `not_boxes` (masks of what is in view and is no box). A box is "own" when its best segment
/// reaches `iou` with it and that segment's best box is this one.
SegmentCounts count_segments(const std::vector<cv::Mat>& boxes,
                             const std::vector<cv::Mat>& not_boxes,
                             const std::vector<Segment>& segments, double iou = 0.75);

/// A marked polygon (pixel corners) as a 0/255 mask of `size`, limited to the pixels of
/// `depth` with a return (a label or band without returns is in no segment).
cv::Mat polygon_mask(const std::vector<cv::Point>& polygon, const cv::Mat& depth);

}  // namespace shelfpick::perception
