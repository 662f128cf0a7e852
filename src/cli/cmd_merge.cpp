#include <cstdio>
#include <memory>

#include "cli/commands.hpp"
#include "dataset/merge.hpp"

namespace shelfpick::cli {

Command add_merge(CLI::App& root) {
  struct Args {
    std::string out;
    std::vector<std::string> shards;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand("merge", "join the shard folders of one dataset");
  app->add_option("--out", a->out, "output folder (new or empty)")->required();
  app->add_option("shards", a->shards, "shard folders (all N of them)")->required();
  return {app, [a] {
            std::vector<std::filesystem::path> shards(a->shards.begin(), a->shards.end());
            const long long n = merge_datasets(shards, a->out);
            std::printf("merged %zu shards, %lld samples into %s\n", shards.size(), n,
                        a->out.c_str());
            return 0;
          }};
}

}  // namespace shelfpick::cli
