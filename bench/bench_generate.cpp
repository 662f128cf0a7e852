// Benchmark of the data generator: labelled samples per second with 1 and 2 workers on the
// `various` set, and MuJoCo's raw stepping speed on the same scenes, so the overhead beyond
// stepping is visible. Usage: shelfpick_bench_generate [scenes=12] [objects.json]
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>

#include "dataset/generator.hpp"
#include "dataset/reader.hpp"
#include "sim/world.hpp"

using namespace shelfpick;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  const int scenes = argc > 1 ? std::stoi(argv[1]) : 12;
  const std::string objects =
      argc > 2 ? argv[2] : std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json";
  GeneratorConfig c;
  c.objects = load_object_set(objects);
  c.scenes = scenes;
  c.seed = 1000;
  std::printf("generator benchmark: %d scenes of '%s', %d objects, %dx%d images\n", scenes,
              c.objects.name.c_str(), c.pile.num_objects, c.camera.intrinsics.width,
              c.camera.intrinsics.height);
  double steps_per_sample = 0;
  fs::path last;
  for (int workers : {1, 2}) {
    const fs::path dir = fs::temp_directory_path() / ("shelfpick_bench_" + std::to_string(workers));
    fs::remove_all(dir);
    GenerateOptions opt;
    opt.workers = workers;
    const GenerateSummary s = generate_dataset(c, dir, opt);
    steps_per_sample = double(s.steps_new) / s.samples_new;
    std::printf("  workers %d: %lld samples in %.2f s = %.1f samples/s (collapse-free %.1f%%)\n",
                workers, s.samples_new, s.wall_s, s.samples_new / s.wall_s,
                100.0 * s.collapse_free / s.samples);
    if (last.empty())
      last = dir;
    else
      fs::remove_all(dir);
  }
  // Raw stepping of the same settled scenes, one thread, no extraction logic.
  const Dataset data(last);
  long long steps = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (std::size_t i = 0; i < data.scenes().size(); ++i) {
    sim::World w(data.scene(i).scene, c.physics);
    w.step(500);
    steps += w.steps();
  }
  const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("  MuJoCo stepping (1 thread, settled scenes): %.0f steps/s\n", steps / t);
  std::printf(
      "  steps per sample (pile settling + extraction): %.0f -> stepping alone allows "
      "%.1f samples/s per thread\n",
      steps_per_sample, (steps / t) / steps_per_sample);
  fs::remove_all(last);
  return 0;
}
