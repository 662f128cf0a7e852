// The decision benchmark (issue 38): per cell, fresh piles are planned and every candidate is
// simulated on the true scene by the trials' judge (trial/decisions.hpp); the planner's choice
// is classified against that truth, with the true instance mask and with the planner's own
// segmentation, at depth noise none, default and twice the default, and through the real-sensor
// model (8-bit JPEG, labels, bands, seams, a pose drawn and estimated).
// Usage: shelfpick_bench_decisions [piles per cell (50)] [first seed (9400000)]
//        [model (models/default)] [planner settings JSON, or -] [cells: a regex, or -]
//        [workers (all cores)] [truth cache folder]
// The truth (every candidate simulated) does not depend on the model, the settings or the
// noise: with a cache folder it is written there once per (cell, seed) and read back by later
// runs (one JSON line per candidate: extract, support, verdict).
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>
#include <thread>

#include "camera/noise.hpp"
#include "camera/sensor.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "common/rng.hpp"
#include "dataset/config.hpp"
#include "model/input.hpp"
#include "model/precision.hpp"
#include "perception/input.hpp"
#include "planner/plan_config.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "trial/decisions.hpp"

using namespace shelfpick;

namespace {

struct Cell {
  std::string name, set, style;
  int count = 5;
  double depth_spread = 0;
  bool target = false;
};

// The fourth "noise" is the real-sensor model (camera/sensor.hpp, as trial --sensor real): its
// 8-bit JPEG from a pose drawn per pile, planned with the intrinsics and range only.
const char* const kNoise[4] = {"none", "default", "gaussian=3,dropout=0.02,scale=0.006,edge=2",
                               "real sensor"};
const char* const kNoiseName[4] = {"none", "default", "2x default", "real"};
constexpr int kRows = 4;

std::string pct(int k, int n) {
  char b[24];
  if (n == 0) return "-";
  std::snprintf(b, sizeof b, "%.1f", 100.0 * k / n);
  return b;
}

std::string num(double x) {
  char b[24];
  if (!std::isfinite(x)) return "-";
  std::snprintf(b, sizeof b, "%.3f", x);
  return b;
}

}  // namespace

