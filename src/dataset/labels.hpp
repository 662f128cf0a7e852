// Masks and the 4-class label image of a sample, and coloured previews.
#pragma once

#include "dataset/records.hpp"

#include <opencv2/core.hpp>
#include <optional>
#include <vector>

namespace shelfpick {

/// Label classes (the paper's ground truth).
enum LabelClass : std::uint8_t { kBackground = 0, kExtract = 1, kSupport = 2, kCollapse = 3 };

/// Binary mask (0/255, CV_8UC1) of the pixels that see object `id`.
cv::Mat object_mask(const cv::Mat& instance, std::optional<int> id);

/// Label image (CV_8UC1 of class ids) in the pixel space of the view before the extraction:
/// E = target's pixels, S = support's pixels, C = pixels of every collapsed object, B = rest.
/// (A blocked sample's label for training: see label_of.)
cv::Mat make_label(const cv::Mat& instance, int extract, std::optional<int> support,
                   const std::vector<int>& collapsed);

/// The label of a sample record: make_label's, or for a blocked pull (no collapse label: the
/// target never came out) C on the target's and the support's pixels, so that a network
/// trained on it gives such candidates a high risk (train --blocked failure).
cv::Mat label_of(const cv::Mat& instance, const SampleRecord& record);

/// Depth (16-bit mm) as an 8-bit grey image, near = bright, no return = black.
cv::Mat depth_to_grey(const cv::Mat& depth_mm);

/// The paper's colours over the depth: E green, S blue, C red (BGR image).
cv::Mat label_preview(const cv::Mat& depth_mm, const cv::Mat& label);

/// label_preview for many labels over one depth image (a plan's candidates): the grey view and
/// its three tints are made once, each label then costs three masked copies.
class LabelPreview {
 public:
  explicit LabelPreview(const cv::Mat& depth_mm);
  cv::Mat operator()(const cv::Mat& label) const;
  const cv::Mat& grey() const { return grey_; }  ///< depth_to_grey of the depth (8-bit)

 private:
  cv::Mat grey_, base_;  ///< 8-bit grey, and as BGR
  cv::Mat tint_[3];      ///< base_ blended with E's, S's and C's colour
};

/// Instance map as a colour image (each object its own colour, shelf grey).
cv::Mat instance_preview(const cv::Mat& instance);

}  // namespace shelfpick
