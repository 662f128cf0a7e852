// Physics verification against the truth (issue 32): for fresh piles, the planner's best K
// candidates by r_c are simulated on the hypotheses of the estimated scene (plan --verify) and
// on the true scene (the judge). Prints how often the estimate's verdicts agree with the truth,
// how many truly unsafe candidates r_c ranks first and verification catches, and how often the
// network's choice and the verified choice are truly safe; then milliseconds per decision.
// Usage: shelfpick_bench_verify [piles (40)] [first seed (8800000)] [objects (various)]
//        [boxes (5)] [style (flat)] [planner settings JSON (plan --config; its verify section,
//        K 6 unless set) or -] [-v: every disagreement | -csv: every verified candidate]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "planner/plan_config.hpp"
#include "planner/planner.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "trial/trial.hpp"

using namespace shelfpick;

int main(int argc, char** argv) {
  const int piles = argc > 1 ? std::atoi(argv[1]) : 40;
  const std::uint64_t seed0 = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 8800000;
  const std::string set_name = argc > 3 ? argv[3] : "various";
  const int boxes = argc > 4 ? std::atoi(argv[4]) : 5;
  const std::string style = argc > 5 ? argv[5] : "flat";
  const std::string settings = argc > 6 && std::string(argv[6]) != "-" ? argv[6] : "";
  const std::string flag = argc > 7 ? argv[7] : "";
  const bool verbose = flag == "-v", csv = flag == "-csv";
  trial::TrialConfig tc;
  tc.world.objects =
      load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/" + set_name + ".json");
  tc.world.pile.num_objects = boxes;
  tc.world.pile.style = style;
  tc.noise = parse_noise("default", "noise");
  planner::PlannerConfig pc;
  pc.verify.candidates = 6;
  if (!settings.empty()) pc = planner::planner_config_from_file(settings, pc);
  pc.segmenter.threads = 1;
  pc.keep_probabilities = false;
  if (!pc.verify.max_candidates) pc.verify.max_candidates = pc.verify.candidates;
  trial::use_planner_tools(tc, pc);
  trial::use_trial_world(pc, tc);
  pc.verify.threads = 2;
  const int k = pc.verify.candidates, h = pc.verify.hypotheses.count;
  const planner::Planner planner(planner::network_scorer(SHELFPICK_DEFAULT_MODEL), pc);
  std::printf("%d piles of %d %s (%s, seeds %llu..), K %d, H %d, default noise, own segmentation\n",
              piles, boxes, set_name.c_str(), style.c_str(), static_cast<unsigned long long>(seed0),
              k, h);
  int verified = 0, truly_unsafe = 0, caught = 0, false_alarm = 0, truly_safe = 0, agree = 0;
  int decisions = 0, network_safe = 0, verify_safe = 0, first_unsafe = 0, first_caught = 0;
  std::vector<double> ms;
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
    planner::Plan plan;
    try {
      plan = planner.plan(in);
    } catch (const Error&) {
      continue;
    }
    ms.push_back(plan.timing.total);
    sim::World world(scene, tc.world.physics);
    auto truth = [&](const planner::CandidatePair& p) -> int {  // 1 safe, 0 not, -1 unmapped
      const auto e = trial::object_of_segment(plan.segment(p.extract).mask, obs.instance);
      std::optional<int> s;
      if (p.support) {
        s = trial::object_of_segment(plan.segment(*p.support).mask, obs.instance);
        if (!s || s == e) return -1;
      }
      if (!e) return -1;
      return world.extract(*e, s, tc.world.extraction).success() ? 1 : 0;
    };
    int rank = 0;
    for (const planner::Candidate& c : plan.candidates) {
      if (!c.sim_risk) continue;
      const int t = truth(c.pair);
      if (t < 0) continue;
      if (csv) {
        std::printf("csv,%llu,%d,%d,%d,%.5f,%d", static_cast<unsigned long long>(seed),
                    c.pair.extract, c.pair.support ? *c.pair.support : -1, rank++, c.risk, t);
        for (const auto& v : c.sim_verdicts) std::printf(",%s", v.c_str());
        std::printf("\n");
      }
      ++verified;
      const bool flagged = *c.sim_risk > 0;
      if (t == 0) {
        ++truly_unsafe;
        caught += flagged;
      } else {
        ++truly_safe;
        false_alarm += flagged;
      }
      agree += (t == 1) == (*c.sim_risk < 0.5);
      if (verbose && (t == 1) == flagged) {
        std::printf("  seed %llu E%d S%d r_c %.4f sim %.2f [",
                    static_cast<unsigned long long>(seed), c.pair.extract,
                    c.pair.support ? *c.pair.support : -1, c.risk, *c.sim_risk);
        for (const auto& v : c.sim_verdicts) std::printf(" %s", v.c_str());
        std::printf(" ] truth %s\n", t ? "safe" : "unsafe");
      }
    }
    // The decisions: r_c's choice and the verified one.
    if (plan.verification && plan.verification->network_choice && plan.chosen) {
      const int n = truth(*plan.verification->network_choice);
      const int v = truth(plan.candidates[*plan.chosen].pair);
      if (n >= 0 && v >= 0) {
        ++decisions;
        network_safe += n;
        verify_safe += v;
        if (n == 0) {
          ++first_unsafe;
          first_caught += v;
        }
      }
    }
  }
  std::sort(ms.begin(), ms.end());
  auto pct = [](int a, int b) { return b ? 100.0 * a / b : 0.0; };
  std::printf(
      "verified candidates: %d; truly unsafe %d, flagged (sim_risk > 0) %d = %.1f %%; truly "
      "safe %d, flagged %d = %.1f %%; majority agrees with the truth %.1f %%\n",
      verified, truly_unsafe, caught, pct(caught, truly_unsafe), truly_safe, false_alarm,
      pct(false_alarm, truly_safe), pct(agree, verified));
  std::printf(
      "decisions %d: r_c's choice truly safe %.1f %%, verified choice %.1f %%; of %d unsafe "
      "r_c choices, %d replaced by a safe one\n",
      decisions, pct(network_safe, decisions), pct(verify_safe, decisions), first_unsafe,
      first_caught);
  if (!ms.empty())
    std::printf("plan + verify: %.0f ms median, %.0f ms p95 (2 threads)\n", ms[ms.size() / 2],
                ms[std::min(ms.size() - 1, ms.size() * 95 / 100)]);
  return 0;
}