int main(int argc, char** argv) try {
  const int piles = argc > 1 ? std::atoi(argv[1]) : 50;
  const std::uint64_t seed0 = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 9400000;
  const std::string model =
      argc > 3 ? argv[3] : std::string(SHELFPICK_SOURCE_DIR) + "/models/default";
  const std::string settings = argc > 4 && std::string(argv[4]) != "-" ? argv[4] : "";
  const std::string cells_re = argc > 5 && std::string(argv[5]) != "-" ? argv[5] : "";
  const int workers = argc > 6
                          ? std::max(1, std::atoi(argv[6]))
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const std::filesystem::path cache = argc > 7 ? argv[7] : "";
  if (!cache.empty()) std::filesystem::create_directories(cache);
  const std::vector<Cell> cells = {
      {"5 same", "same", "flat", 5, 0, false},
      {"5 various", "various", "flat", 5, 0, false},
      {"5 novel", "novel", "flat", 5, 0, false},
      {"10 same (spread)", "same", "flat", 10, 0.1, false},
      {"5 various, target", "various", "flat", 5, 0, true},
      {"5 various spread", "various", "spread", 5, 0, false},
      {"5 various upright", "various", "upright", 5, 0, false},
      {"5 various leaning", "various", "leaning", 5, 0, false},
      {"5 various books", "various", "books", 5, 0, false},
      {"5 various mixed", "various", "mixed", 5, 0, false},
  };
  planner::PlannerConfig pc;
  if (!settings.empty()) pc = planner::planner_config_from_file(settings);
  pc.keep_probabilities = false;
  pc.segmenter.threads = 1;
  model::set_threads(1);  // parallelism is across piles
  const model::PrecisionChoice precision =
      model::choose_precision("auto", torch::Device(torch::kCPU));
  std::vector<std::unique_ptr<planner::Planner>> planners;
  for (int w = 0; w < workers; ++w)
    planners.push_back(std::make_unique<planner::Planner>(
        planner::network_scorer(model, "cpu", 16, true, precision.precision), pc));
  std::printf("model %s, %d piles per cell (seeds %llu..), %d workers, %s; ranking %s\n",
              model.c_str(), piles, static_cast<unsigned long long>(seed0), workers,
              precision.reason.c_str(), pc.ranking.c_str());
  std::printf(
      "free: the choice is collapse-free, of the piles with a reachable free candidate; losses "
      "r/f/s: ranking, feasibility, segmentation;\nblk/unr: chosen actions blocked / "
      "unreachable (of all piles); AUC: the ranking score, free against not free\n\n");
  std::printf("%-19s %-5s %-10s | %5s %5s %6s %9s %5s %7s %5s | %6s %6s\n", "cell", "mask", "noise",
              "piles", "w/free", "free %", "r/f/s", "none", "blk/unr", "noact", "AUC", "AUCfea");
  for (const Cell& cell : cells) {
    if (!cells_re.empty() && !std::regex_search(cell.name, std::regex(cells_re))) continue;
    trial::TrialConfig tc;
    tc.world.objects = load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/" +
                                       cell.set + ".json");
    tc.world.pile.num_objects = cell.count;
    tc.world.pile.style = cell.style;
    tc.world.pile.depth_spread = cell.depth_spread;
    validate(tc.world);
    tc.mode = cell.target ? planner::Mode::kTarget : planner::Mode::kSafest;
    planner::PlannerConfig cpc = pc;
    trial::use_planner_tools(tc, cpc);
    trial::use_trial_world(cpc, tc);
    const GeneratorConfig& w = tc.world;
    std::vector<trial::DecisionResult> results(static_cast<std::size_t>(piles) * 2 * kRows);
    std::vector<char> made(piles, 0);
    std::atomic<int> next{0};
    auto work = [&](int worker) {
      for (int i; (i = next++) < piles;) {
        const std::uint64_t seed = seed0 + static_cast<std::uint64_t>(i);
        Scene scene;
        try {  // the trials' pile, observation and target (trial/trial.cpp, run_trial)
          scene = sim::make_pile(w.objects, w.shelf, w.material, w.pile, w.physics, w.settle, seed)
                      .scene;
        } catch (const Error&) {
          continue;
        }
        const Observation obs = render(scene, w.camera);
        const std::vector<int> visible = trial::visible_objects(
            obs, static_cast<int>(scene.objects.size()), w.min_visible_fraction);
        if (visible.empty()) continue;
        std::optional<int> target;
        if (cell.target) {
          Rng rng(derive_seed(seed, 0x746172676574ULL));  // "target"
          target = visible[rng.below(visible.size())];
        }
        std::vector<trial::CandidateTruth> truth;
        std::string slug = cell.name;
        for (char& ch : slug)
          if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
        const std::filesystem::path file =
            cache.empty() ? std::filesystem::path()
                          : cache / (slug + "-" + std::to_string(seed) + ".jsonl");
        if (!file.empty() && std::filesystem::exists(file)) {
          std::ifstream in(file);
          for (std::string line; std::getline(in, line);) {
            const Json j = parse_json(line, file.string());
            truth.push_back({j.at("extract").get<int>(),
                             j.at("support").is_null()
                                 ? std::nullopt
                                 : std::optional<int>(j.at("support").get<int>()),
                             j.at("verdict").get<std::string>()});
          }
        } else {
          truth = trial::simulate_candidates(scene, target ? std::vector<int>{*target} : visible,
                                             visible, tc);
          if (!file.empty()) {
            std::string text;
            for (const auto& t : truth)
              text += Json{{"extract", t.extract},
                           {"support", t.support ? Json(*t.support) : Json(nullptr)},
                           {"verdict", t.verdict}}
                          .dump() +
                      "\n";
            write_file_atomic(file, text);
          }
        }
        made[i] = 1;
        for (int n = 0; n < kRows; ++n) {
          planner::PlanInput in;
          planner::PlannerConfig npc = cpc;
          Observation seen = obs;  // what maps segments to objects: the camera's own view
          if (n == 3) {            // as run_trial with --sensor real
            Rng rng(derive_seed(seed, 0x73656e736f72ULL));  // "sensor"
            const SensedImage image = sense(scene, RealSensorModel{}, rng);
            in.camera.intrinsics = image.camera.intrinsics;
            in.pose_known = false;
            in.depth = perception::decode_depth(image.encoded, image.range, image.camera.intrinsics,
                                                "sensor image");
            seen.instance = image.instance;
            npc.segmenter = perception::settings_for_8bit(npc.segmenter, image.range);
          } else {
            const NoiseModel noise = parse_noise(kNoise[n], "noise");
            Rng rng(derive_seed(seed, 0x6e6f697365ULL));  // "noise", as the trials
            in.camera = w.camera;
            in.depth = noise.enabled() ? apply_noise(obs.depth, noise, rng) : obs.depth;
          }
          if (target) in.target_pixel = trial::pixel_on_object(seen.instance, *target);
          for (int mask = 0; mask < 2; ++mask) {
            planner::PlanInput use = in;
            if (mask == 0) {
              use.instance = seen.instance.clone();
              use.instance.setTo(0, seen.instance == kInstanceShelf);
            }
            trial::DecisionResult r;
            try {
              r = trial::classify_decision(planners[worker]->plan(use, npc), seen, truth);
            } catch (const Error&) {  // no object found: no action
              for (const auto& t : truth) r.any_free = r.any_free || t.free();
              r.outcome = r.any_free ? "segmentation" : "no free candidate";
              r.chosen = "no action";
            }
            results[static_cast<std::size_t>(i) * 2 * kRows + n * 2 + mask] = r;
          }
        }
      }
    };
    std::vector<std::thread> pool;
    for (int k = 0; k < workers; ++k) pool.emplace_back(work, k);
    for (auto& t : pool) t.join();
    for (int mask = 0; mask < 2; ++mask)
      for (int n = 0; n < kRows; ++n) {
        trial::DecisionCell c;
        for (int i = 0; i < piles; ++i)
          if (made[i]) c.add(results[static_cast<std::size_t>(i) * 2 * kRows + n * 2 + mask]);
        const auto loss = [&](const char* k) { return c.losses.count(k) ? c.losses.at(k) : 0; };
        char rfs[32];
        std::snprintf(rfs, sizeof rfs, "%d/%d/%d", loss("ranking"), loss("feasibility"),
                      loss("segmentation"));
        char bu[32];
        std::snprintf(bu, sizeof bu, "%d/%d", c.chosen_blocked, c.chosen_unreachable);
        std::printf("%-19s %-5s %-10s | %5d %6d %6s %9s %5d %7s %5d | %6s %6s\n", cell.name.c_str(),
                    mask ? "own" : "true", kNoiseName[n], c.piles, c.with_free,
                    pct(c.free_chosen, c.with_free).c_str(), rfs, c.no_free, bu, c.no_action,
                    num(c.auc_all()).c_str(), num(c.auc_feasible()).c_str());
      }
    std::fflush(stdout);
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "shelfpick_bench_decisions: error: %s\n", e.what());
  return 1;
}
