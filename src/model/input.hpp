// Images (OpenCV) to network tensors in the model's input convention, and back.
#pragma once

#include <torch/torch.h>

#include <opencv2/core.hpp>
#include <string>

#include "model/net.hpp"

namespace shelfpick::model {

/// 16-bit depth (mm, 0 = no return) of any size -> [1, 3, H, W] float, resized (nearest, so
/// missing depth is never blended) and normalised as `config` says.
torch::Tensor depth_input(const cv::Mat& depth_mm, const ModelConfig& config,
                          const std::string& what);

/// 8-bit mask (non-zero = in) of any size -> [1, 1, H, W] float in {0, 1} (nearest).
torch::Tensor mask_input(const cv::Mat& mask, const ModelConfig& config, const std::string& what);

/// 8-bit image resized (nearest) to the model's input size.
cv::Mat resize_nearest(const cv::Mat& image, const ModelConfig& config);

/// [H, W] float tensor (on any device) -> CV_32FC1 image of `size` (bilinear).
cv::Mat probability_image(const torch::Tensor& p, const cv::Size& size);

/// Sets LibTorch's intra-op threads: `threads` > 0, or all cores for 0 (Debian's LibTorch
/// otherwise starts with OpenMP's default, which can be 1). Throws Error for < 0. Warns on
/// stderr when the reference (netlib) BLAS is loaded (see blas_library()).
void set_threads(int threads);

/// The BLAS library this process has loaded (resolved path from /proc/self/maps), or "" if
/// none is found. Debian's LibTorch uses whatever libblas.so.3 the alternatives system selects;
/// the reference netlib build (".../blas/libblas.so.3") is 5-10x slower on the BLAS-backed
/// layers than OpenBLAS (scripts/install-deps.sh selects libopenblas0-openmp).
std::string blas_library();
bool is_reference_blas(const std::string& path);

/// Parse "cpu", "cuda", "cuda:1"; throws Error if LibTorch has no such device.
torch::Device parse_device(const std::string& name);

}  // namespace shelfpick::model
