// `shelfpick plan`: depth image (or point cloud) -> the safest (extract, support) action.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>

#include "cli/commands.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "model/input.hpp"
#include "perception/box_estimate.hpp"
#include "perception/input.hpp"
#include "planner/plan_config.hpp"
#include "planner/planner.hpp"
#include "planner/report.hpp"
#include "planner/sequence.hpp"
#include "scene/mjcf.hpp"
#include "scene/object_set.hpp"

namespace shelfpick::cli {

Command add_plan(CLI::App& root) {
  struct Args {
    std::string model = SHELFPICK_DEFAULT_MODEL, depth, depth_range, camera, mask, config;
    std::string mode = "safest", target_pixel, out, images, device = "cpu", precision = "auto";
    std::string objects, scene_out;
    std::optional<int> verify, hypotheses;
    std::optional<double> replay;
    std::vector<std::string> excluded;
    int threads = 0;
    bool timing = false, always_support = false, feasible_only = false;
    // Given or not: every given value goes through validation (no value means "not given").
    std::optional<int> target, batch;
    std::optional<double> threshold, max_risk, suction_mm;
    std::optional<std::string> ranking;
    planner::SequenceConfig sequence;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand("plan", "choose the safest (extract, support) action");
  app->add_option("--depth", a->depth,
                  "depth: 16-bit PNG (mm), 8-bit image with --depth-range, or PCD/PLY cloud (m)")
      ->required();
  app->add_option("--depth-range", a->depth_range, "NEAR,FAR mm of an 8-bit depth image");
  app->add_option("--camera", a->camera,
                  "camera JSON (width, height, fx, fy, cx, cy or a ROS CameraInfo; optional "
                  "position_m, look_at_m); default: the simulator's camera");
  app->add_option("--mask", a->mask, "instance mask PNG from another segmenter (0 none, k obj)");
  app->add_option("--model", a->model, "model file (default: the shipped models/default)");
  app->add_option("--objects", a->objects,
                  "object set JSON of the boxes on the shelf: a segment exactly 2 or 3 flush "
                  "boxes wide is split into boxes");
  app->add_option("--mode", a->mode,
                  "safest (choose E and S), target (E given) or retrieve (a sequence of actions "
                  "that ends with the target out; docs/planner.md)")
      ->check(CLI::IsMember({"safest", "target", "retrieve"}));
  app->add_option("--target", a->target, "target and retrieve modes: the target's segment id");
  app->add_option("--target-pixel", a->target_pixel,
                  "target and retrieve modes: a pixel U,V on the target");
  app->add_option("--max-steps", a->sequence.max_steps,
                  "retrieve: actions in a sequence, the target's included (3)");
  app->add_option("--predict", a->sequence.predict,
                  "retrieve/empty look-ahead: virtual (removed pixels become empty shelf) or "
                  "simulate (the estimated scene simulated and rendered; docs/planner.md)")
      ->check(CLI::IsMember({"virtual", "simulate"}));
  app->add_option("--beam", a->sequence.beam, "retrieve: predicted states kept per step (3)");
  app->add_option("--risk-budget", a->sequence.risk_budget,
                  "retrieve: the largest sum of r_c a sequence may have (0.15)");
  app->add_option("--exclude", a->excluded,
                  "an action not to plan again (tried and blocked): U,V on its target, and "
                  ":U,V on its support if it had one (repeatable)");
  app->add_option("--verify", a->verify,
                  "simulate the K best candidates (and those tied with the best) on hypotheses of "
                  "the scene estimated from the depth image and choose by the simulated risk "
                  "(3 by default; 0 = off, the network's ranking alone; docs/planner.md)");
  app->add_option("--hypotheses", a->hypotheses, "verification: hypotheses of the scene (4)");
  app->add_option("--replay", a->replay,
                  "verification: each simulated candidate's boxes on each hypothesis, sampled at "
                  "HZ (serve's ?replay=1: 30), in the plan JSON's candidates (\"replay\")");
  app->add_option("--scene-out", a->scene_out,
                  "write the scene estimated from the depth image (scene JSON; MJCF beside it, "
                  ".xml) for simulate or MuJoCo's viewer");
  app->add_flag("--always-support", a->always_support, "leave out the no-support candidates");
  app->add_flag("--feasible-only", a->feasible_only,
                "score only feasible candidates (faster; infeasible ones get no r_c)");
  app->add_option("--threshold", a->threshold, "predicted C: p_C > threshold (0.4)");
  app->add_option("--max-risk", a->max_risk, "never choose r_c above this (1 = no limit)");
  app->add_option("--ranking", a->ranking,
                  "rc (the paper's r_c; the default), outcome (the outcome heads' risk) or auto "
                  "(the outcome risk where the model has outcome heads, else r_c)");
  app->add_option("--suction-mm", a->suction_mm, "suction cup diameter in mm (15)");
  app->add_option(
      "--config", a->config,
      "planner settings JSON (sections segmentation, feasibility; see docs/planner.md)");
  app->add_option("--out", a->out, "write the plan JSON here (default: stdout)");
  app->add_option("--images", a->images, "folder for segmentation/chosen/candidates pictures");
  app->add_flag("--timing", a->timing, "report milliseconds per stage");
  add_network_options(*app, a->device, a->threads, a->precision);
  app->add_option("--batch", a->batch, "candidates per network batch (16)");
  return {
      app, [a] {
        using Clock = std::chrono::steady_clock;
        const auto t0 = Clock::now();
        planner::PlannerConfig pc = planner_settings(a->config, a->suction_mm);
        pc.mode = a->mode == "target" ? planner::Mode::kTarget : planner::Mode::kSafest;
        if (a->target) pc.target = *a->target;
        if (!a->target_pixel.empty())
          pc.target_pixel = perception::parse_pixel(a->target_pixel, "--target-pixel");
        for (const std::string& x : a->excluded) {
          const auto colon = x.find(':');
          planner::ExcludedAction e;
          e.extract = perception::parse_pixel(x.substr(0, colon), "--exclude " + x);
          if (colon != std::string::npos)
            e.support = perception::parse_pixel(x.substr(colon + 1), "--exclude " + x);
          pc.excluded.push_back(e);
        }
        if (a->always_support) pc.no_support = false;
        if (a->feasible_only) pc.score_infeasible = false;
        if (a->threshold) pc.threshold = *a->threshold;
        if (a->max_risk) pc.max_risk = *a->max_risk;
        if (a->ranking) pc.ranking = *a->ranking;
        if (a->batch) pc.batch = *a->batch;
        pc.segmenter.threads = a->threads;
        if (a->verify) pc.verify.candidates = *a->verify;
        if (a->hypotheses) pc.verify.hypotheses.count = *a->hypotheses;
        if (a->hypotheses && !pc.verify.enabled()) throw Error("--hypotheses needs --verify K");
        if (a->replay) {
          if (!(*a->replay > 0 && *a->replay <= 1000))
            throw Error("--replay: the rate must be in (0, 1000] Hz");
          if (!pc.verify.enabled()) throw Error("--replay needs verification (--verify K > 0)");
          pc.verify.extraction.record_hz = *a->replay;
        }
        if (!a->objects.empty())
          for (const BoxType& b : load_object_set(a->objects).boxes)
            pc.segmenter.box_sizes.push_back(b.size);
        // Retrieve mode plans every candidate of the observation and of the predicted states;
        // its target is kept aside from the settings the planner checks.
        const bool retrieve = a->mode == "retrieve";
        planner::PlannerConfig retrieve_config;
        if (retrieve) {
          a->sequence.validate("plan");
          if (!pc.target && !pc.target_pixel)
            throw Error("--mode retrieve needs --target ID or --target-pixel U,V");
          retrieve_config = pc;
          pc.mode = planner::Mode::kSafest;
          pc.target.reset();
          pc.target_pixel.reset();
        }
        pc.validate("plan");
        model::set_threads(a->threads);

        planner::PlanInput in;
        if (!a->camera.empty()) in.camera = perception::load_camera(a->camera, &in.pose_known);
        std::optional<perception::DepthRange> range;
        if (!a->depth_range.empty()) {
          range = perception::parse_depth_range(a->depth_range, "--depth-range");
          pc.segmenter = perception::settings_for_8bit(pc.segmenter, *range);
        }
        in.depth = perception::load_depth(a->depth, range, in.camera.intrinsics);
        for (std::size_t i = 0; i < pc.excluded.size(); ++i) {
          const planner::ExcludedAction& e = pc.excluded[i];
          const cv::Rect image(0, 0, in.depth.cols, in.depth.rows);
          if (!image.contains(e.extract) || (e.support && !image.contains(*e.support)))
            throw Error("--exclude " + a->excluded[i] + ": outside the " +
                        std::to_string(in.depth.cols) + " x " + std::to_string(in.depth.rows) +
                        " image");
        }
        if (!a->mask.empty())
          in.instance = perception::load_instance_mask(a->mask, in.depth.size());
        const model::PrecisionChoice precision =
            model::choose_precision(a->precision, model::parse_device(a->device));
        planner::Planner planner(
            planner::network_scorer(a->model, a->device, pc.batch, true, precision.precision), pc);
        const double load_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();

        planner::Plan plan;
        Json j;
        if (retrieve) {
          const planner::SequencePlan sp =
              planner::plan_retrieve(planner, in, retrieve_config, a->sequence);
          plan = sp.first;
          plan.timing.load = load_ms;
          plan.timing.total = sp.ms + load_ms;
          j = planner::plan_to_json(plan, in, pc, {a->model, a->timing});
          j["mode"] = "retrieve";
          j["sequence"] = planner::sequence_to_json(sp, a->sequence);
        } else {
          plan = planner.plan(in);
          plan.timing.load = load_ms;
          plan.timing.total += load_ms;
          j = planner::plan_to_json(plan, in, pc, {a->model, a->timing});
        }
        FileBatch files;  // the plan file and the pictures appear together or not at all
        if (!a->out.empty()) files.add(a->out, j.dump(2) + "\n");
        if (!a->images.empty())
          planner::add_plan_pictures(files, a->images, plan, in, pc.threshold);
        if (!a->scene_out.empty()) {
          const Scene estimated =
              plan.picture ? plan.picture->at_rest()
                           : planner::build_picture(plan.segments, in.depth, plan.frame.camera,
                                                    planner::picture_settings(pc), 0)
                                 .at_rest();
          std::filesystem::path mjcf = a->scene_out;
          mjcf.replace_extension(".xml");
          files.add(a->scene_out, scene_file_text(estimated));
          files.add(mjcf, to_mjcf(estimated, pc.verify.physics));
        }
        files.commit();
        if (a->out.empty()) std::cout << j.dump(2) << "\n";
        // A one-line summary for people (stderr when the JSON goes to stdout).
        FILE* human = a->out.empty() ? stderr : stdout;
        if (const planner::Candidate* c = plan.chosen_candidate()) {
          std::fprintf(
              human, "plan: extract %d, support %s, r_c %.4f (%zu objects, %zu candidates)\n",
              c->pair.extract, c->pair.support ? std::to_string(*c->pair.support).c_str() : "none",
              c->risk, plan.segments.size(), plan.candidates.size());
          if (plan.verification && c->sim_risk)
            std::fprintf(
                human, "verify: simulated risk %.2f (%d candidates on %d hypotheses, %.0f ms%s)\n",
                *c->sim_risk, plan.verification->simulated, plan.verification->hypotheses,
                plan.verification->ms,
                plan.verification->deadline_hit ? ", stopped at the deadline" : "");
          if (plan.picture)
            std::fprintf(human,
                         "picture: %zu boxes (%d hidden), residual %.1f mm (%.1f before the fit), "
                         "%zu completions, %.0f ms\n",
                         plan.picture->estimate.boxes.size(),
                         int(std::count_if(plan.picture->estimate.boxes.begin(),
                                           plan.picture->estimate.boxes.end(),
                                           [](const auto& b) { return b.hidden; })),
                         plan.picture->estimate.residual_mm,
                         plan.picture->estimate.residual_before_mm,
                         plan.picture->completions.size(), plan.picture->ms);
          else if (plan.verification && plan.verification->deadline_hit)
            std::fprintf(human,
                         "verify: not verified, the network's choice (the deadline, %.0f ms, "
                         "passed before a candidate was simulated on every hypothesis)\n",
                         pc.verify.deadline_ms);
          else if (plan.verification)
            std::fprintf(human,
                         "verify: not verified, the network's choice (%d of %d hypotheses of the "
                         "estimated scene came to rest; --objects gives the estimate the box "
                         "sizes; %.0f ms)\n",
                         plan.verification->hypotheses, pc.verify.hypotheses.count,
                         plan.verification->ms);
        } else {
          std::fprintf(human, "plan: no safe action: %s\n", plan.no_action_reason.c_str());
        }
        if (retrieve && j["sequence"]["found"].get<bool>()) {
          std::fprintf(human,
                       "sequence: %zu actions, sum of r_c %.4f:", j["sequence"]["steps"].size(),
                       j["sequence"]["total_risk"].get<double>());
          for (const Json& s : j["sequence"]["steps"])
            std::fprintf(
                human, "  E %d S %s", s["extract"].get<int>(),
                s["support"].is_null() ? "-" : std::to_string(s["support"].get<int>()).c_str());
          std::fprintf(human, " (%d states planned)\n", j["sequence"]["states_planned"].get<int>());
        }
        if (a->timing) {
          const planner::Timing& t = plan.timing;
          std::fprintf(human,
                       "timing ms: load %.1f  segmentation %.1f  encoding %.1f  scoring %.1f  "
                       "verify %.1f  total %.1f\n",
                       t.load, t.segmentation, t.encoding, t.scoring, t.verify, t.total);
          std::fprintf(human, "precision %s\n", precision.reason.c_str());
        }
        return plan.chosen ? 0 : kExitNoSafeAction;
      }};
}

}  // namespace shelfpick::cli
