// Benchmark of the planner: per-stage milliseconds over generator scenes (6 and 10 objects),
// with the shared encoder (scoring every candidate, or only the feasible ones) and with one
// plain forward pass per candidate, and with n^2 candidates as if every box were a segment.
// "cands" is scored/all when they differ; ms/cand is (encode + score) per scored candidate.
// Last, retrieve mode's 3-step look-ahead (planner::plan_retrieve, issue 20): ms per decision.
// Usage: shelfpick_bench_plan [model (default: the shipped models/default)] [scenes per size (10)]
//                             [threads (default all)] [batch (default: the planner's)]
//                             [planner settings JSON (plan --config) for every row, or -]
//                             [real: only issue 40's real photos (tests/data/real), each
//                             planned warm as `plan --depth-range 600,800` plans it]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <string>
#include <vector>

#include "../tests/real_photo.hpp"
#include "camera/camera.hpp"
#include "model/input.hpp"
#include "perception/input.hpp"
#include "planner/plan_config.hpp"
#include "planner/planner.hpp"
#include "planner/sequence.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"

using namespace shelfpick;

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

/// Issue 40's real photos, each planned `runs` times warm (after one warm-up): the network's
/// ranking alone, and as `plan` plans by default (verification, K 3). Median ms per plan.
void real_photos(const std::string& model, const planner::PlannerConfig& base, int batch,
                 int runs) {
  std::printf(
      "real photos (pose estimated, --depth-range 600,800, fx 2000 at 1280 px), median "
      "of %d warm plans\n",
      runs);
  std::printf("%-13s %9s %6s %6s | %8s %8s %8s | %8s\n", "photo", "size", "segs", "cands",
              "segment", "score", "total", "verified");
  for (const test::MarkedPhoto& photo : test::real_development_set()) {
    planner::PlanInput in;
    in.camera.intrinsics = photo.intrinsics;
    in.pose_known = false;
    in.depth = photo.depth;
    std::vector<double> seg, score, total, verified;
    std::size_t segments = 0, candidates = 0;
    for (const bool verify : {false, true}) {
      planner::PlannerConfig pc = verify ? planner::front_end_config() : base;
      if (verify) pc.segmenter = base.segmenter, pc.feasibility = base.feasibility;
      pc.segmenter = perception::settings_for_8bit(pc.segmenter, photo.range);
      const planner::Planner planner(planner::network_scorer(model, "cpu", batch, true), pc);
      for (int i = 0; i <= runs; ++i) {
        const planner::Plan plan = planner.plan(in);
        if (i == 0) continue;  // warm-up
        if (verify) {
          verified.push_back(plan.timing.total);
          continue;
        }
        seg.push_back(plan.timing.segmentation), score.push_back(plan.timing.scoring);
        total.push_back(plan.timing.total);
        segments = plan.segments.size(), candidates = plan.candidates.size();
      }
    }
    std::printf("%-13s %4dx%-4d %6zu %6zu | %8.1f %8.1f %8.1f | %8.1f\n", photo.name.c_str(),
                photo.intrinsics.width, photo.intrinsics.height, segments, candidates, median(seg),
                median(score), median(total), median(verified));
    std::fflush(stdout);
  }
}

}  // namespace

