// Small charts drawn with OpenCV: line plots of training curves, bar charts with intervals.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace shelfpick {

struct Series {
  std::string name;
  std::vector<double> values;  ///< NaN values are skipped
  cv::Scalar colour;           ///< BGR
};

/// One panel: x = 1..n, every series as a line with markers, a legend, axis ticks.
cv::Mat line_plot(const std::string& title, const std::vector<Series>& series,
                  const std::string& x_label, cv::Size size = {640, 360});

struct Bar {
  std::string label;
  double value = 0, low = 0, high = 0;  ///< in [0, 1]; low/high is the interval drawn
  cv::Scalar colour;
};
/// Bars in [0, 1] with error bars.
cv::Mat bar_chart(const std::string& title, const std::vector<Bar>& bars,
                  cv::Size size = {640, 360});

}  // namespace shelfpick
