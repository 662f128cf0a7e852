#include <cstdio>
#include <memory>

#include "cli/commands.hpp"
#include "common/atomic_file.hpp"
#include "train/evaluate.hpp"

namespace shelfpick::cli {

Command add_evaluate(CLI::App& root) {
  struct Args {
    train::EvalConfig c;
    std::string model, data, out, json;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand("evaluate", "C-region precision, recall, IoU of a model");
  app->add_option("--model", a->model, "model file (best.model of a run)")->required();
  app->add_option("--data", a->data, "dataset folder")->required();
  app->add_option("--threshold", a->c.threshold, "predicted C: p_C > threshold (paper: 0.4)");
  app->add_option("--samples", a->c.samples, "random subset of this many samples (0 = all)");
  app->add_option("--seed", a->c.seed, "seed of the subset");
  app->add_option("--out", a->out, "folder for overlay images");
  app->add_option("--images", a->c.images, "number of overlay images (8)")->check(at_least(0));
  app->add_option("--json", a->json, "also write the result as JSON to this file");
  app->add_option("--device", a->c.device, "cpu, cuda or cuda:N");
  app->add_option("--threads", a->c.threads, "CPU threads (0 = all)");
  app->add_option("--precision", a->c.precision,
                  "auto (bf16 where the CPU has native bf16, or CUDA), fp32 or bf16");
  return {app, [a] {
            train::EvalConfig c = a->c;
            c.model = a->model, c.data = a->data, c.out = a->out;
            const train::EvalResult r = train::evaluate(c);
            std::printf("%s", train::format_table(r).c_str());
            if (!a->json.empty()) write_file_atomic(a->json, train::to_json(r, c).dump(2) + "\n");
            return 0;
          }};
}

}  // namespace shelfpick::cli
