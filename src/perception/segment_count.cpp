#include "perception/segment_count.hpp"

#include <opencv2/imgproc.hpp>

namespace shelfpick::perception {

std::vector<BoxCount> count_boxes(const std::vector<cv::Mat>& boxes,
                                  const std::vector<Segment>& segments, double iou) {
  const std::size_t nb = boxes.size(), ns = segments.size();
  std::vector<int> area(nb);
  std::vector<std::vector<int>> inter(nb, std::vector<int>(ns, 0));
  std::vector<std::vector<double>> iou_of(nb, std::vector<double>(ns, 0));
  for (std::size_t b = 0; b < nb; ++b) {
    area[b] = cv::countNonZero(boxes[b]);
    for (std::size_t s = 0; s < ns; ++s) {
      inter[b][s] = cv::countNonZero(boxes[b] & segments[s].mask);
      const int uni = cv::countNonZero(boxes[b] | segments[s].mask);
      iou_of[b][s] = uni ? double(inter[b][s]) / uni : 0.0;
    }
  }
  std::vector<BoxCount> out(nb);
  for (std::size_t b = 0; b < nb; ++b) {
    if (area[b] == 0) continue;
    BoxCount& c = out[b];
    std::size_t best = ns;
    int big_parts = 0;
    for (std::size_t s = 0; s < ns; ++s) {
      if (best == ns || iou_of[b][s] > iou_of[b][best]) best = s;
      if (5 * inter[b][s] >= area[b]) ++big_parts;
      if (2 * inter[b][s] >= area[b])
        for (std::size_t o = 0; o < nb && !c.merged; ++o)
          c.merged = o != b && area[o] > 0 && 2 * inter[o][s] >= area[o];
    }
    if (best < ns) {
      c.best_iou = iou_of[b][best];
      c.own = c.best_iou >= iou;
      for (std::size_t o = 0; o < nb; ++o)  // the segment's best box is this one
        if (o != b && iou_of[o][best] > iou_of[b][best]) c.own = false;
    }
    c.split = big_parts >= 2;
  }
  return out;
}

SegmentCounts count_segments(const std::vector<cv::Mat>& boxes,
                             const std::vector<cv::Mat>& not_boxes,
                             const std::vector<Segment>& segments, double iou) {
  SegmentCounts c;
  c.boxes = static_cast<int>(boxes.size());
  c.segments = static_cast<int>(segments.size());
  for (const BoxCount& b : count_boxes(boxes, segments, iou))
    c.own += b.own, c.merged += b.merged, c.split += b.split;
  for (const Segment& s : segments) {
    const int a = cv::countNonZero(s.mask);
    for (const cv::Mat& n : not_boxes)
      if (a > 0 && 2 * cv::countNonZero(s.mask & n) >= a) {
        ++c.on_not_boxes;
        break;
      }
  }
  return c;
}

cv::Mat polygon_mask(const std::vector<cv::Point>& polygon, const cv::Mat& depth) {
  cv::Mat m = cv::Mat::zeros(depth.size(), CV_8UC1);
  cv::fillPoly(m, std::vector<std::vector<cv::Point>>{polygon}, cv::Scalar(255));
  m.setTo(0, depth == 0);
  return m;
}

}  // namespace shelfpick::perception
