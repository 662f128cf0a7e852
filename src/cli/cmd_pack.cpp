#include <unistd.h>

#include <cstdio>
#include <memory>
#include <optional>

#include "cli/commands.hpp"
#include "common/error.hpp"
#include "common/file_lock.hpp"
#include "dataset/reader.hpp"
#include "dataset/store.hpp"

namespace shelfpick::cli {
namespace fs = std::filesystem;

Command add_pack(CLI::App& root) {
  struct Args {
    std::string data, out;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand(
      "pack", "pack a dataset folder into one uncompressed tar file that every reader opens");
  app->add_option("--data", a->data, "dataset folder")->required();
  app->add_option("--out", a->out, "the packed file (e.g. shard0.tar; must not exist)")->required();
  return {app, [a] {
            const fs::path folder(a->data), out(a->out);
            if (!fs::is_directory(folder))
              throw Error(a->data + ": dataset folder does not exist (--data)");
            if (fs::exists(out)) throw Error(a->out + ": exists (--out names a new file)");
            std::error_code ec;
            const auto inside =
                fs::weakly_canonical(out, ec).lexically_relative(fs::weakly_canonical(folder, ec));
            if (!inside.empty() && *inside.begin() != "..")
              throw Error(a->out + ": inside the dataset folder (--out must be outside it)");
            // A generate run still writing the folder holds its lock: refuse rather than pack
            // half a dataset. (A read-only folder cannot be written by anyone: no lock needed.)
            std::optional<FolderLock> lock;
            if (::access(folder.c_str(), W_OK) == 0) lock.emplace(folder, "a generate or pack run");
            const Dataset data(folder);  // checked before it is packed
            const long long files = pack_dataset(folder, out);
            const Dataset packed(out);  // and read back
            if (packed.size() != data.size() || packed.scenes().size() != data.scenes().size())
              throw Error(a->out + ": the packed dataset does not read back as " + a->data);
            std::printf("packed %lld files (%zu scenes, %zu samples) of %s into %s (%.1f MB)\n",
                        files, data.scenes().size(), data.size(), a->data.c_str(), a->out.c_str(),
                        fs::file_size(out) / 1e6);
            return 0;
          }};
}

}  // namespace shelfpick::cli
