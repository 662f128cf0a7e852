// `shelfpick trial`: closed-loop trials of one policy in one condition, with the success rate,
// its 95% Wilson interval, the collapse counts and the decision time; optional report.
// The runner (worker pool, tables, report) is trial/runner.hpp.
#include <memory>

#include "cli/commands.hpp"
#include "common/error.hpp"
#include "model/input.hpp"
#include "scene/object_set.hpp"
#include "trial/runner.hpp"

namespace shelfpick::cli {

namespace {
struct Args {
  SettingsOptions settings;
  std::string objects, noise = "default", style, precision = "auto";
  std::optional<double> suction_mm;  ///< default: planner::FeasibilityConfig's
  std::string planner_config;
  std::string sensor = "sim", sensor_config;
  trial::RunnerConfig run;  ///< policy, model, trials, report, ... (the runner's options)
};

}  // namespace

Command add_trial(CLI::App& root) {
  auto a = std::make_shared<Args>();
  a->run.model = SHELFPICK_DEFAULT_MODEL;
  CLI::App* app = root.add_subcommand("trial", "closed-loop trials of a policy in simulation");
  app->add_option("--model", a->run.model,
                  "model file (network, nosupport; default: models/default)");
  app->add_option("--objects", a->objects, "object set JSON")->required();
  app->add_option("--count", a->run.count, "objects per pile (6)");
  app->add_option("--trials", a->run.trials, "number of trials (200)");
  app->add_option("--precision", a->precision,
                  "network passes: auto (bf16 where the CPU has native bf16), fp32 or bf16");
  app->add_option("--pile-style", a->style,
                  "flat, spread, upright, leaning, books or mixed (docs/piles.md)");
  app->add_option("--policy", a->run.policy,
                  "verify (the default in safest and target mode: the network's best candidates "
                  "simulated on the scene estimated from the observation), network (its ranking "
                  "alone; the default in retrieve and empty mode, where it searches ahead), "
                  "random, nosupport, heuristic or oracle; retrieve and empty modes also greedy "
                  "(today's planner, one action at a time), empty mode lookahead");
  app->add_option("--mode", a->run.mode,
                  "safest (policy picks E and S), target (E drawn), retrieve (the drawn target "
                  "by a sequence of actions) or empty (every box out)")
      ->check(CLI::IsMember({"safest", "target", "retrieve", "empty"}));
  app->add_option("--max-steps", a->run.sequence.max_steps,
                  "retrieve: the network's look-ahead, actions per sequence (3)");
  app->add_option("--predict", a->run.sequence.predict,
                  "retrieve/empty look-ahead: virtual (removed pixels become empty shelf) or "
                  "simulate (the estimated scene simulated and rendered; docs/planner.md)")
      ->check(CLI::IsMember({"virtual", "simulate"}));
  app->add_option("--beam", a->run.sequence.beam, "retrieve: predicted states kept per step (3)");
  app->add_option("--risk-budget", a->run.sequence.risk_budget,
                  "retrieve: the largest sum of r_c of a sequence (0.15)");
  app->add_option("--max-actions", a->run.max_actions,
                  "actions executed per trial at most (retrieve: --max-steps; empty: boxes + 3)");
  app->add_flag("--stop-on-block", a->run.stop_on_block,
                "retrieve, empty: a blocked pull ends the episode (default: plan again without "
                "that action)");
  app->add_option("--seed", a->run.seed, "first pile seed (trial i uses seed + i; 1000000)");
  app->add_option("--workers", a->run.workers, "parallel trials (0 = all cores)");
  app->add_option("--noise", a->noise, "depth noise of the observation (default)");
  app->add_option("--sensor", a->sensor,
                  "sim (the simulator's 16-bit camera with --noise; the default) or real (a real "
                  "sensor's 8-bit JPEG with labels, bands and seams, a pose drawn per trial and "
                  "estimated by the planner: docs/trials.md)")
      ->check(CLI::IsMember({"sim", "real"}));
  app->add_option("--sensor-config", a->sensor_config,
                  "JSON overriding the real sensor model's fields (camera/sensor.hpp)");
  app->add_option("--planner-config", a->planner_config,
                  "planner settings JSON (as plan --config: segmentation, feasibility, ...)");
  app->add_option("--suction-mm", a->suction_mm, "suction cup diameter in mm (15, as plan)");
  app->add_option("--report", a->run.report, "folder for a Markdown report with pictures");
  app->add_option("--examples", a->run.examples, "example trials with pictures in the report (3)")
      ->check(at_least(0));
  app->add_option("--json", a->run.json, "write the results as JSON");
  app->add_flag("--quiet", a->run.quiet, "no progress line");
  a->settings.add(
      *app, {"shelf", "material", "pile", "physics", "settle", "extraction", "camera", "labels"});
  return {app, [a] {
            if (a->run.trials < 1)
              throw Error("--trials: must be >= 1, got " + std::to_string(a->run.trials));
            if (a->run.count < 1)
              throw Error("--count: must be >= 1, got " + std::to_string(a->run.count));
            if (a->run.workers < 0) throw Error("--workers: must be >= 0");
            trial::TrialConfig tc;
            tc.world = a->settings.load("trial", {"shelf", "material", "pile", "physics", "settle",
                                                  "extraction", "camera", "labels"});
            tc.world.objects = load_object_set(a->objects);
            tc.world.pile.num_objects = a->run.count;
            if (!a->style.empty()) tc.world.pile.style = a->style;
            validate(tc.world);
            tc.noise = parse_noise(a->noise, "--noise");
            if (!a->sensor_config.empty() && a->sensor != "real")
              throw Error("--sensor-config: only with --sensor real");
            if (a->sensor == "real") {
              tc.sensor =
                  a->sensor_config.empty()
                      ? RealSensorModel{}
                      : real_sensor_from_json(read_json_file(a->sensor_config), a->sensor_config);
              if (trial::policy_of(a->run) == "heuristic")
                throw Error(
                    "--sensor real: policy heuristic needs the camera's pose, which a "
                    "real sensor does not give");
              if (a->run.mode == "retrieve" || a->run.mode == "empty")
                throw Error("--sensor real: only safest and target mode");
            }
            tc.mode = a->run.mode == "target" ? planner::Mode::kTarget : planner::Mode::kSafest;
            planner::PlannerConfig pc = planner_settings(a->planner_config, a->suction_mm);
            pc.segmenter.threads = 1;  // parallelism is across trials
            pc.validate("trial");
            trial::use_planner_tools(tc, pc);
            trial::use_trial_world(pc, tc);
            const model::PrecisionChoice precision =
                model::choose_precision(a->precision, torch::Device(torch::kCPU));
            model::set_threads(1);  // parallelism is across trials
            return trial::run_trials(a->run, tc, pc, precision);
          }};
}

}  // namespace shelfpick::cli
