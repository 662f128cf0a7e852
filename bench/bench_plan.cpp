// Benchmark of the planner: per-stage milliseconds over generator scenes (6 and 10 objects),
// with the shared encoder and with one plain forward pass per candidate.
// Usage: shelfpick_bench_plan [model (default: the shipped lite-various)] [scenes per size (10)]
//                             [threads (default all)]
#include <cstdio>
#include <cstdlib>
#include <string>

#include "camera/camera.hpp"
#include "model/input.hpp"
#include "planner/planner.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"

using namespace shelfpick;

int main(int argc, char** argv) {
  const std::string model = argc > 1 && argv[1][0] ? argv[1] : SHELFPICK_DEFAULT_MODEL;
  const int scenes = argc > 2 ? std::atoi(argv[2]) : 10;
  model::set_threads(argc > 3 ? std::atoi(argv[3]) : 0);
  const ObjectSet set =
      load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json");
  std::printf(
      "model %s, %d threads, %d scenes per size (various, boxes up to 100 mm from the "
      "back wall)\n",
      model.c_str(), torch::get_num_threads(), scenes);
  std::printf("%-8s %7s %6s %11s %11s %11s %11s %11s\n", "objects", "scorer", "cands", "segment",
              "encode", "score", "total", "ms/cand");
  for (int objects : {6, 10}) {
    PileConfig p;
    p.num_objects = objects;
    p.depth_spread = 0.1;  // 10 boxes need room in depth (configs/piles/spread-100mm.json)
    std::vector<planner::PlanInput> inputs;
    for (int i = 0; i < scenes; ++i) {
      const Scene scene = sim::make_pile(set, Shelf{}, Material{}, p, PhysicsSettings{},
                                         sim::PileSettleConfig{}, 5000 + i)
                              .scene;
      planner::PlanInput in;
      in.depth = render(scene, in.camera).depth;
      inputs.push_back(in);
    }
    for (bool shared : {true, false}) {
      planner::PlannerConfig pc;
      pc.keep_probabilities = false;
      planner::Planner planner(planner::network_scorer(model, "cpu", 16, shared), pc);
      planner.plan(inputs[0]);  // warm-up
      planner::Timing sum;
      double candidates = 0;
      for (const auto& in : inputs) {
        const planner::Plan plan = planner.plan(in);
        sum.segmentation += plan.timing.segmentation, sum.encoding += plan.timing.encoding;
        sum.scoring += plan.timing.scoring, sum.total += plan.timing.total;
        candidates += plan.candidates.size();
      }
      const double n = inputs.size();
      std::printf("%-8d %7s %6.1f %11.1f %11.1f %11.1f %11.1f %11.2f\n", objects,
                  shared ? "shared" : "plain", candidates / n, sum.segmentation / n,
                  sum.encoding / n, sum.scoring / n, sum.total / n,
                  (sum.encoding + sum.scoring) / candidates);
    }
  }
  return 0;
}
