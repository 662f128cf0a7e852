#include "dataset/labels.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>

#include "camera/camera.hpp"
#include "common/error.hpp"

namespace shelfpick {

cv::Mat object_mask(const cv::Mat& instance, std::optional<int> id) {
  cv::Mat mask = cv::Mat::zeros(instance.size(), CV_8UC1);
  if (id) mask.setTo(255, instance == instance_value(*id));
  return mask;
}

cv::Mat make_label(const cv::Mat& instance, int extract, std::optional<int> support,
                   const std::vector<int>& collapsed) {
  if (instance.type() != CV_8UC1) throw Error("label: instance map must be 8-bit, 1 channel");
  cv::Mat label = cv::Mat::zeros(instance.size(), CV_8UC1);
  for (int id : collapsed) label.setTo(kCollapse, instance == instance_value(id));
  if (support) label.setTo(kSupport, instance == instance_value(*support));
  label.setTo(kExtract, instance == instance_value(extract));
  return label;
}

cv::Mat label_of(const cv::Mat& instance, const SampleRecord& r) {
  if (!r.blocked) return make_label(instance, r.extract, r.support, r.collapsed);
  cv::Mat label = cv::Mat::zeros(instance.size(), CV_8UC1);
  label.setTo(kCollapse, instance == instance_value(r.extract));
  if (r.support) label.setTo(kCollapse, instance == instance_value(*r.support));
  return label;
}

cv::Mat depth_to_grey(const cv::Mat& depth_mm) {
  double lo = 0, hi = 0;
  cv::minMaxLoc(depth_mm, nullptr, &hi);
  cv::Mat valid = depth_mm > 0;
  cv::minMaxLoc(depth_mm, &lo, nullptr, nullptr, nullptr, valid);
  cv::Mat grey(depth_mm.size(), CV_8UC1, cv::Scalar(0));
  const double span = std::max(1.0, hi - lo);
  for (int v = 0; v < depth_mm.rows; ++v) {
    const auto* d = depth_mm.ptr<std::uint16_t>(v);
    auto* g = grey.ptr<std::uint8_t>(v);
    for (int u = 0; u < depth_mm.cols; ++u)
      if (d[u] > 0) g[u] = static_cast<std::uint8_t>(255 - 200 * (d[u] - lo) / span);
  }
  return grey;
}

cv::Mat label_preview(const cv::Mat& depth_mm, const cv::Mat& label) {
  return LabelPreview(depth_mm)(label);
}

LabelPreview::LabelPreview(const cv::Mat& depth_mm) : grey_(depth_to_grey(depth_mm)) {
  cv::cvtColor(grey_, base_, cv::COLOR_GRAY2BGR);
  const cv::Scalar colour[3] = {{0, 200, 0}, {230, 80, 0}, {0, 0, 230}};  // BGR: E, S, C
  for (int k = 0; k < 3; ++k)  // 35 % of the view, 65 % of the class's colour
    cv::addWeighted(base_, 0.35, cv::Mat(base_.size(), CV_8UC3, colour[k]), 0.65, 0, tint_[k]);
}

cv::Mat LabelPreview::operator()(const cv::Mat& label) const {
  if (label.size() != base_.size() || label.type() != CV_8UC1)
    throw Error("label preview: the label must be 8-bit, 1 channel, at the depth's size");
  cv::Mat out = base_.clone();
  tint_[0].copyTo(out, label == kExtract);
  tint_[1].copyTo(out, label == kSupport);
  tint_[2].copyTo(out, label == kCollapse);
  return out;
}

cv::Mat instance_preview(const cv::Mat& instance) {
  cv::Mat out(instance.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  for (int v = 0; v < out.rows; ++v)
    for (int u = 0; u < out.cols; ++u) {
      const int k = instance.at<std::uint8_t>(v, u);
      if (k == 0) continue;
      if (k == kInstanceShelf) {
        out.at<cv::Vec3b>(v, u) = {110, 110, 110};
        continue;
      }
      // Well-separated hues from the golden angle.
      const int hue = static_cast<int>((k * 137.508)) % 180;
      cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue, 200, 230)), bgr;
      cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
      out.at<cv::Vec3b>(v, u) = bgr.at<cv::Vec3b>(0, 0);
    }
  return out;
}

}  // namespace shelfpick
