// The learned boundary map as a second opinion on the rules' segments, with a box-shape prior
// (SegmenterConfig::learned_boundaries): a visible face is a rectangle, possibly cut by what
// stands before it. A segment that the network cuts into parts that are each box-like is that
// many boxes (two flush boxes whose fronts continue each other); two touching segments the
// network sees no boundary between, facing the same way, whose union is box-like, are one (a
// face that fell apart). Worked at the network's working size, brought back to the input's.
#include <algorithm>
#include <cmath>
#include <deque>
#include <map>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

namespace {

int find_root(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

/// The share of its minimum-area rectangle a mask fills (0 when empty).
double rectangle_fill(const cv::Mat& mask) {
  std::vector<cv::Point> px;
  cv::findNonZero(mask, px);
  return stages::rectangle_fill(px);
}

}  // namespace

double rectangle_fill(const std::vector<cv::Point>& px) {
  if (px.size() < 3) return 0;
  std::vector<cv::Point> hull;
  cv::convexHull(px, hull);
  const cv::RotatedRect r = cv::minAreaRect(hull);
  // Pixels are unit squares: the rectangle through their centres is one pixel short each way.
  const double area = (r.size.width + 1) * (r.size.height + 1);
  return area > 0 ? std::min(1.0, px.size() / area) : 0;
}

void spread_labels(cv::Mat& label, const cv::Mat& region) {
  std::deque<cv::Point> queue;
  for (int v = 0; v < label.rows; ++v)
    for (int u = 0; u < label.cols; ++u)
      if (region.at<std::uint8_t>(v, u) && label.at<int>(v, u) >= 0) queue.emplace_back(u, v);
  const cv::Point steps[4] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
  while (!queue.empty()) {
    const cv::Point p = queue.front();
    queue.pop_front();
    for (const cv::Point& d : steps) {
      const cv::Point q = p + d;
      if (q.x < 0 || q.y < 0 || q.x >= label.cols || q.y >= label.rows) continue;
      if (!region.at<std::uint8_t>(q) || label.at<int>(q) >= 0) continue;
      label.at<int>(q) = label.at<int>(p);
      queue.push_back(q);
    }
  }
}

cv::Mat refine_by_learned_boundaries(const std::vector<Segment>& segments,
                                     const LearnedOutputs& out, const cv::Mat& depth_mm,
                                     const Intrinsics& k, const SegmenterConfig& cfg) {
  const int n = static_cast<int>(segments.size());
  if (n == 0 || n > 250) return {};
  const cv::Size ws = out.boundary.size();
  cv::Mat full(depth_mm.size(), CV_32SC1, cv::Scalar(-1));
  for (int i = 0; i < n; ++i) full.setTo(i, segments[i].mask);
  cv::Mat small;
  cv::resize(full, small, ws, 0, 0, cv::INTER_NEAREST);
  // The pixel counts are stated at counts_focal_px (SegmenterConfig); here at the network's.
  const double f = k.fx * ws.width / double(depth_mm.cols);
  const double scale = cfg.counts_focal_px > 0 ? std::pow(f / cfg.counts_focal_px, 2) : 1.0;
  const int min_px = std::max(8, static_cast<int>(cfg.min_segment_pixels * scale));
  std::vector<int> owner(n);  // label -> the segment it came from
  std::iota(owner.begin(), owner.end(), 0);
  std::vector<int> first(n);  // segment -> its first part's label
  std::iota(first.begin(), first.end(), 0);
  std::vector<bool> cut_part(n, false);
  bool changed = false;
  const cv::Mat edge = out.boundary > cfg.boundary_cut;
  // 1. Cuts.
  for (int i = 0; i < n; ++i) {
    const cv::Mat seg = small == i;
    const int area = cv::countNonZero(seg);
    if (area < 2 * min_px) continue;
    cv::Mat cut = seg & edge;
    cv::dilate(cut, cut, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
    const cv::Mat parts = seg & ~cut;
    cv::Mat cc, stats, centroids;
    const int m = cv::connectedComponentsWithStats(parts, cc, stats, centroids, 4, CV_32S);
    std::vector<int> kept;
    int kept_area = 0;
    for (int c = 1; c < m; ++c) {
      const int a = stats.at<int>(c, cv::CC_STAT_AREA);
      if (a < min_px || rectangle_fill(cc == c) < cfg.box_fill) continue;
      kept.push_back(c), kept_area += a;
    }
    if (kept.size() < 2 || kept_area < 0.6 * area) continue;
    cv::Mat part_label(small.size(), CV_32SC1, cv::Scalar(-1));
    for (std::size_t j = 0; j < kept.size(); ++j) {
      int id = i;
      if (j > 0) {
        id = static_cast<int>(owner.size());
        owner.push_back(i);
        cut_part.push_back(true);
      }
      cut_part[i] = true;
      part_label.setTo(id, cc == kept[j]);
    }
    spread_labels(part_label, seg);
    part_label.copyTo(small, seg);
    changed = true;
  }
  // 2. Joins.
  const int labels = static_cast<int>(owner.size());
  std::vector<int> parent(labels);
  std::iota(parent.begin(), parent.end(), 0);
  if (cfg.boundary_join > 0) {
    std::map<std::pair<int, int>, std::pair<double, int>> border;  // sum of p, pixels
    for (int v = 0; v < small.rows; ++v)
      for (int u = 0; u < small.cols; ++u) {
        const int a = small.at<int>(v, u);
        if (a < 0) continue;
        for (const cv::Point d : {cv::Point(1, 0), cv::Point(0, 1)}) {
          const int uu = u + d.x, vv = v + d.y;
          if (uu >= small.cols || vv >= small.rows) continue;
          const int b = small.at<int>(vv, uu);
          if (b < 0 || b == a) continue;
          auto& e = border[{std::min(a, b), std::max(a, b)}];
          e.first += out.boundary.at<float>(v, u) + out.boundary.at<float>(vv, uu);
          e.second += 2;
        }
      }
    for (const auto& [pair, e] : border) {
      const auto [a, b] = pair;
      if (e.second < 10 || e.first / e.second >= cfg.boundary_join) continue;
      if (cut_part[a] || cut_part[b]) continue;  // the network cut it: not joined back
      const Vec3& na = segments[owner[a]].front_normal;
      const Vec3& nb = segments[owner[b]].front_normal;
      if (na.dot(nb) < std::cos(10 * kDeg)) continue;
      const int ra = find_root(parent, a), rb = find_root(parent, b);
      if (ra == rb) continue;
      cv::Mat both(small.size(), CV_8UC1, cv::Scalar(0));
      for (int l = 0; l < labels; ++l)
        if (find_root(parent, l) == ra || find_root(parent, l) == rb) both.setTo(255, small == l);
      if (rectangle_fill(both) < cfg.box_fill) continue;
      parent[rb] = ra;
      changed = true;
    }
  }
  if (!changed) return {};
  // 3. Back to the input's pixels: a pixel of segment i takes the part of i at its place in
  // the working image (its first part where that is another segment's).
  std::vector<int> number(labels, -1);
  int next = 0;
  cv::Mat instance(depth_mm.size(), CV_8UC1, cv::Scalar(0));
  const double sx = double(ws.width) / depth_mm.cols, sy = double(ws.height) / depth_mm.rows;
  for (int v = 0; v < full.rows; ++v)
    for (int u = 0; u < full.cols; ++u) {
      const int i = full.at<int>(v, u);
      if (i < 0) continue;
      const int uu = std::min(ws.width - 1, static_cast<int>(u * sx));
      const int vv = std::min(ws.height - 1, static_cast<int>(v * sy));
      int l = small.at<int>(vv, uu);
      if (l < 0 || owner[l] != i) l = first[i];
      const int root = find_root(parent, l);
      if (number[root] < 0) number[root] = next++;
      instance.at<std::uint8_t>(v, u) = static_cast<std::uint8_t>(std::min(number[root] + 1, 254));
    }
  return instance;
}

}  // namespace shelfpick::perception::stages
