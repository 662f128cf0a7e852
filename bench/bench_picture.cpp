// The planner's picture of the pile against the truth: fresh piles seen with the default depth
// noise, planned with the shipped model (verification on, K 6, H 4 unless the settings say
// otherwise), with the true instance mask or the planner's own segmentation. Per cell:
//   - pose errors of the estimate at rest (median centre mm and yaw degrees) for visible boxes
//     (at least half of what the camera would see of the box alone) and partly hidden ones;
//   - unseen boxes (no pixel seen) and the hidden boxes the picture proposed, with how many of
//     the unseen have a proposed box within 30 mm of their centre;
//   - the render residual (RMS mm over the objects' pixels) of the raw estimate and at rest;
//   - released again for 0.5 s, the estimate at rest's boxes' motion (median / p95, mm);
//   - the hypotheses that came to rest;
//   - verdict agreement on the verified candidates: each simulated on the true scene, on the
//     picture's hypotheses (sim_risk: weighted) and on `copies` copies of the true scene with
//     every box moved by N(0, 1 mm) in x and y and turned by N(0, 0.5 degrees), then brought to
//     rest (the ceiling a 1 mm estimate would give): the majority's agreement with the truth,
//     the truly unsafe flagged (risk > 0), the truly safe flagged (false alarms);
//   - the time per stage (median ms).
// Usage: shelfpick_bench_picture [piles (20)] [first seed (9600000)] [objects (various)]
//        [boxes (5)] [style (flat)] [true|own] [settings JSON or -] [known|unknown] [copies (4)]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bench_util.hpp"
#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "perception/box_estimate.hpp"
#include "planner/plan_config.hpp"
#include "planner/planner.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "trial/trial.hpp"

using namespace shelfpick;

using bench::median;
using bench::p95;

namespace {

struct Agreement {
  int candidates = 0, unsafe = 0, caught = 0, safe = 0, false_alarm = 0, agree = 0;
  void add(bool truly_safe, double risk) {
    ++candidates;
    const bool flagged = risk > 0;
    if (truly_safe) {
      ++safe;
      false_alarm += flagged;
    } else {
      ++unsafe;
      caught += flagged;
    }
    agree += truly_safe == (risk < 0.5);
  }
  static double pct(int a, int b) { return b ? 100.0 * a / b : 0.0; }
  void print(const char* what) const {
    std::printf(
        "  %-22s agreement %5.1f %%  unsafe flagged %5.1f %% (%d)  false alarms %5.1f %% (%d)\n",
        what, pct(agree, candidates), pct(caught, unsafe), unsafe, pct(false_alarm, safe), safe);
  }
};

}  // namespace

