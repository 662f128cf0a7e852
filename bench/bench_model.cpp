// Benchmark of the network: training and inference images/s for lite and paper, and
// shared-encoder scoring of 36 candidates against 36 plain forward passes.
// Usage: shelfpick_bench_model [seconds-per-figure (default 10)] [threads (default all)]
#include <torch/torch.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>

#include "model/input.hpp"
#include "model/net.hpp"

using namespace shelfpick::model;
using Clock = std::chrono::steady_clock;

namespace {

/// Runs `f` (which processes `per_call` images) until `seconds` have passed; images/s.
double rate(double seconds, int per_call, const std::function<void()>& f) {
  f();  // warm-up
  const auto t0 = Clock::now();
  int calls = 0;
  double elapsed = 0;
  do {
    f();
    ++calls;
    elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
  } while (elapsed < seconds);
  return calls * per_call / elapsed;
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 10;
  set_threads(argc > 2 ? std::atoi(argv[2]) : 0);
  std::printf("LibTorch %s, %d threads, %.0f s per figure\n", TORCH_VERSION,
              torch::get_num_threads(), seconds);
  std::printf("%-6s %10s %5s %14s %14s %14s %14s %8s\n", "preset", "params", "batch", "train img/s",
              "infer img/s", "36 plain ms", "36 shared ms", "ratio");
  for (const char* preset : {"lite", "paper"}) {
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
        const auto loss = torch::nn::functional::cross_entropy(net->forward(depth, e, s), label);
        opt.zero_grad();
        loss.backward();
        opt.step();
      });
      net->eval();
      const double infer = rate(seconds, batch, [&] {
        torch::NoGradGuard ng;
        net->forward(depth, e, s);
      });
      double plain_ms = 0, shared_ms = 0;
      if (batch == 1) {  // 36 candidates of one scene
        const auto d1 = torch::randn({1, 3, h, w});
        const auto e36 = (torch::rand({36, 1, h, w}) > 0.8).to(torch::kFloat32);
        const auto s36 = (torch::rand({36, 1, h, w}) > 0.8).to(torch::kFloat32);
        plain_ms =
            1000 / rate(seconds, 1, [&] {
              torch::NoGradGuard ng;
              for (int i = 0; i < 36; ++i)
                torch::softmax(net->forward(d1, e36[i].unsqueeze(0), s36[i].unsqueeze(0)), 1);
            });
        shared_ms = 1000 / rate(seconds, 1, [&] { score_candidates(net, d1, e36, s36, 12); });
        std::printf("%-6s %10lld %5d %14.1f %14.1f %14.1f %14.1f %8.2f\n", preset,
                    static_cast<long long>(parameter_count(*net)), batch, train, infer, plain_ms,
                    shared_ms, plain_ms / shared_ms);
      } else {
        std::printf("%-6s %10lld %5d %14.1f %14.1f %14s %14s %8s\n", preset,
                    static_cast<long long>(parameter_count(*net)), batch, train, infer, "-", "-",
                    "-");
      }
      std::fflush(stdout);
    }
  }
  return 0;
}
