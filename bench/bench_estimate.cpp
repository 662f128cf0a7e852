// The scene estimate against the truth (issue 32): fresh piles of every style, both object
// sets, the default depth noise; boxes estimated from the true instance mask and from the
// planner's own segmentation, with the object set known (plan --objects) and unknown. Per cell
// the medians of the centre, yaw, tilt and extent errors over the visible boxes matched to a
// true object and at least half visible (against a render of the box alone; the others are
// counted as hidden), and the mean depth IoU of the estimate's render against the observation.
// Usage: shelfpick_bench_estimate [piles per cell (10)] [first seed (9100000)] [known|unknown]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "perception/box_estimate.hpp"
#include "planner/planner.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "trial/zero_scorer.hpp"

using namespace shelfpick;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const int piles = argc > 1 ? std::atoi(argv[1]) : 10;
  const std::uint64_t seed0 = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 9100000;
  const bool known = !(argc > 3 && std::string(argv[3]) == "unknown");
  const NoiseModel noise = parse_noise("default", "noise");
  planner::PlannerConfig pc;
  pc.keep_probabilities = false;
  pc.score_infeasible = false;
  pc.segmenter.threads = 1;
  const planner::Planner planner(trial::zero_scorer(), pc);
  std::printf("%d piles per cell (seeds %llu..), default depth noise, object set %s\n", piles,
              static_cast<unsigned long long>(seed0), known ? "known" : "unknown");
  std::printf("%-8s %-8s %-5s | %5s %6s %9s %7s %7s %9s %9s %6s %6s\n", "set", "style", "mask",
              "boxes", "hidden", "centre mm", "yaw deg", "tilt", "extent mm", "depth mm", "IoU",
              "ms");
  std::uint64_t seed = seed0;
  for (const char* set_name : {"various", "same"}) {
    const ObjectSet set = load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/" +
                                          set_name + ".json");
    perception::BoxEstimateConfig ec;
    if (known)
      for (const BoxType& b : set.boxes) ec.box_sizes.push_back(b.size);
    for (const char* style : {"flat", "spread", "upright", "leaning", "books", "mixed"}) {
      PileConfig p;
      p.style = style;
      p.num_objects = std::string(style) == "spread" ? 10 : 6;
      std::vector<double> centre[2], yaw[2], tilt[2], extent[2], depth[2], iou[2], ms[2];
      int hidden[2] = {0, 0};
      for (int i = 0; i < piles; ++i, ++seed) {
        Scene scene;
        try {
          scene = sim::make_pile(set, Shelf{}, Material{}, p, PhysicsSettings{},
                                 sim::PileSettleConfig{}, seed)
                      .scene;
        } catch (const Error&) {
          continue;
        }
        const CameraConfig camera;
        const Observation obs = render(scene, camera);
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
            const planner::Plan plan = planner.plan(use);
            const perception::SceneEstimate est =
                perception::estimate_scene(plan.segments, in.depth, camera, Shelf{}, ec);
            // Visible boxes: at least half of what the camera would see of the box alone.
            const std::vector<int> seen = visible_pixels(obs.instance, int(scene.objects.size()));
            for (const auto& e :
                 perception::estimate_errors(est, scene, plan.segments, obs.instance)) {
              Scene alone = scene;
              alone.objects = {scene.objects[std::size_t(e.object)]};
              const int full = visible_pixels(render(alone, camera).instance, 1)[0];
              if (2 * seen[std::size_t(e.object)] < full) {
                ++hidden[mask];
                continue;
              }
              centre[mask].push_back(e.centre_mm);
              yaw[mask].push_back(e.yaw_deg);
              tilt[mask].push_back(e.tilt_deg);
              extent[mask].push_back(e.extent_mm);
              depth[mask].push_back(e.depth_extent_mm);
            }
            cv::Mat objects = cv::Mat::zeros(in.depth.size(), CV_8UC1);
            for (const auto& s : plan.segments) objects.setTo(255, s.mask);
            iou[mask].push_back(
                perception::depth_iou(in.depth, objects, render(est.scene, camera)));
            ms[mask].push_back(est.ms);
          } catch (const Error&) {
          }
        }
      }
      for (int mask = 0; mask < 2; ++mask) {
        double iou_mean = 0;
        for (double v : iou[mask]) iou_mean += v / std::max<std::size_t>(1, iou[mask].size());
        std::printf("%-8s %-8s %-5s | %5zu %6d %9.1f %7.1f %7.1f %9.1f %9.1f %6.3f %6.1f\n",
                    set_name, style, mask ? "own" : "true", centre[mask].size(), hidden[mask],
                    median(centre[mask]), median(yaw[mask]), median(tilt[mask]),
                    median(extent[mask]), median(depth[mask]), iou_mean, median(ms[mask]));
      }
    }
  }
  return 0;
}
