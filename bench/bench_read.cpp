// Benchmark of dataset reading, loose files against one packed tar (issue 21): opening (the
// manifest and every path checked), raw bytes of every file, and whole scenes decoded as
// training reads them (depth + instance PNG + scene JSON), in scenes/s and MB/s.
// Usage: shelfpick_bench_read DATASET_FOLDER [passes=3] [--cold]
// --cold drops the page cache before each pass (root only: writes /proc/sys/vm/drop_caches),
// the case of a cluster filesystem or a disk that has not seen the files yet.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "common/error.hpp"
#include "dataset/reader.hpp"
#include "dataset/store.hpp"

using namespace shelfpick;
namespace fs = std::filesystem;

namespace {
double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

bool drop_caches() {
  std::ofstream f("/proc/sys/vm/drop_caches");
  if (!f) return false;
  ::sync();
  f << "3\n";
  return static_cast<bool>(f);
}
}  // namespace

int main(int argc, char** argv) try {
  if (argc < 2) {
    std::fprintf(stderr, "usage: shelfpick_bench_read DATASET_FOLDER [passes=3] [--cold]\n");
    return 2;
  }
  const fs::path folder = argv[1];
  int passes = 3;
  bool cold = false;
  for (int i = 2; i < argc; ++i) {
    if (std::string(argv[i]) == "--cold")
      cold = true;
    else
      passes = std::max(1, std::atoi(argv[i]));
  }
  const fs::path tar = fs::temp_directory_path() / "shelfpick_bench_read.tar";
  fs::remove(tar);
  auto t0 = std::chrono::steady_clock::now();
  const long long files = pack_dataset(folder, tar);
  std::printf("read benchmark: %s, %lld files, %.1f MB packed in %.2f s; %d passes, %s cache\n",
              folder.string().c_str(), files, fs::file_size(tar) / 1e6, seconds_since(t0), passes,
              cold ? "cold (dropped before each pass)" : "warm");
  if (cold && !drop_caches()) {
    std::fprintf(stderr, "--cold needs root (cannot write /proc/sys/vm/drop_caches)\n");
    return 1;
  }
  for (const fs::path& where : {folder, tar}) {
    double open_s = 0, raw_s = 0, scene_s = 0, bytes = 0, read_files = 0;
    std::size_t scenes = 0, samples = 0;
    for (int p = 0; p < passes; ++p) {
      if (cold) drop_caches();
      t0 = std::chrono::steady_clock::now();
      const Dataset d(where);
      open_s += seconds_since(t0);
      scenes = d.scenes().size();
      samples = d.size();
      if (cold) drop_caches();
      t0 = std::chrono::steady_clock::now();
      bytes = 0;
      read_files = 0;
      for (const auto& s : d.scenes())
        for (const std::string& f : d.store().files_in(s.folder)) {
          bytes += static_cast<double>(d.store().read(s.folder + "/" + f).size());
          ++read_files;
        }
      raw_s += seconds_since(t0);
      if (cold) drop_caches();
      t0 = std::chrono::steady_clock::now();
      for (std::size_t i = 0; i < scenes; ++i) d.scene(i);
      scene_s += seconds_since(t0);
    }
    std::printf(
        "  %-6s open %7.1f ms (%zu samples) | raw %7.1f MB/s %8.0f files/s | decoded %7.0f "
        "scenes/s\n",
        where == tar ? "packed" : "loose", 1000 * open_s / passes, samples,
        bytes / 1e6 / (raw_s / passes), read_files / (raw_s / passes), scenes / (scene_s / passes));
  }
  fs::remove(tar);
  return 0;
} catch (const Error& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return 1;
}