int main(int argc, char** argv) {
  const std::string model = argc > 1 && argv[1][0] ? argv[1] : SHELFPICK_DEFAULT_MODEL;
  const int scenes = argc > 2 ? std::atoi(argv[2]) : 10;
  model::set_threads(argc > 3 ? std::atoi(argv[3]) : 0);
  const int batch = argc > 4 ? std::atoi(argv[4]) : planner::PlannerConfig{}.batch;
  // Planner settings for every row (plan --config), e.g. to compare feasibility rules.
  const planner::PlannerConfig base = argc > 5 && std::string(argv[5]) != "-"
                                          ? planner::planner_config_from_file(argv[5])
                                          : planner::PlannerConfig{};
  if (argc > 6 && std::string(argv[6]) == "real") {
    real_photos(model, base, batch, std::max(1, scenes));
    return 0;
  }
  const ObjectSet set =
      load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json");
  const std::string blas = model::blas_library();
  std::printf("model %s, %d threads, batch %d, %d scenes per size (various), BLAS %s\n",
              model.c_str(), torch::get_num_threads(), batch, scenes,
              blas.empty() ? "(none found)" : blas.c_str());
  std::printf("%-8s %-7s %-14s %6s %9s %9s %9s %9s %9s\n", "objects", "spread", "scorer", "cands",
              "segment", "encode", "score", "total", "ms/cand");
  // `scenes` generator piles (seeds 5000..) rendered by the simulator's camera pose with
  // these intrinsics.
  const auto pile_inputs = [&](const PileConfig& p, const Intrinsics& intrinsics) {
    std::vector<planner::PlanInput> inputs;
    for (int i = 0; i < scenes; ++i) {
      const Scene scene = sim::make_pile(set, Shelf{}, Material{}, p, PhysicsSettings{},
                                         sim::PileSettleConfig{}, 5000 + i)
                              .scene;
      planner::PlanInput in;
      in.camera.intrinsics = intrinsics;
      in.depth = render(scene, in.camera).depth;
      inputs.push_back(in);
    }
    return inputs;
  };
  // 6 boxes against the back wall (the generator's default): none hides another, so up to 36
  // candidates (fewer where neighbours are not told apart). 10 boxes need room in depth
  // (configs/piles/spread-100mm.json); boxes then hide each other, so fewer are visible.
  const std::pair<int, double> sizes[] = {{6, 0.0}, {10, 0.1}};
  for (const auto& [objects, spread] : sizes) {
    PileConfig p;
    p.num_objects = objects;
    p.depth_spread = spread;
    const std::vector<planner::PlanInput> inputs = pile_inputs(p, Intrinsics{});
    struct Row {
      const char* name;
      bool shared, score_infeasible;
    };
    for (const Row& row :
         {Row{"shared", true, true}, Row{"shared+feas", true, false}, Row{"plain", false, true}}) {
      planner::PlannerConfig pc = base;
      pc.keep_probabilities = false;
      pc.score_infeasible = row.score_infeasible;
      planner::Planner planner(planner::network_scorer(model, "cpu", batch, row.shared), pc);
      planner.plan(inputs[0]);  // warm-up
      planner::Timing sum;
      double candidates = 0, scored = 0;
      for (const auto& in : inputs) {
        const planner::Plan plan = planner.plan(in);
        sum.segmentation += plan.timing.segmentation, sum.encoding += plan.timing.encoding;
        sum.scoring += plan.timing.scoring, sum.total += plan.timing.total;
        candidates += plan.candidates.size();
        for (const auto& c : plan.candidates) scored += c.scored;
      }
      const double n = inputs.size();
      char cands[32];
      if (scored < candidates)
        std::snprintf(cands, sizeof cands, "%.1f/%.1f", scored / n, candidates / n);
      else
        std::snprintf(cands, sizeof cands, "%.1f", candidates / n);
      std::printf("%-8d %-7.2f %-14s %6s %9.1f %9.1f %9.1f %9.1f %9.2f\n", objects, spread,
                  row.name, cands, sum.segmentation / n, sum.encoding / n, sum.scoring / n,
                  sum.total / n, (sum.encoding + sum.scoring) / std::max(1.0, scored));
    }
    // As if every box were a segment (n^2 candidates: 36 for 6, 100 for 10): the network scores
    // `objects` masks (the pile's segment masks, repeated where fewer were found) in every
    // ordered pair plus no support; segmentation and the rest as measured by the plans.
    planner::PlannerConfig pc = base;
    pc.keep_probabilities = false;
    const planner::Planner planner(planner::network_scorer(model, "cpu", batch, true), pc);
    const auto scorer = planner::network_scorer(model, "cpu", batch, true);
    planner::Timing sum;
    std::vector<int> ids(objects);
    std::iota(ids.begin(), ids.end(), 0);
    std::vector<std::pair<int, int>> pairs;  // mask indices, -1 = no support
    for (const planner::CandidatePair& c :
         planner::enumerate_candidates(ids, planner::Mode::kSafest))
      pairs.emplace_back(c.extract, c.support.value_or(-1));
    const int pairs_per_scene = static_cast<int>(pairs.size());
    for (std::size_t i = 0; i <= inputs.size(); ++i) {  // i = 0: warm-up
      const planner::PlanInput& in = inputs[i == 0 ? 0 : i - 1];
      const planner::Plan plan = planner.plan(in);
      std::vector<cv::Mat> masks;
      for (int k = 0; k < objects; ++k)
        masks.push_back(plan.segments[k % plan.segments.size()].mask);
      planner::Timing t;
      scorer->score(in.depth, masks, pairs, t);
      if (i == 0) continue;
      sum.segmentation += plan.timing.segmentation, sum.encoding += t.encoding;
      sum.scoring += t.scoring;
      sum.total +=
          plan.timing.total - plan.timing.encoding - plan.timing.scoring + t.encoding + t.scoring;
    }
    const double n = inputs.size();
    std::printf("%-8d %-7.2f %-14s %6d %9.1f %9.1f %9.1f %9.1f %9.2f\n", objects, spread,
                "shared n^2", pairs_per_scene, sum.segmentation / n, sum.encoding / n,
                sum.scoring / n, sum.total / n,
                (sum.encoding + sum.scoring) / (n * pairs_per_scene));
  }
  // A 1280 x 1024 sensor (fx = fy = 1100, a 60-degree view; issue 18): segmented at its working
  // size, masks and tool points at the input's pixels. "other" = total - segment - encode -
  // score (tool points, feasibility, masks at full size).
  {
    PileConfig p;
    p.num_objects = 6;
    const std::vector<planner::PlanInput> inputs =
        pile_inputs(p, Intrinsics{1280, 1024, 1100, 1100, 639.5, 511.5});
    planner::PlannerConfig pc = base;
    planner::Planner planner(planner::network_scorer(model, "cpu", batch, true), pc);
    planner.plan(inputs[0]);  // warm-up
    // The pose given, then estimated from the image (intrinsics only: segment includes it).
    for (const bool estimated : {false, true}) {
      planner::Timing sum;
      double candidates = 0;
      for (auto in : inputs) {
        in.pose_known = !estimated;
        const planner::Plan plan = planner.plan(in);
        sum.segmentation += plan.timing.segmentation, sum.encoding += plan.timing.encoding;
        sum.scoring += plan.timing.scoring, sum.total += plan.timing.total;
        candidates += plan.candidates.size();
      }
      const double n = inputs.size();
      std::printf(
          "1280x1024, 6 objects, pose %s, shared scorer, p_C kept: %.1f candidates, segment "
          "%.1f, encode %.1f, score %.1f, other %.1f, total %.1f ms per plan\n",
          estimated ? "estimated" : "given", candidates / n, sum.segmentation / n, sum.encoding / n,
          sum.scoring / n, (sum.total - sum.segmentation - sum.encoding - sum.scoring) / n,
          sum.total / n);
    }
  }
  // Retrieve mode's look-ahead, as `plan --mode retrieve` and `trial --mode retrieve` run it:
  // 5-box piles, a pixel on object (i mod 5) as the target, the default search (3 steps, beam 3).
  {
    PileConfig p;
    p.num_objects = 5;
    planner::PlannerConfig pc = base;
    pc.keep_probabilities = false;
    const planner::Planner planner(planner::network_scorer(model, "cpu", batch, true), pc);
    const planner::SequenceConfig seq;
    std::vector<double> ms;
    double states = 0;
    int found = 0;
    for (int i = 0; i <= scenes; ++i) {  // i = 0: warm-up
      const Scene scene = sim::make_pile(set, Shelf{}, Material{}, p, PhysicsSettings{},
                                         sim::PileSettleConfig{}, 5000 + std::max(0, i - 1))
                              .scene;
      planner::PlanInput in;
      const Observation o = render(scene, in.camera);
      in.depth = o.depth;
      const cv::Mat mask = o.instance == instance_value(std::max(0, i - 1) % 5);
      std::vector<cv::Point> on;
      cv::findNonZero(mask, on);
      if (on.empty()) continue;  // the object is hidden
      in.target_pixel = on[on.size() / 2];
      try {
        const planner::SequencePlan sp = planner::plan_retrieve(planner, in, pc, seq);
        if (i == 0) continue;
        ms.push_back(sp.ms);
        states += sp.states_planned;
        found += sp.found();
      } catch (const std::exception& e) {
        std::printf("retrieve: pile %d: %s\n", 5000 + i - 1, e.what());
      }
    }
    std::sort(ms.begin(), ms.end());
    const double n = std::max<double>(1, ms.size());
    const double mean = std::accumulate(ms.begin(), ms.end(), 0.0) / n;
    const auto at = [&](double q) {
      return ms.empty() ? 0.0
                        : ms[std::min(ms.size() - 1, static_cast<std::size_t>(q * ms.size()))];
    };
    std::printf(
        "retrieve look-ahead (%d steps, beam %d), 5 objects: %zu decisions, %.1f states planned, "
        "%d found; %.1f ms mean, p95 %.1f, max %.1f per decision\n",
        seq.max_steps, seq.beam, ms.size(), states / n, found, mean, at(0.95), at(1.0));
  }
  return 0;
}
