// The scene estimate against the truth (issue 32): fresh piles of every style, both object
// sets, the default depth noise; boxes estimated from the true instance mask and from the
// planner's own segmentation, with the object set known (plan --objects) and unknown. Per cell
// the medians of the centre, yaw, tilt and extent errors over the visible boxes matched to a
// true object and at least half visible (against a render of the box alone; the others are
// counted as hidden), and the mean depth IoU of the estimate's render against the observation.
// With `rest` (issue 39), the estimate at rest instead: per cell the motion of the visible boxes
// (median / p95, mm) when the estimate settles freely for 0.5 s (issue 32's verification), on
// its way to rest under the held settling (planner verify "held"), and when the estimate at rest
// is released again for 0.5 s (at rest: ~0); the estimates at rest; the depth IoU and median
// centre and yaw errors of the estimate and of the estimate at rest.
// Usage: shelfpick_bench_estimate [piles per cell (10)] [first seed (9100000)] [known|unknown]
//        [rest | rest-v (the boxes moving > 10 mm)] [free settling after the held stages (s)]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bench_util.hpp"
#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "perception/box_estimate.hpp"
#include "planner/planner.hpp"
#include "planner/verify.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "trial/zero_scorer.hpp"

using namespace shelfpick;

using bench::median;
using bench::p95;

