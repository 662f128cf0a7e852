#include "model/input.hpp"

#include <cstdio>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "common/error.hpp"

namespace shelfpick::model {

cv::Mat resize_nearest(const cv::Mat& image, const ModelConfig& config) {
  const cv::Size size(config.input_width, config.input_height);
  if (image.size() == size) return image;
  cv::Mat out;
  cv::resize(image, out, size, 0, 0, cv::INTER_NEAREST);
  return out;
}

torch::Tensor depth_input(const cv::Mat& depth_mm, const ModelConfig& config,
                          const std::string& what) {
  if (depth_mm.empty() || depth_mm.type() != CV_16UC1)
    throw Error(what + ": depth must be a 16-bit single-channel image (mm)");
  const cv::Mat d = resize_nearest(depth_mm, config);
  cv::Mat x(d.size(), CV_32FC1);
  const float near = static_cast<float>(config.depth_near_mm);
  const float span = static_cast<float>(config.depth_far_mm - config.depth_near_mm);
  for (int r = 0; r < d.rows; ++r) {
    const auto* in = d.ptr<std::uint16_t>(r);
    auto* out = x.ptr<float>(r);
    for (int c = 0; c < d.cols; ++c)
      out[c] = in[c] == 0 ? 0.f : std::clamp(1.f - (in[c] - near) / span, 0.f, 1.f);
  }
  const torch::Tensor t = torch::from_blob(x.data, {1, 1, x.rows, x.cols}, torch::kFloat32).clone();
  const torch::Tensor mean = torch::tensor({0.485f, 0.456f, 0.406f}).view({1, 3, 1, 1});
  const torch::Tensor std = torch::tensor({0.229f, 0.224f, 0.225f}).view({1, 3, 1, 1});
  return (t.expand({1, 3, x.rows, x.cols}) - mean) / std;
}

torch::Tensor mask_input(const cv::Mat& mask, const ModelConfig& config, const std::string& what) {
  if (mask.empty() || mask.type() != CV_8UC1)
    throw Error(what + ": mask must be an 8-bit single-channel image");
  const cv::Mat m = resize_nearest(mask, config);
  cv::Mat bin;
  cv::compare(m, 0, bin, cv::CMP_GT);  // 0 / 255
  return torch::from_blob(bin.data, {1, 1, bin.rows, bin.cols}, torch::kUInt8)
      .to(torch::kFloat32)
      .div_(255.f);
}

cv::Mat probability_image(const torch::Tensor& p, const cv::Size& size) {
  const torch::Tensor c = p.detach().to(torch::kCPU, torch::kFloat32).contiguous();
  cv::Mat small(static_cast<int>(c.size(0)), static_cast<int>(c.size(1)), CV_32FC1,
                c.data_ptr<float>());
  cv::Mat out;
  if (small.size() == size)
    out = small.clone();
  else
    cv::resize(small, out, size, 0, 0, cv::INTER_LINEAR);
  return out;
}

void set_threads(int threads) {
  if (threads < 0) throw Error("--threads: must be >= 0, got " + std::to_string(threads));
  const int n = threads > 0 ? threads : static_cast<int>(std::thread::hardware_concurrency());
  torch::set_num_threads(std::max(1, n));
  const std::string blas = blas_library();
  if (is_reference_blas(blas))
    std::fprintf(stderr,
                 "shelfpick: warning: the reference BLAS (%s) is loaded: the network runs several "
                 "times slower; install libopenblas0-openmp (bash scripts/install-deps.sh selects "
                 "it)\n",
                 blas.c_str());
}

std::string blas_library() {
  std::ifstream maps("/proc/self/maps");
  std::string line;
  while (std::getline(maps, line)) {
    const auto slash = line.find('/');
    if (slash == std::string::npos) continue;
    const std::string path = line.substr(slash);
    const std::string name = path.substr(path.rfind('/') + 1);
    if (name.rfind("libblas.so", 0) == 0 || name.rfind("libopenblas", 0) == 0 ||
        name.rfind("libmkl_rt", 0) == 0)
      return path;
  }
  return "";
}

bool is_reference_blas(const std::string& path) {
  return path.find("/blas/libblas.so") != std::string::npos;
}

torch::Device parse_device(const std::string& name) {
  try {
    torch::Device device(name);
    if (device.is_cuda() && !torch::cuda::is_available())
      throw Error("--device " + name + ": this LibTorch build has no CUDA device available");
    return device;
  } catch (const c10::Error&) {
    throw Error("--device: unknown device '" + name + "' (cpu, cuda, cuda:N)");
  }
}

}  // namespace shelfpick::model
