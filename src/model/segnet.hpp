// The learned depth-only instance segmenter (issue 33): a small U-Net on a depth image's points
// that predicts, per pixel, whether it belongs to an object (foreground), the 3-D offset from
// its point to its object's centre, and whether it lies on an instance boundary. Instances are
// then grouped bottom-up from these (perception/learned.cpp), so the network has no detection
// head and no fixed number of objects.
//
// Input (segnet_input): the image scaled to the working focal length `focal_px` (nearest
// neighbour: no depth is blended across an edge), so that an object spans as many pixels at any
// sensor resolution and field of view, its points in the camera frame from the intrinsics, centred
// on the median valid point and divided by `scale_m`, and a validity channel (1 = a return): [B, 4,
// H, W], both rounded up to a multiple of 16 (padded with no return).
#pragma once

#include <torch/torch.h>

#include <filesystem>
#include <optional>
#include <string>

#include "camera/camera.hpp"
#include "common/json_util.hpp"

namespace shelfpick::model {

struct SegNetConfig {
  double focal_px = 250;  ///< working focal length, px (the image is scaled to it)
  int channels = 16;      ///< first level's channels; x2 per level, 4 levels
  double scale_m = 0.2;   ///< points and offsets are in units of this many metres
  void validate(const std::string& context) const;
};
Json to_json(const SegNetConfig& c);
SegNetConfig segnet_config_from_json(const Json& j, const std::string& context);

/// Output channels: 0 foreground logit, 1-3 offset to the centre (x, y, z / scale_m), 4
/// boundary logit.
class SegNetImpl : public torch::nn::Module {
 public:
  explicit SegNetImpl(const SegNetConfig& config);
  torch::Tensor forward(const torch::Tensor& x);
  const SegNetConfig& config() const { return config_; }

 private:
  SegNetConfig config_;
  std::vector<torch::nn::Sequential> down_, up_;
  torch::nn::Conv2d head_{nullptr};
};
TORCH_MODULE(SegNet);

/// What segnet_input made of an image: the tensor and how it maps back.
struct SegInput {
  torch::Tensor x;    ///< [1, 4, H, W]
  cv::Mat points;     ///< CV_32FC3 at the working size, camera frame, m (NaN: no return)
  cv::Size scaled;    ///< the image's size at the working width (H may be padded beyond)
  Vec3 centre;        ///< the median valid point, m
  double factor = 1;  ///< working width / input width
};
/// `depth_mm` 16-bit mm (0 = no return) of the intrinsics' size. Throws Error naming `what` if
/// it has no valid pixel.
SegInput segnet_input(const cv::Mat& depth_mm, const Intrinsics& k, const SegNetConfig& c,
                      const std::string& what);
/// segnet_input, or nullopt where it would throw for want of a valid pixel at the working size
/// (an image whose few returns all fall between the working size's samples).
std::optional<SegInput> segnet_input_if_any(const cv::Mat& depth_mm, const Intrinsics& k,
                                            const SegNetConfig& c, const std::string& what);
/// The working size of an image `width` x `height` px whose focal length is `fx` px.
cv::Size segnet_working_size(int width, int height, double fx, const SegNetConfig& c);

/// Model files: a LibTorch archive with "format" = "shelfpick-segmenter", "version" = 1,
/// "config" (JSON text of SegNetConfig) and "net". Written atomically.
void save_segnet(SegNet& net, const std::filesystem::path& path);
/// Throws Error naming the file if it is missing or not a segmenter model.
SegNet load_segnet(const std::filesystem::path& path);

}  // namespace shelfpick::model
