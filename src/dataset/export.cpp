#include "dataset/export.hpp"

#include <cstdio>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "dataset/labels.hpp"

namespace shelfpick {
namespace fs = std::filesystem;

std::size_t export_samples(const Dataset& data, const fs::path& out, std::size_t first,
                           std::size_t count) {
  if (data.size() == 0) throw Error(data.folder().string() + ": the dataset has no samples");
  if (first >= data.size())
    throw Error("export: --first " + std::to_string(first) + " is beyond the last sample (" +
                std::to_string(data.size() - 1) + ")");
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec || !fs::is_directory(out)) throw Error(out.string() + ": cannot create output folder");
  const std::size_t last = std::min(data.size(), first + count);
  std::string index;
  for (std::size_t i = first; i < last; ++i) {
    const Sample s = data.sample(i);
    char stem[32];
    std::snprintf(stem, sizeof stem, "sample_%06zu", i);
    const std::string base = (out / stem).string();
    write_png_atomic(base + "_depth.png", s.depth);
    write_png_atomic(base + "_extract.png", s.extract_mask);
    write_png_atomic(base + "_support.png", s.support_mask);
    write_png_atomic(base + "_label.png", s.label);
    write_png_atomic(base + "_preview.png", label_preview(s.depth, s.label));
    Json line = to_json(s.record);
    line["index"] = i;
    line["files"] = {{"depth", std::string(stem) + "_depth.png"},
                     {"extract", std::string(stem) + "_extract.png"},
                     {"support", std::string(stem) + "_support.png"},
                     {"label", std::string(stem) + "_label.png"},
                     {"preview", std::string(stem) + "_preview.png"}};
    index += line.dump() + "\n";
  }
  write_file_atomic(out / "export.jsonl", index);
  return last - first;
}

}  // namespace shelfpick
