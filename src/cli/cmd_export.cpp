#include <cstdio>
#include <memory>

#include "cli/commands.hpp"
#include "dataset/export.hpp"

namespace shelfpick::cli {

Command add_export(CLI::App& root) {
  struct Args {
    std::string data, out;
    std::size_t first = 0, count = 20;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app =
      root.add_subcommand("export", "write per-sample images (depth, masks, label, preview)");
  app->add_option("--data", a->data, "dataset folder")->required();
  app->add_option("--out", a->out, "output folder")->required();
  app->add_option("--first", a->first, "first sample index");
  app->add_option("--count", a->count, "number of samples")->check(at_least(1));
  return {app, [a] {
            const Dataset data(a->data);
            const std::size_t n = export_samples(data, a->out, a->first, a->count);
            std::printf("exported %zu samples to %s\n", n, a->out.c_str());
            return 0;
          }};
}

}  // namespace shelfpick::cli
