// Numeric precision of the network's passes: fp32, or bf16 autocast (fp32 master weights, the
// matrix products and convolutions in bfloat16, everything else in fp32).
#pragma once

#include <torch/torch.h>

#include <string>

namespace shelfpick::model {

enum class Precision { fp32, bf16 };

/// True when this CPU executes bfloat16 dot products natively (AVX512_BF16 or AMX-BF16) and
/// the operating system has enabled the AVX-512 state.
bool cpu_has_bf16();

/// The precision a `--precision` value (auto, fp32 or bf16) selects on `device`, with the
/// reason in words ("bf16: auto, this CPU has AVX512_BF16"). auto picks bf16 only on a CUDA
/// device or a CPU that has native bf16. Throws Error naming `flag` for any other value.
struct PrecisionChoice {
  Precision precision = Precision::fp32;
  std::string reason;
};
PrecisionChoice choose_precision(const std::string& value, const torch::Device& device,
                                 const std::string& flag = "--precision");

const char* to_string(Precision p);

/// While alive, the calling thread's passes run in `precision` on `device` (autocast is
/// thread-local: every thread that runs the network needs its own guard).
class PrecisionGuard {
 public:
  PrecisionGuard(Precision precision, const torch::Device& device);
  ~PrecisionGuard();
  PrecisionGuard(const PrecisionGuard&) = delete;
  PrecisionGuard& operator=(const PrecisionGuard&) = delete;

 private:
  bool active_ = false, cuda_ = false;
  bool was_enabled_ = false;
  at::ScalarType was_dtype_ = at::kFloat;
};

}  // namespace shelfpick::model
