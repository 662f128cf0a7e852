// The learned segmentation backend (issue 33): the segmenter network (model/segnet.hpp) and the
// bottom-up grouping of its outputs into instances.
//
// Grouping, at the network's working size:
//  1. foreground = p(object) > 0.5; seeds = foreground pixels with p(boundary) <= 0.5, split
//     into 8-connected components (components under `min_seed_px` are not seeds);
//  2. each seed's centre is the median of its pixels' votes (point + predicted offset);
//  3. seeds whose centres lie within `merge_m` are one object (a face split by a band without
//     returns, two faces of one box cut by a predicted boundary);
//  4. an object whose votes fall into two clusters more than `split_m` apart, each with at least
//     `split_fraction` of its votes, is split between them (two flush boxes the boundary head
//     missed);
//  5. the remaining foreground pixels (boundaries, small components, no returns) join the
//     nearest object in the image.
#pragma once

#include <filesystem>
#include <memory>
#include <mutex>

#include <opencv2/core.hpp>

#include "camera/camera.hpp"
#include "model/segnet.hpp"
#include "perception/segmenter.hpp"

namespace shelfpick::perception {

/// The network's raw outputs for one image at its working size.
struct LearnedOutputs {
  cv::Mat foreground, boundary;  ///< CV_32FC1 probabilities
  cv::Mat votes;                 ///< CV_32FC3 camera frame, m (NaN where no return)
  cv::Mat depth;                 ///< CV_32FC1 the working image's depth, m (0 = no return)
  cv::Size input;                ///< the image's size
};

/// The outputs of one image from per-pixel heads at the working size of `in` (tensors may be
/// padded beyond it): `foreground` and `boundary` [H, W] probabilities, `offset` [3, H, W] to the
/// centre in units of `scale_m`; `input` the image's size. The network's (predict) and a
/// perfect network's (the benchmark's true heads) go through this.
LearnedOutputs learned_outputs(const model::SegInput& in, const cv::Size& input,
                               const torch::Tensor& foreground, const torch::Tensor& boundary,
                               const torch::Tensor& offset, double scale_m);

/// A loaded segmenter, shared by the configs that use it; thread-safe (one pass at a time).
class LearnedSegmenter {
 public:
  /// Throws Error naming the file when it is missing or not a segmenter model.
  explicit LearnedSegmenter(const std::filesystem::path& model, int threads = 0);
  const std::filesystem::path& path() const { return path_; }
  const model::SegNetConfig& config() const { return config_; }

  LearnedOutputs predict(const cv::Mat& depth_mm, const Intrinsics& k,
                         const std::string& what) const;
  /// Instances of an image: CV_8UC1 at the input's size, 0 none, k = object k (1..254). Each
  /// input pixel takes the label of the working pixel, among the 3 x 3 around it, whose depth
  /// is nearest its own (so masks follow depth edges at the input's resolution); a pixel
  /// without a return takes the nearest working pixel's.
  cv::Mat instances(const cv::Mat& depth_mm, const Intrinsics& k, const LearnedGrouping& grouping,
                    const std::string& what) const;

 private:
  std::filesystem::path path_;
  model::SegNetConfig config_;
  mutable model::SegNet net_{nullptr};
  mutable std::mutex mu_;
  bool bf16_ = false;
};

/// The grouping alone (steps 1-5), at the outputs' working size: CV_32SC1, -1 none, 0.. objects.
cv::Mat group_instances(const LearnedOutputs& out, const LearnedGrouping& grouping);

/// The grouping's labels (group_instances) brought to the input image `depth_mm` (16-bit mm) as
/// LearnedSegmenter::instances does: CV_8UC1, 0 none, k = object k.
cv::Mat labels_at_input(const cv::Mat& label, const LearnedOutputs& out, const cv::Mat& depth_mm);

/// The shipped model: models/segmenter/best.segmenter in the source tree.
std::filesystem::path default_segmenter_path();

}  // namespace shelfpick::perception
