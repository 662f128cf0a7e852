#include "model/precision.hpp"

#include <ATen/autocast_mode.h>

#include "common/error.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#endif

namespace shelfpick::model {

bool cpu_has_bf16() {
#if defined(__x86_64__) || defined(__i386__)
  unsigned a = 0, b = 0, c = 0, d = 0;
  if (!__get_cpuid(1, &a, &b, &c, &d) || !(c & (1u << 27))) return false;  // OSXSAVE
  unsigned xcr0_lo = 0, xcr0_hi = 0;
  __asm__("xgetbv" : "=a"(xcr0_lo), "=d"(xcr0_hi) : "c"(0));
  if ((xcr0_lo & 0xE6) != 0xE6) return false;  // SSE, AVX and the three AVX-512 states
  if (__get_cpuid_max(0, nullptr) < 7) return false;
  __cpuid_count(7, 1, a, b, c, d);
  const bool avx512_bf16 = a & (1u << 5);
  __cpuid_count(7, 0, a, b, c, d);
  const bool amx_bf16 = d & (1u << 22);
  return avx512_bf16 || amx_bf16;
#else
  return false;
#endif
}

const char* to_string(Precision p) { return p == Precision::bf16 ? "bf16" : "fp32"; }

PrecisionChoice choose_precision(const std::string& value, const torch::Device& device,
                                 const std::string& flag) {
  if (value == "fp32") return {Precision::fp32, "fp32 (asked for)"};
  if (value == "bf16") {
    if (device.is_cpu() && !cpu_has_bf16())
      return {Precision::bf16, "bf16 (asked for; this CPU has no native bf16, so it is emulated)"};
    return {Precision::bf16, "bf16 (asked for)"};
  }
  if (value != "auto") throw Error(flag + ": must be auto, fp32 or bf16, got '" + value + "'");
  if (device.is_cuda()) return {Precision::bf16, "bf16 (auto: CUDA device)"};
  if (cpu_has_bf16()) return {Precision::bf16, "bf16 (auto: this CPU has native bf16)"};
  return {Precision::fp32, "fp32 (auto: this CPU has no native bf16, AVX512_BF16 or AMX)"};
}

PrecisionGuard::PrecisionGuard(Precision precision, const torch::Device& device) {
  if (precision != Precision::bf16) return;
  active_ = true;
  cuda_ = device.is_cuda();
  if (cuda_) {
    was_enabled_ = at::autocast::is_enabled();
    was_dtype_ = at::autocast::get_autocast_gpu_dtype();
    at::autocast::set_autocast_gpu_dtype(at::kBFloat16);
    at::autocast::set_enabled(true);
  } else {
    was_enabled_ = at::autocast::is_cpu_enabled();
    was_dtype_ = at::autocast::get_autocast_cpu_dtype();
    at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
    at::autocast::set_cpu_enabled(true);
  }
  at::autocast::increment_nesting();
}

PrecisionGuard::~PrecisionGuard() {
  if (!active_) return;
  if (at::autocast::decrement_nesting() == 0) at::autocast::clear_cache();
  if (cuda_) {
    at::autocast::set_enabled(was_enabled_);
    at::autocast::set_autocast_gpu_dtype(was_dtype_);
  } else {
    at::autocast::set_cpu_enabled(was_enabled_);
    at::autocast::set_autocast_cpu_dtype(was_dtype_);
  }
}

}  // namespace shelfpick::model
