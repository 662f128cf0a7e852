#include "train/plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgproc.hpp>

namespace shelfpick {

namespace {

const cv::Scalar kInk(40, 40, 40), kGrid(225, 225, 225);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

std::string tick(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf,
                std::abs(v) >= 100 ? "%.0f"
                : std::abs(v) >= 1 ? "%.2g"
                                   : "%.3g",
                v);
  return buf;
}

struct Frame {
  cv::Rect area;
  double y_lo, y_hi;
  int y(double v) const {
    return area.y + area.height -
           static_cast<int>(std::lround((v - y_lo) / (y_hi - y_lo) * area.height));
  }
};

Frame draw_frame(cv::Mat& img, const std::string& title, double lo, double hi) {
  if (!(hi > lo)) hi = lo + 1;
  const double pad = 0.05 * (hi - lo);
  Frame f{cv::Rect(60, 36, img.cols - 80, img.rows - 84), lo - pad, hi + pad};
  cv::putText(img, title, {f.area.x, 24}, kFont, 0.55, kInk, 1, cv::LINE_AA);
  for (int k = 0; k <= 4; ++k) {
    const double v = lo + (hi - lo) * k / 4;
    const int y = f.y(v);
    cv::line(img, {f.area.x, y}, {f.area.x + f.area.width, y}, kGrid, 1);
    cv::putText(img, tick(v), {4, y + 4}, kFont, 0.4, kInk, 1, cv::LINE_AA);
  }
  cv::rectangle(img, f.area, kInk, 1);
  return f;
}

}  // namespace

cv::Mat line_plot(const std::string& title, const std::vector<Series>& series,
                  const std::string& x_label, cv::Size size) {
  cv::Mat img(size, CV_8UC3, cv::Scalar(255, 255, 255));
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  std::size_t n = 0;
  for (const auto& s : series) {
    n = std::max(n, s.values.size());
    for (double v : s.values)
      if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
  }
  if (!std::isfinite(lo)) lo = 0, hi = 1;
  const Frame f = draw_frame(img, title, lo, hi);
  auto x = [&](std::size_t i) {
    return f.area.x +
           (n <= 1 ? f.area.width / 2 : static_cast<int>(i * (f.area.width - 1) / (n - 1)));
  };
  for (std::size_t i = 0; i < n; i += std::max<std::size_t>(1, n / 10))
    cv::putText(img, std::to_string(i + 1), {x(i) - 4, f.area.y + f.area.height + 16}, kFont, 0.4,
                kInk, 1, cv::LINE_AA);
  cv::putText(img, x_label, {f.area.x + f.area.width / 2 - 20, size.height - 12}, kFont, 0.45, kInk,
              1, cv::LINE_AA);
  int legend_x = f.area.x + 8;
  for (const auto& s : series) {
    cv::Point prev(-1, -1);
    for (std::size_t i = 0; i < s.values.size(); ++i) {
      if (!std::isfinite(s.values[i])) {
        prev = {-1, -1};
        continue;
      }
      const cv::Point p(x(i), f.y(s.values[i]));
      if (prev.x >= 0) cv::line(img, prev, p, s.colour, 2, cv::LINE_AA);
      cv::circle(img, p, 3, s.colour, cv::FILLED, cv::LINE_AA);
      prev = p;
    }
    cv::line(img, {legend_x, f.area.y + 12}, {legend_x + 18, f.area.y + 12}, s.colour, 3);
    cv::putText(img, s.name, {legend_x + 22, f.area.y + 16}, kFont, 0.42, kInk, 1, cv::LINE_AA);
    legend_x += 30 + 9 * static_cast<int>(s.name.size());
  }
  return img;
}

cv::Mat bar_chart(const std::string& title, const std::vector<Bar>& bars, cv::Size size) {
  cv::Mat img(size, CV_8UC3, cv::Scalar(255, 255, 255));
  const Frame f = draw_frame(img, title, 0, 1);
  const int n = std::max<int>(1, static_cast<int>(bars.size()));
  const int slot = f.area.width / n;
  for (int i = 0; i < static_cast<int>(bars.size()); ++i) {
    const Bar& b = bars[i];
    const int x0 = f.area.x + i * slot + slot / 6, x1 = f.area.x + (i + 1) * slot - slot / 6;
    cv::rectangle(img, cv::Point(x0, f.y(b.value)), cv::Point(x1, f.y(0)), b.colour, cv::FILLED);
    const int xc = (x0 + x1) / 2;
    cv::line(img, {xc, f.y(b.low)}, {xc, f.y(b.high)}, kInk, 1);
    cv::line(img, {xc - 5, f.y(b.low)}, {xc + 5, f.y(b.low)}, kInk, 1);
    cv::line(img, {xc - 5, f.y(b.high)}, {xc + 5, f.y(b.high)}, kInk, 1);
    cv::putText(img, b.label, {x0, f.area.y + f.area.height + 16}, kFont, 0.38, kInk, 1,
                cv::LINE_AA);
    cv::putText(img, tick(b.value), {x0, f.y(b.value) - 4}, kFont, 0.38, kInk, 1, cv::LINE_AA);
  }
  return img;
}

}  // namespace shelfpick
