// Benchmark of the network: training images/s, inference images/s through the module's
// forward() ("fwd") and through InferenceNet::predict() (the inference path shelfpick uses:
// batch norms folded, channels-last, see model/inference.hpp), for lite and paper, and
// shared-encoder scoring of the 36 candidates of a 6-object scene (every ordered (E, S) pair of
// 6 segment masks, plus (E, no support) for each) against 36 plain predict() passes.
// Each figure in fp32 and in bf16 autocast (model/precision.hpp; the CPU's native bf16 is
// reported: without it oneDNN emulates bf16 and it is slower).
// Usage: shelfpick_bench_model [seconds-per-figure (default 10)] [threads (default all)]
//                              [preset: lite or paper (default both)]
//                              [precisions: fp32, bf16 or fp32,bf16 (default both)]
#include <torch/torch.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>

#include "model/inference.hpp"
#include "model/input.hpp"
#include "model/net.hpp"
#include "model/precision.hpp"

using namespace shelfpick::model;
using Clock = std::chrono::steady_clock;

namespace {

/// Runs `f` (which processes `per_call` images) until `seconds` have passed and at least 3
/// calls were made; images/s.
double rate(double seconds, int per_call, const std::function<void()>& f) {
  f();  // warm-up
  const auto t0 = Clock::now();
  int calls = 0;
  double elapsed = 0;
  do {
    f();
    ++calls;
    elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
  } while (elapsed < seconds || calls < 3);
  return calls * per_call / elapsed;
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 10;
  set_threads(argc > 2 ? std::atoi(argv[2]) : 0);
  const std::string blas = blas_library();
  std::printf("LibTorch %s, %d threads, %.0f s per figure, BLAS %s\n", TORCH_VERSION,
              torch::get_num_threads(), seconds, blas.empty() ? "(none found)" : blas.c_str());
  std::printf("native bf16 on this CPU: %s\n", cpu_has_bf16() ? "yes" : "no (emulated)");
  std::printf("%-6s %4s %10s %5s %12s %12s %12s %12s %12s %6s\n", "preset", "prec", "params",
              "batch", "train img/s", "fwd img/s", "infer img/s", "36 plain ms", "36 shared ms",
              "ratio");
  const std::string only = argc > 3 ? argv[3] : "";
  const std::string precisions = argc > 4 ? argv[4] : "fp32,bf16";
  for (const char* preset : {"lite", "paper"})
    for (const Precision precision : {Precision::fp32, Precision::bf16}) {
      if (!only.empty() && only != preset) continue;
      if (precisions.find(to_string(precision)) == std::string::npos) continue;
      const PrecisionGuard autocast(precision, torch::kCPU);
      torch::manual_seed(1);
      const ModelConfig c = preset_config(preset);
      CollapseNet net(c);
      const int h = c.input_height, w = c.input_width;
      for (int batch : {1, 8}) {
        const auto depth = torch::randn({batch, 3, h, w});
        const auto e = (torch::rand({batch, 1, h, w}) > 0.8).to(torch::kFloat32);
        const auto s = (torch::rand({batch, 1, h, w}) > 0.8).to(torch::kFloat32);
        const auto label = torch::randint(0, 4, {batch, h, w}, torch::kLong);
        torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-4));
        net->train();
        const double train = rate(seconds, batch, [&] {
          const auto loss = torch::nn::functional::cross_entropy(
              net->forward(depth, e, s).to(torch::kFloat32), label);
          opt.zero_grad();
          loss.backward();
          opt.step();
        });
        net->eval();
        const double forward = rate(seconds, batch, [&] {
          torch::NoGradGuard ng;
          net->forward(depth, e, s);
        });
        const InferenceNet fast(*net);
        const double infer = rate(seconds, batch, [&] { fast.predict(depth, e, s); });
        double plain_ms = 0, shared_ms = 0;
        if (batch == 1) {  // the 36 candidates of a 6-object scene
          const auto d1 = torch::randn({1, 3, h, w});
          const auto masks = (torch::rand({6, 1, h, w}) > 0.8).to(torch::kFloat32);
          const auto none = torch::zeros({1, 1, h, w});
          std::vector<std::pair<int, int>> pairs;
          for (int e = 0; e < 6; ++e)
            for (int s = -1; s < 6; ++s)
              if (s != e) pairs.emplace_back(e, s);
          plain_ms =
              1000 / rate(seconds, 1, [&] {
                for (const auto& [e, s] : pairs)
                  fast.predict(d1, masks[e].unsqueeze(0), s < 0 ? none : masks[s].unsqueeze(0));
              });
          shared_ms = 1000 / rate(seconds, 1, [&] { score_pairs(fast, d1, masks, pairs, 12); });
          std::printf("%-6s %4s %10lld %5d %12.2f %12.2f %12.2f %12.1f %12.1f %6.2f\n", preset,
                      to_string(precision), static_cast<long long>(parameter_count(*net)), batch,
                      train, forward, infer, plain_ms, shared_ms, plain_ms / shared_ms);
        } else {
          std::printf("%-6s %4s %10lld %5d %12.2f %12.2f %12.2f %12s %12s %6s\n", preset,
                      to_string(precision), static_cast<long long>(parameter_count(*net)), batch,
                      train, forward, infer, "-", "-", "-");
        }
        std::fflush(stdout);
      }
    }
  return 0;
}
