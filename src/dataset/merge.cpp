#include "dataset/merge.hpp"

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "dataset/reader.hpp"

namespace shelfpick {
namespace fs = std::filesystem;

long long merge_datasets(const std::vector<fs::path>& shards, const fs::path& out) {
  if (shards.empty()) throw Error("merge: no shard folders given");
  std::vector<Dataset> sets;
  for (const auto& s : shards) sets.emplace_back(s);
  Json common = sets[0].config();
  const int n = common.value("num_shards", 0);
  common.erase("shard");
  common.erase("num_shards");
  std::vector<const Dataset*> by_shard(static_cast<std::size_t>(std::max(n, 0)), nullptr);
  if (static_cast<int>(sets.size()) != n)
    throw Error("merge: the shards were made with --num-shards " + std::to_string(n) + " but " +
                std::to_string(sets.size()) + " folders were given");
  for (const Dataset& d : sets) {
    Json c = d.config();
    const int k = c.value("shard", -1);
    c.erase("shard");
    c.erase("num_shards");
    if (c != common || d.config().value("num_shards", 0) != n)
      throw Error("merge: " + d.folder().string() + " was made with a different config than " +
                  sets[0].folder().string());
    if (k < 0 || k >= n || by_shard[k])
      throw Error("merge: " + d.folder().string() + " repeats shard " + std::to_string(k));
    const long long scenes = common.value("scenes", 0);
    const long long expected = scenes * (k + 1) / n - scenes * k / n;
    if (static_cast<long long>(d.scenes().size()) != expected)
      throw Error("merge: " + d.folder().string() + " is incomplete (" +
                  std::to_string(d.scenes().size()) + " of " + std::to_string(expected) +
                  " scenes); run its generate command again to finish it");
    by_shard[k] = &d;
  }
  std::error_code ec;
  if (fs::exists(out) && !(fs::is_directory(out) && fs::is_empty(out)))
    throw Error(out.string() + ": output folder exists and is not empty");
  create_folder(out);

  std::string manifest, scenes;
  long long samples = 0;
  for (const Dataset* d : by_shard) {
    for (const SceneRecord& s : d->scenes()) {
      fs::create_directories(out / s.folder, ec);
      if (ec) throw Error((out / s.folder).string() + ": cannot create folder");
      for (const std::string& f : d->store().files_in(s.folder))
        d->store().copy_to(s.folder + "/" + f, out / s.folder / f);
    }
    // The lines are copied as they are (re-serialising could change the last digit of a number).
    scenes += d->store().read("scenes.jsonl");
    manifest += d->store().read("manifest.jsonl");
    samples += static_cast<long long>(d->size());
  }
  Json config = common;
  config["shard"] = 0;
  config["num_shards"] = 1;
  write_file_atomic(out / "manifest.jsonl", manifest);
  write_file_atomic(out / "scenes.jsonl", scenes);
  write_file_atomic(out / "dataset.json", config.dump(2) + "\n");
  return samples;
}

}  // namespace shelfpick