int main(int argc, char** argv) {
  const int piles = argc > 1 ? std::atoi(argv[1]) : 20;
  const std::uint64_t seed0 = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 9600000;
  const std::string set_name = argc > 3 ? argv[3] : "various";
  const int boxes = argc > 4 ? std::atoi(argv[4]) : 5;
  const std::string style = argc > 5 ? argv[5] : "flat";
  const bool true_mask = !(argc > 6 && std::string(argv[6]) == "own");
  const std::string settings = argc > 7 && std::string(argv[7]) != "-" ? argv[7] : "";
  const bool known = !(argc > 8 && std::string(argv[8]) == "unknown");
  const int copies = argc > 9 ? std::atoi(argv[9]) : 4;
  try {
    trial::TrialConfig tc;
    tc.world.objects = load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/" +
                                       set_name + ".json");
    tc.world.pile.num_objects = boxes;
    tc.world.pile.style = style;
    tc.noise = parse_noise("default", "noise");
    planner::PlannerConfig pc;
    pc.verify.candidates = 6;
    if (!settings.empty()) pc = planner::planner_config_from_file(settings, pc);
    pc.segmenter.threads = 1;
    pc.keep_probabilities = false;
    if (!pc.verify.max_candidates) pc.verify.max_candidates = pc.verify.candidates;
    pc.verify.deadline_ms = 0;  // the agreement is measured on every verified candidate
    trial::use_planner_tools(tc, pc);
    trial::use_trial_world(pc, tc);
    if (!known) pc.verify.estimate.box_sizes.clear(), pc.segmenter.box_sizes.clear();
    pc.verify.threads = 2;
    const planner::Planner planner(planner::network_scorer(SHELFPICK_DEFAULT_MODEL), pc);
    std::printf(
        "%d piles of %d %s (%s, seeds %llu..), %s mask, object set %s, K %d, H %d, default "
        "noise, %d copies of the truth at 1 mm / 0.5 deg\n",
        piles, boxes, set_name.c_str(), style.c_str(), static_cast<unsigned long long>(seed0),
        true_mask ? "true" : "own", known ? "known" : "unknown", pc.verify.candidates,
        pc.verify.hypotheses.count, copies);
    std::vector<double> vis_centre, vis_yaw, part_centre, part_yaw, res_raw, res_rest, released,
        t_seg, t_fit, t_rest, t_completion, t_hyp, t_score, t_verify, t_total;
    int unseen = 0, unseen_found = 0, hidden_proposed = 0, hyp_all = 0, hyp_rest = 0;
    Agreement by_picture, by_copies;
    planner::VerifyConfig free_settle = pc.verify;
    free_settle.settle = "free";
    for (int i = 0; i < piles; ++i) {
      const std::uint64_t seed = seed0 + static_cast<std::uint64_t>(i);
      Scene scene;
      try {
        scene = sim::make_pile(tc.world.objects, tc.world.shelf, tc.world.material, tc.world.pile,
                               tc.world.physics, tc.world.settle, seed)
                    .scene;
      } catch (const Error&) {
        continue;
      }
      const Observation obs = render(scene, tc.world.camera);
      Rng rng(derive_seed(seed, 0x6e6f697365ULL));
      planner::PlanInput in;
      in.camera = tc.world.camera;
      in.depth = apply_noise(obs.depth, tc.noise, rng);
      if (true_mask) {
        in.instance = obs.instance.clone();
        in.instance.setTo(0, obs.instance == kInstanceShelf);
      }
      planner::Plan plan;
      try {
        plan = planner.plan(in);
      } catch (const Error&) {
        continue;
      }
      if (!plan.picture) continue;
      const planner::ScenePicture& pic = *plan.picture;
      t_seg.push_back(plan.timing.segmentation);
      t_fit.push_back(pic.fit_ms), t_rest.push_back(pic.rest_ms);
      t_completion.push_back(pic.completion_ms), t_hyp.push_back(pic.hypotheses_ms);
      t_score.push_back(plan.timing.encoding + plan.timing.scoring);
      t_verify.push_back(plan.timing.verify), t_total.push_back(plan.timing.total);
      res_raw.push_back(pic.estimate.residual_before_mm);
      res_rest.push_back(pic.estimate.residual_mm);
      hyp_all += int(pic.hypotheses.size());
      hyp_rest += pic.usable_hypotheses();

      // Pose errors by visibility.
      const std::vector<int> seen = visible_pixels(obs.instance, int(scene.objects.size()));
      for (const auto& e :
           perception::estimate_errors(pic.estimate, scene, plan.segments, obs.instance)) {
        Scene alone = scene;
        alone.objects = {scene.objects[std::size_t(e.object)]};
        const int full = visible_pixels(render(alone, tc.world.camera).instance, 1)[0];
        const bool visible = 2 * seen[std::size_t(e.object)] >= full;
        (visible ? vis_centre : part_centre).push_back(e.centre_mm);
        (visible ? vis_yaw : part_yaw).push_back(e.yaw_deg);
      }
      // Unseen boxes and the hidden boxes proposed.
      for (const auto& b : pic.estimate.boxes) hidden_proposed += b.hidden;
      for (std::size_t k = 0; k < scene.objects.size(); ++k) {
        if (seen[k] > 0) continue;
        ++unseen;
        for (std::size_t j = 0; j < pic.estimate.boxes.size(); ++j)
          if (pic.estimate.boxes[j].hidden &&
              (pic.estimate.scene.objects[j].pose.position - scene.objects[k].pose.position)
                      .norm() < 0.03) {
            ++unseen_found;
            break;
          }
      }
      // Released again: the estimate at rest should not move.
      {
        const planner::SettledHypothesis again =
            planner::settle_hypothesis(pic.estimate, free_settle, 0);
        for (std::size_t k = 0; k < again.moved.size(); ++k)
          if (!pic.estimate.boxes[k].hidden) released.push_back(1000 * again.moved[k]);
      }

      // Verdicts: the truth, the picture, copies of the truth at 1 mm.
      std::vector<Scene> copy_scenes;
      {
        perception::SceneEstimate truth_est;
        truth_est.scene = scene;
        for (const SceneObject& o : scene.objects) {
          perception::EstimatedBox b;
          b.object = o;
          b.size_from_set = true;
          b.sigma_position_m = {0.001, 0.001, 0.001};
          b.sigma_rotation_deg = {0.5, 0.5, 0.5};
          truth_est.boxes.push_back(b);
        }
        planner::VerifyConfig cc = pc.verify;
        cc.hypotheses.spread = "fit";
        cc.seed = seed;
        for (int c = 1; c <= copies; ++c) {
          const planner::SettledHypothesis h = planner::settle_hypothesis(truth_est, cc, c);
          if (h.usable) copy_scenes.push_back(h.scene);
        }
      }
      for (const planner::Candidate& c : plan.candidates) {
        if (!c.sim_risk) continue;
        const auto e = trial::object_of_segment(plan.segment(c.pair.extract).mask, obs.instance);
        std::optional<int> s;
        if (c.pair.support) {
          s = trial::object_of_segment(plan.segment(*c.pair.support).mask, obs.instance);
          if (!s || s == e) continue;
        }
        if (!e) continue;
        sim::World world(scene, tc.world.physics);
        const bool truly_safe = world.extract(*e, s, tc.world.extraction).success();
        by_picture.add(truly_safe, *c.sim_risk);
        if (copy_scenes.empty()) continue;
        int bad = 0;
        for (const Scene& cs : copy_scenes) {
          sim::World w(cs, tc.world.physics);
          bad += !w.extract(*e, s, tc.world.extraction).success();
        }
        by_copies.add(truly_safe, double(bad) / copy_scenes.size());
      }
    }
    std::printf(
        "  visible boxes %zu: centre %.1f mm, yaw %.2f deg (median); partly hidden %zu: centre "
        "%.1f mm, yaw %.2f deg\n",
        vis_centre.size(), median(vis_centre), median(vis_yaw), part_centre.size(),
        median(part_centre), median(part_yaw));
    std::printf("  unseen boxes %d, a hidden box within 30 mm of %d; hidden boxes proposed %d\n",
                unseen, unseen_found, hidden_proposed);
    std::printf(
        "  render residual %.2f mm raw, %.2f mm at rest (median); released again: %.2f / %.2f mm "
        "(median / p95); hypotheses at rest %d of %d\n",
        median(res_raw), median(res_rest), median(released), p95(released), hyp_rest, hyp_all);
    by_picture.print("picture:");
    by_copies.print("truth at 1 mm:");
    std::printf(
        "  ms (median): segmentation %.0f, fit %.0f, rest %.0f, completions %.0f, hypotheses "
        "%.0f, scoring %.0f, verify %.0f; plan %.0f median, %.0f p95\n",
        median(t_seg), median(t_fit), median(t_rest), median(t_completion), median(t_hyp),
        median(t_score), median(t_verify), median(t_total), p95(t_total));
  } catch (const Error& e) {
    std::fprintf(stderr, "shelfpick_bench_picture: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
