// The planner's feasibility against the simulator's truth (issue 31): precision and recall of
// "feasible" (the tools reach, sim::tool_access, and the held support is not in the pull path)
// on fresh piles of every style, both object sets, with the true instance mask and with the
// planner's own segmentation of the noisy depth; then which rule decided wrongly.
// Usage: shelfpick_bench_feasibility [piles per cell (10)] [first seed (7000000)] [-v: print
//        every disagreement, or -] [planner settings JSON (plan --config)]
#include <cstdio>
#include <cstdlib>
#include <string>

#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/config.hpp"
#include "planner/plan_config.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "trial/feasibility_audit.hpp"
#include "trial/zero_scorer.hpp"

using namespace shelfpick;

namespace {

std::string pct(double x) {
  char b[16];
  std::snprintf(b, sizeof b, "%.1f", 100 * x);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  const int piles = argc > 1 ? std::atoi(argv[1]) : 10;
  const std::uint64_t seed0 = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 7000000;
  const bool verbose = argc > 3 && std::string(argv[3]) == "-v";  // every disagreement
  const std::string settings = argc > 4 ? argv[4] : "";           // planner settings JSON
  const NoiseModel noise = parse_noise("default", "noise");
  const sim::ExtractionConfig extraction;
  planner::PlannerConfig pc;
  if (!settings.empty()) pc = planner::planner_config_from_file(settings);
  pc.keep_probabilities = false;
  pc.score_infeasible = false;
  pc.segmenter.threads = 1;
  // Feasibility needs no network: every candidate gets p_C = 0.
  const planner::Planner planner(trial::zero_scorer(), pc);
  std::printf("%d piles per cell (seeds %llu..), default depth noise; cup %.0f mm, rod %.0f mm\n",
              piles, static_cast<unsigned long long>(seed0), pc.feasibility.suction_diameter * 1000,
              pc.feasibility.rod_diameter * 1000);
  std::printf("%-9s %-8s %3s | %6s %6s %6s %5s | %6s %6s %6s %5s\n", "set", "style", "n", "cands",
              "prec", "recall", "unmap", "cands", "prec", "recall", "unmap");
  std::printf("%-22s | %-27s | %-27s\n", "", "true mask", "own segmentation");
  trial::FeasibilityAudit all[2];
  std::uint64_t seed = seed0;
  for (const char* set_name : {"various", "same"}) {
    const ObjectSet set = load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/" +
                                          set_name + ".json");
    for (const char* style : {"flat", "spread", "upright", "leaning", "books", "mixed"}) {
      PileConfig p;
      p.style = style;
      p.num_objects = std::string(style) == "spread" ? 10 : 6;
      trial::FeasibilityAudit cell[2];
      for (int i = 0; i < piles; ++i, ++seed) {
        Scene scene;
        try {
          scene = sim::make_pile(set, Shelf{}, Material{}, p, PhysicsSettings{},
                                 sim::PileSettleConfig{}, seed)
                      .scene;
        } catch (const Error&) {
          continue;  // a pile that could not be made
        }
        const CameraConfig camera;
        Observation obs = render(scene, camera);
        Rng rng(derive_seed(seed, 0x6e6f697365ULL));  // "noise", as the trials
        planner::PlanInput in;
        in.camera = camera;
        in.depth = apply_noise(obs.depth, noise, rng);
        for (int mask = 0; mask < 2; ++mask) {
          planner::PlanInput use = in;
          if (mask == 0) {
            use.instance = obs.instance.clone();
            use.instance.setTo(0, obs.instance == kInstanceShelf);
          }
          try {
            const trial::FeasibilityAudit a =
                trial::audit_plan(planner.plan(use), scene, obs, extraction);
            if (verbose)
              for (const auto& d : a.disagreements)
                std::printf("  %s %s seed %llu %s: %s\n", set_name, style,
                            static_cast<unsigned long long>(seed), mask ? "seg" : "mask",
                            d.c_str());
            cell[mask].add(a);
          } catch (const Error&) {
          }
        }
      }
      std::printf("%-9s %-8s %3d | %6d %6s %6s %5d | %6d %6s %6s %5d\n", set_name, style,
                  p.num_objects, cell[0].candidates, pct(cell[0].precision()).c_str(),
                  pct(cell[0].recall()).c_str(), cell[0].unmapped, cell[1].candidates,
                  pct(cell[1].precision()).c_str(), pct(cell[1].recall()).c_str(),
                  cell[1].unmapped);
      all[0].add(cell[0]), all[1].add(cell[1]);
    }
  }
  for (int mask = 0; mask < 2; ++mask) {
    const trial::FeasibilityAudit& a = all[mask];
    std::printf(
        "\n%s: %d candidates, precision %s %% (%d of %d feasible by the rules are truly "
        "feasible), recall %s %% (%d of %d truly feasible found)\n",
        mask == 0 ? "true mask" : "own segmentation", a.candidates, pct(a.precision()).c_str(),
        a.tp, a.tp + a.fp, pct(a.recall()).c_str(), a.tp, a.tp + a.fn);
    std::printf("  rule           rejected truly feasible / truly infeasible\n");
    for (const char* rule : {"cup", "cup path", "rod", "rod path", "workspace", "tool distance",
                             "pull path", "view", "other"}) {
      const auto w = a.rejected_wrongly.count(rule) ? a.rejected_wrongly.at(rule) : 0;
      const auto r = a.rejected_rightly.count(rule) ? a.rejected_rightly.at(rule) : 0;
      if (w || r) std::printf("  %-14s %6d / %d\n", rule, w, r);
    }
    std::printf("  let through    truly infeasible by:");
    for (const auto& [k, v] : a.passed_wrongly) std::printf("  %s %d", k.c_str(), v);
    std::printf("\n");
  }
  return 0;
}
