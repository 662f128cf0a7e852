#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <optional>

#include "cli/commands.hpp"
#include "common/error.hpp"
#include "dataset/generator.hpp"
#include "dataset/segdata.hpp"
#include "dataset/shard.hpp"

namespace shelfpick::cli {

namespace {

// Set by SIGINT/SIGTERM: finish the scenes in progress, commit them, and stop cleanly.
// (A signal handler can only reach state with static storage; this flag is the only such.)
std::atomic<bool> g_stop_requested{false};
extern "C" void on_stop_signal(int) { g_stop_requested = true; }

std::string duration(double s) {
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%dh%02dm", int(s / 3600), int(s / 60) % 60);
  else if (s >= 60)
    std::snprintf(buf, sizeof buf, "%dm%02ds", int(s / 60), int(s) % 60);
  else
    std::snprintf(buf, sizeof buf, "%.1fs", s);
  return buf;
}

struct GenerateArgs {
  SettingsOptions settings;
  std::string objects, out, noise;
  int scenes = 10, workers = 0, num_objects = 0, min_objects = -1;
  std::string shard = "0";
  std::optional<int> num_shards;
  int samples_per_scene = -1;
  double random_sets = -1;
  std::string style;
  std::uint64_t seed = 1;
  bool quiet = false;
};

int run_generate(GenerateArgs& a) {
  GeneratorConfig c = a.settings.load("generate", all_settings_sections());
  c.objects = load_object_set(a.objects);
  c.scenes = a.scenes;
  c.seed = a.seed;
  const ShardChoice shard = choose_shard(a.shard, a.num_shards, [](const char* name) {
    return static_cast<const char*>(std::getenv(name));
  });
  c.shard = shard.shard;
  c.num_shards = shard.num_shards;
  if (a.num_objects > 0) c.pile.num_objects = a.num_objects;
  if (a.min_objects >= 0) c.pile.min_objects = a.min_objects;
  if (!a.style.empty()) c.pile.style = a.style;
  if (a.samples_per_scene >= 0) c.samples_per_scene = a.samples_per_scene;
  if (a.random_sets >= 0) c.random_set_probability = a.random_sets;
  if (!a.noise.empty()) c.noise = parse_noise(a.noise, "--noise");

  GenerateOptions opt;
  opt.workers = a.workers;
  opt.stop = &g_stop_requested;
  const bool tty = isatty(STDERR_FILENO) && !a.quiet;
  if (tty) {
    opt.progress = [](const GenerateProgress& p) {
      const double rate = p.elapsed_s > 0 ? p.samples / p.elapsed_s : 0;
      const double per_scene = p.samples > 0 ? p.elapsed_s / p.done : 0;
      std::fprintf(stderr, "\r  scenes %d/%d  samples %d  %.1f samples/s  ETA %s   ", p.done,
                   p.total, p.samples, rate, duration(per_scene * (p.total - p.done)).c_str());
      std::fflush(stderr);
    };
  }
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  const GenerateSummary s = generate_dataset(c, a.out, opt);
  if (tty) std::fprintf(stderr, "\n");

  const long long labelled = s.samples - s.blocked;
  const double free_frac = labelled > 0 ? double(s.collapse_free) / labelled : 0;
  if (s.scenes_new == 0 && s.complete)
    std::printf("nothing to do: the dataset is complete (%d of %d scenes)\n", s.scenes,
                s.scenes_total);
  std::printf("dataset      %s\n", s.folder.string().c_str());
  const std::string count =
      c.pile.min_objects > 0 && c.pile.min_objects < c.pile.num_objects
          ? std::to_string(c.pile.min_objects) + "-" + std::to_string(c.pile.num_objects)
          : std::to_string(c.pile.num_objects);
  std::printf("object set   %s, %s objects per pile (style %s), seed %llu, shard %d/%d\n",
              c.objects.name.c_str(), count.c_str(), c.pile.style.c_str(),
              (unsigned long long)c.seed, c.shard, c.num_shards);
  std::printf("scenes       %d of %d (%d new, %d from an earlier run)\n", s.scenes, s.scenes_total,
              s.scenes_new, s.scenes_before);
  std::printf("samples      %lld (collapse-free %.1f%% of %lld labelled; %lld blocked)\n",
              s.samples, 100 * free_frac, labelled, s.blocked);
  std::printf("rejected     %lld piles (%lld left the shelf, %lld never at rest)\n",
              s.rejected_left + s.rejected_unsettled, s.rejected_left, s.rejected_unsettled);
  std::printf("unstable     %lld extractions dropped (%lld phantom contacts removed)\n", s.unstable,
              s.phantom_contacts);
  std::printf("wall time    %s, %.1f samples/s\n", duration(s.wall_s).c_str(),
              s.wall_s > 0 ? s.samples_new / s.wall_s : 0.0);
  std::printf("files        %s/manifest.jsonl, %s/scenes.jsonl, %s/scenes/\n",
              s.folder.string().c_str(), s.folder.string().c_str(), s.folder.string().c_str());
  if (!s.complete) {
    std::printf("stopped before the end: run the same command again to continue\n");
    return 3;
  }
  return 0;
}

struct SegDataArgs {
  std::string config, out;
  int piles = 3000, views = -1, workers = 0;
  std::string shard = "0";
  std::optional<int> num_shards;
  std::uint64_t seed = 1;
  bool quiet = false;
};

int run_segdata(SegDataArgs& a) {
  SegDataConfig c = default_segdata_config(SHELFPICK_SOURCE_DIR);
  if (!a.config.empty()) apply_segdata_settings(c, read_json_file(a.config), a.config);
  c.piles = a.piles;
  c.seed = a.seed;
  if (a.views > 0) c.views = a.views;
  const ShardChoice shard = choose_shard(a.shard, a.num_shards, [](const char* name) {
    return static_cast<const char*>(std::getenv(name));
  });
  c.shard = shard.shard;
  c.num_shards = shard.num_shards;
  SegDataOptions opt;
  opt.workers = a.workers;
  opt.stop = &g_stop_requested;
  const bool tty = isatty(STDERR_FILENO) && !a.quiet;
  if (tty) {
    opt.progress = [](int done, int total, double elapsed_s) {
      std::fprintf(stderr, "\r  piles %d/%d  %.1f s   ", done, total, elapsed_s);
      std::fflush(stderr);
    };
  }
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  const SegDataSummary s = generate_segdata(c, a.out, opt);
  if (tty) std::fprintf(stderr, "\n");
  std::printf("dataset      %s (segmentation images)\n", a.out.c_str());
  std::printf("piles        %d of %d (%d new, %d from an earlier run), shard %d/%d, seed %llu\n",
              s.piles_before + s.piles_new, s.piles_total, s.piles_new, s.piles_before, c.shard,
              c.num_shards, (unsigned long long)c.seed);
  std::printf("images       %lld (%d per pile)\n", s.images, c.views);
  std::printf("wall time    %s, %.1f images/s\n", duration(s.wall_s).c_str(),
              s.wall_s > 0 ? s.piles_new * c.views / s.wall_s : 0.0);
  if (!s.complete) {
    std::printf("stopped before the end: run the same command again to continue\n");
    return 3;
  }
  return 0;
}

}  // namespace

Command add_generate(CLI::App& root) {
  auto a = std::make_shared<GenerateArgs>();
  CLI::App* app = root.add_subcommand("generate", "generate a labelled dataset of extractions");
  app->add_option("--objects", a->objects, "object-set JSON (configs/objects/*.json)")->required();
  app->add_option("--out", a->out, "output folder (created; an existing one is resumed)")
      ->required();
  app->add_option("--scenes", a->scenes, "number of scenes (piles)")->check(at_least(1));
  app->add_option("--seed", a->seed, "random seed");
  app->add_option("--workers", a->workers, "worker threads (default: all cores)")
      ->check(at_least(0));
  app->add_option("--shard", a->shard,
                  "this job's shard index K (0-based), or auto: from a SLURM job array "
                  "(SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT)");
  app->add_option("--num-shards", a->num_shards, "number of shards N (1; auto: the array size)")
      ->check(at_least(1));
  app->add_option("--num-objects", a->num_objects, "objects per pile, or the most (default 6)")
      ->check(at_least(1));
  app->add_option("--min-objects", a->min_objects,
                  "fewest objects per pile: counts drawn in [min, --num-objects] (0: exactly)")
      ->check(at_least(0));
  app->add_option("--pile-style", a->style,
                  "flat, spread, upright, leaning, books or mixed (docs/piles.md)");
  app->add_option("--samples-per-scene", a->samples_per_scene,
                  "candidates simulated per pile, one without support among them (0 = all)")
      ->check(at_least(0));
  app->add_option("--random-sets", a->random_sets,
                  "probability that a pile draws a random box set of its own (2-5 types, "
                  "sides 60-160 x 60-170 x 15-60 mm) instead of --objects (0)")
      ->check(CLI::Range(0.0, 1.0));
  app->add_option(
      "--noise", a->noise,
      "also write depth_noisy.png: none, default or gaussian=MM,dropout=P,scale=S,edge=PX");
  app->add_flag("--quiet", a->quiet, "no progress line");
  a->settings.add(*app, all_settings_sections());
  return {app, [a] { return run_generate(*a); }};
}

Command add_segdata(CLI::App& root) {
  auto a = std::make_shared<SegDataArgs>();
  CLI::App* app = root.add_subcommand(
      "segdata",
      "generate training images for the learned segmenter (settled piles, random cameras)");
  app->add_option("--out", a->out, "output folder (created; an existing one is resumed)")
      ->required();
  app->add_option("--config", a->config,
                  "settings JSON (docs/segmenter.md: sets, styles, camera and sensor ranges)");
  app->add_option("--piles", a->piles, "number of piles (3000)")->check(at_least(1));
  app->add_option("--views", a->views, "images per pile (10)")->check(at_least(1));
  app->add_option("--seed", a->seed, "random seed");
  app->add_option("--workers", a->workers, "worker threads (default: all cores)")
      ->check(at_least(0));
  app->add_option("--shard", a->shard, "this job's shard index K (0-based), or auto (SLURM)");
  app->add_option("--num-shards", a->num_shards, "number of shards N (1)")->check(at_least(1));
  app->add_flag("--quiet", a->quiet, "no progress line");
  return {app, [a] { return run_segdata(*a); }};
}

}  // namespace shelfpick::cli
