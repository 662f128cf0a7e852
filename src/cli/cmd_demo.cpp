// `shelfpick demo`: a new random pile, a plan with the shipped model, the action executed in
// the physics simulator, and a picture report.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>

#include "cli/commands.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "model/input.hpp"
#include "planner/report.hpp"
#include "scene/object_set.hpp"
#include "trial/trial.hpp"

namespace shelfpick::cli {

namespace fs = std::filesystem;

Command add_demo(CLI::App& root) {
  struct Args {
    SettingsOptions settings;
    std::string model = SHELFPICK_DEFAULT_MODEL;
    std::string objects = SHELFPICK_SOURCE_DIR "/configs/objects/various.json";
    std::string out = "demo-report", noise = "default", precision = "auto";
    std::int64_t seed = -1;
    int threads = 0;
    std::optional<double> suction_mm;  ///< default: planner::FeasibilityConfig's
    std::string planner_config;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand(
      "demo", "new random pile -> plan with the shipped model -> extract in simulation -> report");
  app->add_option("--model", a->model, "model file (default: the shipped models/default)");
  app->add_option("--objects", a->objects, "object set (default: various)");
  app->add_option("--seed", a->seed, "pile seed (default: from the clock; printed)")
      ->check(at_least(0));
  app->add_option("--noise", a->noise, "depth noise of the observation (default: default)");
  app->add_option("--out", a->out, "report folder (default: demo-report)");
  app->add_option("--threads", a->threads, "CPU threads (0 = all)");
  app->add_option("--precision", a->precision,
                  "network passes: auto (bf16 where the CPU has native bf16), fp32 or bf16");
  app->add_option("--planner-config", a->planner_config,
                  "planner settings JSON (as plan --config: segmentation, feasibility, ...)");
  app->add_option(
      "--suction-mm", a->suction_mm,
      "suction cup diameter in mm (15, as plan: fits the 20 mm fronts of every shipped set)");
  a->settings.add(
      *app, {"shelf", "material", "pile", "physics", "settle", "extraction", "camera", "labels"});
  return {app, [a] {
            const auto t0 = std::chrono::steady_clock::now();
            model::set_threads(a->threads);
            trial::TrialConfig tc;
            tc.world = a->settings.load("demo", {"shelf", "material", "pile", "physics", "settle",
                                                 "extraction", "camera", "labels"});
            tc.world.objects = load_object_set(a->objects);
            tc.noise = parse_noise(a->noise, "--noise");
            const std::uint64_t seed =
                a->seed >= 0
                    ? static_cast<std::uint64_t>(a->seed)
                    : static_cast<std::uint64_t>(
                          std::chrono::system_clock::now().time_since_epoch().count() % 1000000);
            planner::PlannerConfig pc = planner_settings(a->planner_config, a->suction_mm);
            pc.segmenter.threads = a->threads;
            trial::use_planner_tools(tc, pc);
            const model::PrecisionChoice precision =
                model::choose_precision(a->precision, torch::Device(torch::kCPU));
            const auto policy = trial::make_policy("network", a->model, pc, precision.precision);
            std::printf("precision %s\n", precision.reason.c_str());
            std::printf("demo: pile of %d %s boxes, seed %llu (repeat with --seed %llu)\n",
                        tc.world.pile.num_objects, tc.world.objects.name.c_str(),
                        static_cast<unsigned long long>(seed),
                        static_cast<unsigned long long>(seed));
            const trial::TrialOutcome t = trial::run_trial(tc, *policy, seed);
            const trial::Decision& d = t.decision;

            // Report.
            const fs::path dir = a->out;
            create_folder(dir);
            planner::PlanInput in;
            in.depth = t.observation.depth;
            in.camera = tc.world.camera;
            trial::write_trial_pictures(dir, "", t, tc.world.camera);
            if (d.plan) {
              planner::write_plan_pictures(dir, *d.plan, in, pc.threshold);
              write_file_atomic(
                  dir / "plan.json",
                  planner::plan_to_json(*d.plan, in, pc, {a->model, true}).dump(2) + "\n");
            }
            std::string action, outcome;
            char buf[256];
            if (d.plan && d.plan->chosen_candidate()) {
              const planner::Candidate& c = *d.plan->chosen_candidate();
              std::snprintf(buf, sizeof buf,
                            "extract segment %d (object %d), support %s, r_c %.4f, %zu candidates",
                            c.pair.extract, d.extract,
                            c.pair.support
                                ? ("segment " + std::to_string(*c.pair.support) + " (object " +
                                   (d.support ? std::to_string(*d.support) : "?") + ")")
                                      .c_str()
                                : "none",
                            c.risk, d.plan->candidates.size());
              action = buf;
            } else {
              action = "none (" + d.reason + ")";
            }
            if (!d.act) {
              outcome = "not executed: " + d.reason;
            } else if (t.result && !t.result->simulated) {
              outcome = "failure: unreachable, not executed (" + t.result->access.why() + ")";
            } else if (t.success) {
              outcome = "success: the target is out and nothing else collapsed";
            } else {
              outcome = std::string("failure: ") +
                        (t.result->target_removed ? "" : "the target did not come out; ");
              std::string ids;
              for (int id : t.result->collapsed)
                ids += (ids.empty() ? "" : ", ") + std::to_string(id);
              if (!ids.empty()) outcome += "collapsed objects " + ids;
            }
            const double secs =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            std::string md = "# shelfpick demo\n\n";
            md += "Pile: " + std::to_string(t.before.objects.size()) + " boxes of the `" +
                  tc.world.objects.name + "` set, seed " + std::to_string(seed) +
                  "; depth noise `" + to_string(tc.noise) + "`; model `" + a->model + "`.\n\n";
            md += "- **Action**: " + action + "\n- **Outcome**: " + outcome + "\n";
            std::snprintf(buf, sizeof buf, "- Decision time %.0f ms, demo %.1f s.\n\n",
                          t.decision_ms, secs);
            md += buf;
            md += "| observation (noisy depth) | segmentation | chosen action |\n|---|---|---|\n";
            md += "| ![](observation.png) | ![](segmentation.png) | ![](chosen.png) |\n\n";
            md +=
                "| before (objects by colour) | after (target carried away) |\n|---|---|\n"
                "| ![](before.png) | ![](after.png) |\n\n";
            md +=
                "All candidates, safest first (r_c = predicted collapse area / image area; "
                "crossed out: infeasible):\n\n![](candidates.png)\n";
            write_file_atomic(dir / "report.md", md);
            std::printf("action:  %s\noutcome: %s\nreport:  %s (%.1f s)\n", action.c_str(),
                        outcome.c_str(), (dir / "report.md").string().c_str(), secs);
            return 0;
          }};
}

}  // namespace shelfpick::cli