int main(int argc, char** argv) {
  const int piles = argc > 1 ? std::atoi(argv[1]) : 10;
  const std::uint64_t seed0 = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 9100000;
  const bool known = !(argc > 3 && std::string(argv[3]) == "unknown");
  const bool rest = argc > 4 && std::string(argv[4]).rfind("rest", 0) == 0;
  const bool verbose = argc > 4 && std::string(argv[4]) == "rest-v";  // the boxes moving > 10 mm
  const NoiseModel noise = parse_noise("default", "noise");
  planner::PlannerConfig pc;
  pc.keep_probabilities = false;
  pc.score_infeasible = false;
  pc.segmenter.threads = 1;
  const planner::Planner planner(trial::zero_scorer(), pc);
  std::printf("%d piles per cell (seeds %llu..), default depth noise, object set %s\n", piles,
              static_cast<unsigned long long>(seed0), known ? "known" : "unknown");
  if (rest)
    std::printf("%-8s %-8s %-5s | %5s | %11s %11s %11s | %5s | %11s %11s %11s | %6s\n", "set",
                "style", "mask", "boxes", "free mm", "to rest mm", "released mm", "rest", "IoU",
                "centre mm", "yaw deg", "ms");
  else
    std::printf("%-8s %-8s %-5s | %5s %6s %9s %7s %7s %9s %9s %6s %6s\n", "set", "style", "mask",
                "boxes", "hidden", "centre mm", "yaw deg", "tilt", "extent mm", "depth mm", "IoU",
                "ms");
  planner::VerifyConfig free_settle, held_settle;
  free_settle.settle = "free";
  if (argc > 5) held_settle.held.free_time = std::atof(argv[5]);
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
      // rest: motion free / to rest / released, rest IoU, centre and yaw at rest; piles at rest
      std::vector<double> free_mm[2], to_rest_mm[2], released_mm[2], rest_iou[2], rest_centre[2],
          rest_yaw[2], rest_ms[2];
      int at_rest[2] = {0, 0}, estimated[2] = {0, 0};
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
            std::vector<int> visible;  // estimate object ids of the visible boxes
            planner::SettledHypothesis freed, held, released;
            perception::SceneEstimate at_rest_est = est;
            if (rest && !est.scene.objects.empty()) {
              ++estimated[mask];
              freed = planner::settle_hypothesis(est, free_settle, 0);
              held = planner::settle_hypothesis(est, held_settle, 0);
              rest_ms[mask].push_back(held.ms);
              at_rest[mask] += held.usable;
              at_rest_est.scene = held.scene;
              released = planner::settle_hypothesis(at_rest_est, free_settle, 0);
            }
            for (const auto& e :
                 perception::estimate_errors(est, scene, plan.segments, obs.instance)) {
              Scene alone = scene;
              alone.objects = {scene.objects[std::size_t(e.object)]};
              const int full = visible_pixels(render(alone, camera).instance, 1)[0];
              if (2 * seen[std::size_t(e.object)] < full) {
                ++hidden[mask];
                continue;
              }
              visible.push_back(est.object_of_segment(e.segment));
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
            if (rest && !est.scene.objects.empty()) {
              for (int o : visible) {
                // (a hypothesis that blew up has no motions)
                const std::size_t k = std::size_t(o);
                if (o < 0 || k >= freed.moved.size() || k >= held.moved.size() ||
                    k >= released.moved.size())
                  continue;
                if (verbose && held.moved[std::size_t(o)] > 0.01) {
                  const SceneObject& a = est.scene.objects[std::size_t(o)];
                  const SceneObject& b = held.scene.objects[std::size_t(o)];
                  const auto& box = est.boxes[std::size_t(o)];
                  std::printf(
                      "  seed %llu %s %s box %d (%s, %.0fx%.0fx%.0f mm, occluded %d%d%d%d) "
                      "estimate (%.1f %.1f %.1f) -> rest (%.1f %.1f %.1f) mm, tilt %.1f deg\n",
                      static_cast<unsigned long long>(seed), style, mask ? "own" : "true", o,
                      box.size_source.c_str(), a.size.x * 1000, a.size.y * 1000, a.size.z * 1000,
                      box.occluded[0], box.occluded[1], box.occluded[2], box.occluded[3],
                      a.pose.position.x * 1000, a.pose.position.y * 1000, a.pose.position.z * 1000,
                      b.pose.position.x * 1000, b.pose.position.y * 1000, b.pose.position.z * 1000,
                      rotation_between(a.pose.orientation, b.pose.orientation) * 180 / M_PI);
                }
                free_mm[mask].push_back(1000 * freed.moved[std::size_t(o)]);
                to_rest_mm[mask].push_back(1000 * held.moved[std::size_t(o)]);
                released_mm[mask].push_back(1000 * released.moved[std::size_t(o)]);
              }
              rest_iou[mask].push_back(
                  perception::depth_iou(in.depth, objects, render(at_rest_est.scene, camera)));
              for (const auto& e :
                   perception::estimate_errors(at_rest_est, scene, plan.segments, obs.instance)) {
                const int o = est.object_of_segment(e.segment);
                if (std::find(visible.begin(), visible.end(), o) == visible.end()) continue;
                rest_centre[mask].push_back(e.centre_mm);
                rest_yaw[mask].push_back(e.yaw_deg);
              }
            }
          } catch (const Error&) {
          }
        }
      }
      auto mean = [](const std::vector<double>& v) {
        double m = 0;
        for (double x : v) m += x / double(std::max<std::size_t>(1, v.size()));
        return m;
      };
      if (rest) {
        for (int mask = 0; mask < 2; ++mask) {
          char rest_of[16], iou_of[24], centre_of[24], yaw_of[24];
          std::snprintf(rest_of, sizeof rest_of, "%d/%d", at_rest[mask], estimated[mask]);
          std::snprintf(iou_of, sizeof iou_of, "%.3f/%.3f", mean(iou[mask]), mean(rest_iou[mask]));
          std::snprintf(centre_of, sizeof centre_of, "%.1f/%.1f", median(centre[mask]),
                        median(rest_centre[mask]));
          std::snprintf(yaw_of, sizeof yaw_of, "%.1f/%.1f", median(yaw[mask]),
                        median(rest_yaw[mask]));
          std::printf(
              "%-8s %-8s %-5s | %5zu | %5.1f/%5.1f %5.1f/%5.1f %5.1f/%5.1f | %5s | %11s %11s "
              "%11s | %6.0f\n",
              set_name, style, mask ? "own" : "true", free_mm[mask].size(), median(free_mm[mask]),
              p95(free_mm[mask]), median(to_rest_mm[mask]), p95(to_rest_mm[mask]),
              median(released_mm[mask]), p95(released_mm[mask]), rest_of, iou_of, centre_of, yaw_of,
              median(rest_ms[mask]));
        }
        continue;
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
