#include "trial/runner.hpp"

#include <unistd.h>
#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <thread>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "planner/report.hpp"
#include "train/plot.hpp"
#include "trial/sequence.hpp"
#include "trial/trial.hpp"

namespace shelfpick::trial {

namespace fs = std::filesystem;

namespace {

struct Summary {
  int trials = 0, successes = 0, acted = 0, any_free = 0, oracle_known = 0;
  std::map<int, int> collapsed;            // number of collapsed objects -> trials
  std::map<std::string, int> no_action;    // reason -> trials
  std::map<std::string, int> blocked;      // why the target did not come out -> trials
  std::map<std::string, int> unreachable;  // which tool could not reach, and why -> trials
  int chosen_blocked = 0, chosen_unreachable = 0;
  double decision_ms = 0;
};

std::string percent(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f%%", 100 * x);
  return b;
}

void write_example(const fs::path& dir, const std::string& p, const TrialOutcome& t,
                   double threshold) {
  write_trial_pictures(dir, p, t, t.camera);
  if (t.decision.plan) {
    planner::PlanInput in;
    in.depth = t.observation.depth;
    in.camera = t.camera;
    write_png_atomic(dir / (p + "chosen.png"),
                     planner::PlanPainter(*t.decision.plan, in, threshold).chosen());
  }
}

/// Runs `one(i, worker)` for i in 0..trials-1 on `workers` threads; an Error thrown for trial i
/// goes into errors[i]. Shows progress on a terminal unless `quiet`. Returns the wall seconds.
template <typename One>
double run_pool(int trials, int workers, bool quiet, std::vector<std::string>& errors, One one) {
  errors.assign(trials, "");
  std::atomic<int> next{0}, done{0};
  const auto t0 = std::chrono::steady_clock::now();
  const auto seconds = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  auto work = [&](int w) {
    for (int i = next++; i < trials; i = next++) {
      try {
        one(i, w);
      } catch (const Error& e) {
        errors[i] = e.what();
      }
      ++done;
    }
  };
  std::vector<std::thread> pool;
  for (int w = 0; w < workers; ++w) pool.emplace_back(work, w);
  const bool tty = !quiet && isatty(fileno(stderr));
  while (tty && done < trials) {
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    std::fprintf(stderr, "\r  trials %d/%d  %.1f trials/s   ", done.load(), trials,
                 done / std::max(seconds(), 1e-9));
  }
  for (auto& t : pool) t.join();
  if (tty) std::fprintf(stderr, "\n");
  return seconds();
}

/// The fields of a run's JSON that say what ran: policy, mode, objects, count, style,
/// precision, model, seed.
Json run_json(const RunnerConfig& a, const TrialConfig& tc,
              const model::PrecisionChoice& precision) {
  Json j = {{"policy", a.policy},
            {"mode", a.mode},
            {"objects", tc.world.objects.name},
            {"count", a.count},
            {"style", tc.world.pile.style},
            {"precision", model::to_string(precision.precision)},
            {"model", a.model},
            {"seed", a.seed}};
  if (tc.sensor) j["sensor"] = to_json(*tc.sensor);  // absent: the simulator's camera
  return j;
}

int run_sequences(const RunnerConfig& a, const TrialConfig& tc, const planner::PlannerConfig& pc,
                  const model::PrecisionChoice& precision, int workers);

}  // namespace

std::string policy_of(const RunnerConfig& config) {
  if (!config.policy.empty()) return config.policy;
  return config.mode == "retrieve" || config.mode == "empty" ? "network" : "verify";
}

int run_trials(const RunnerConfig& config, const TrialConfig& tc, const planner::PlannerConfig& pc,
               const model::PrecisionChoice& precision) {
  RunnerConfig a = config;
  a.policy = policy_of(config);
  const int workers = std::max(
      1, std::min(a.trials, a.workers > 0 ? a.workers
                                          : static_cast<int>(std::thread::hardware_concurrency())));
  if (a.mode == "retrieve" || a.mode == "empty")
    return run_sequences(a, tc, pc, precision, workers);
  // One policy per worker (each its own network); made up front so errors surface here.
  std::vector<std::unique_ptr<Policy>> policies;
  for (int w = 0; w < workers; ++w)
    policies.push_back(make_policy(a.policy, a.model, pc, precision.precision));

  std::vector<std::optional<TrialOutcome>> outcomes(a.trials);
  std::vector<std::string> errors;
  const double wall = run_pool(a.trials, workers, a.quiet, errors, [&](int i, int w) {
    TrialOutcome t = run_trial(tc, *policies[w], a.seed + i);
    // Keep pictures' inputs only for the examples.
    if (i >= a.examples) t.decision.plan.reset();
    outcomes[i] = std::move(t);
  });

  Summary s;
  for (int i = 0; i < a.trials; ++i) {
    if (!outcomes[i]) {
      // A pile that could not be made is not a trial of the policy.
      s.no_action["pile not generated: " + errors[i]]++;
      continue;
    }
    const TrialOutcome& t = *outcomes[i];
    ++s.trials;
    s.successes += t.success;
    s.decision_ms += t.decision_ms;
    if (t.decision.any_collapse_free) {
      ++s.oracle_known;
      s.any_free += *t.decision.any_collapse_free;
    }
    if (t.result && !t.result->simulated) {
      ++s.chosen_unreachable;
      s.unreachable[t.result->access.why()]++;
    } else if (t.result) {
      ++s.acted;
      s.collapsed[static_cast<int>(t.result->collapsed.size())]++;
      if (t.result->blocked != sim::Blocked::no) {
        ++s.chosen_blocked;
        s.blocked[sim::to_string(t.result->blocked)]++;
      }
    } else {
      std::string r = t.decision.reason;
      if (r.rfind("no safe action", 0) == 0) r = "no safe action";
      s.no_action[r]++;
    }
  }
  if (s.trials == 0) throw Error("trial: no pile could be generated (see --count)");
  const auto [lo, hi] = wilson_interval(s.successes, s.trials);
  const double rate = double(s.successes) / s.trials;
  const double mean_ms = s.decision_ms / s.trials;
  std::printf(
      "trial: policy %s, mode %s, %d %s objects per pile (style %s), %d trials (seeds "
      "%llu..%llu)\n",
      a.policy.c_str(), a.mode.c_str(), a.count, tc.world.objects.name.c_str(),
      tc.world.pile.style.c_str(), s.trials, static_cast<unsigned long long>(a.seed),
      static_cast<unsigned long long>(a.seed + a.trials - 1));
  if (a.policy == "network" || a.policy == "nosupport")
    std::printf("precision     %s\n", precision.reason.c_str());
  std::printf("success       %d/%d = %s (95%% Wilson %s - %s)\n", s.successes, s.trials,
              percent(rate).c_str(), percent(lo).c_str(), percent(hi).c_str());
  std::printf("collapsed     ");
  for (const auto& [n, k] : s.collapsed) std::printf("%d objects: %d  ", n, k);
  std::printf("(%d executed)\n", s.acted);
  std::printf("chosen        %d blocked, %d unreachable (of %d trials)\n", s.chosen_blocked,
              s.chosen_unreachable, s.trials);
  for (const auto& [r, k] : s.blocked)
    std::printf("blocked       %d: %s (the target did not come out)\n", k, r.c_str());
  for (const auto& [r, k] : s.unreachable)
    std::printf("unreachable   %d: %s (not executed)\n", k, r.c_str());
  for (const auto& [r, k] : s.no_action) std::printf("no action     %d: %s\n", k, r.c_str());
  std::printf(
      "decision      %.1f ms mean (%.2f decisions/s per worker), wall %.1f s with %d "
      "workers\n",
      mean_ms, 1000 / std::max(mean_ms, 1e-9), wall, workers);
  if (s.oracle_known)
    std::printf("oracle        %d/%d scenes have a collapse-free candidate (%s)\n", s.any_free,
                s.oracle_known, percent(double(s.any_free) / s.oracle_known).c_str());

  Json j = run_json(a, tc, precision);
  j.update(Json{{"trials", s.trials},
                {"successes", s.successes},
                {"success_rate", rate},
                {"wilson95", {lo, hi}},
                {"mean_decision_ms", mean_ms},
                {"wall_s", wall},
                {"workers", workers}});
  Json col = Json::object();
  for (const auto& [n, k] : s.collapsed) col[std::to_string(n)] = k;
  j["collapsed_objects"] = col;
  Json na = Json::object();
  for (const auto& [r, k] : s.no_action) na[r] = k;
  j["no_action"] = na;
  Json bl = Json::object();
  for (const auto& [r, k] : s.blocked) bl[r] = k;
  j["blocked"] = bl;
  Json un = Json::object();
  for (const auto& [r, k] : s.unreachable) un[r] = k;
  j["unreachable"] = un;
  j["chosen_blocked"] = s.chosen_blocked;
  j["chosen_unreachable"] = s.chosen_unreachable;
  if (s.oracle_known)
    j["scenes_with_collapse_free_candidate"] = double(s.any_free) / s.oracle_known;
  if (!a.json.empty()) write_file_atomic(a.json, j.dump(2) + "\n");

  if (!a.report.empty()) {
    // The report folder accumulates: each run adds (or replaces) its cell — one row per
    // condition, one column per policy — in cells.json; table and chart cover them all.
    const fs::path dir = a.report;
    create_folder(dir);
    std::string condition = std::to_string(a.count) + " " + tc.world.objects.name;
    if (tc.world.pile.style != "flat") condition += " " + tc.world.pile.style;
    if (a.mode == "target") condition += ", target";
    std::string column = a.policy;
    if (a.policy == "network" || a.policy == "nosupport")
      column += " (" + fs::path(a.model).parent_path().filename().string() + ")";
    const std::string key = condition + " / " + column;
    std::string cell_id;
    for (char ch : key) cell_id += std::isalnum(static_cast<unsigned char>(ch)) ? ch : '_';
    Json cells =
        fs::exists(dir / "cells.json") ? read_json_file(dir / "cells.json") : Json::array();
    if (!cells.is_array()) throw Error((dir / "cells.json").string() + ": not a cell list");
    Json cell = {{"condition", condition},
                 {"policy", column},
                 {"id", cell_id},
                 {"successes", s.successes},
                 {"trials", s.trials},
                 {"rate", rate},
                 {"low", lo},
                 {"high", hi},
                 {"blocked", s.chosen_blocked},
                 {"unreachable", s.chosen_unreachable},
                 {"mean_decision_ms", mean_ms}};
    bool replaced = false;
    for (auto& c : cells)
      if (c["condition"] == condition && c["policy"] == column) c = cell, replaced = true;
    if (!replaced) cells.push_back(cell);
    write_file_atomic(dir / "cells.json", cells.dump(2) + "\n");
    std::vector<std::string> rows, cols;
    for (const auto& c : cells) {
      const std::string r = c["condition"], k = c["policy"];
      if (std::find(rows.begin(), rows.end(), r) == rows.end()) rows.push_back(r);
      if (std::find(cols.begin(), cols.end(), k) == cols.end()) cols.push_back(k);
    }
    std::string md =
        "# shelfpick trials\n\nSuccess % [95% Wilson interval] (successes / trials; "
        "chosen actions that were blocked, and that the tools could not reach).\n\n| "
        "condition |";
    std::string rule = "|---|";
    for (const auto& k : cols) md += " " + k + " |", rule += "---|";
    md += "\n" + rule + "\n";
    std::vector<Bar> bars;
    const cv::Scalar palette[] = {{60, 160, 60},  {200, 120, 40}, {60, 60, 200},
                                  {160, 60, 160}, {40, 170, 200}, {120, 120, 120}};
    for (const auto& r : rows) {
      md += "| " + r + " |";
      for (std::size_t ci = 0; ci < cols.size(); ++ci) {
        const Json* found = nullptr;
        for (const auto& c : cells)
          if (c["condition"] == r && c["policy"] == cols[ci]) found = &c;
        if (!found) {
          md += " - |";
          continue;
        }
        const Json& c = *found;
        md += " " + percent(c["rate"]) + " [" + percent(c["low"]) + ", " + percent(c["high"]) +
              "] (" + std::to_string(c["successes"].get<int>()) + "/" +
              std::to_string(c["trials"].get<int>()) +
              (c.contains("blocked")
                   ? "; blocked " + std::to_string(c["blocked"].get<int>()) + ", unreachable " +
                         std::to_string(c["unreachable"].get<int>())
                   : std::string()) +
              ") |";
        std::string label = cols[ci];         // short in the chart: "network (lite-various)"
        const auto paren = label.find(" (");  // -> "network/various"
        if (paren != std::string::npos) {
          std::string model = label.substr(paren + 2, label.size() - paren - 3);
          if (model.rfind("lite-", 0) == 0) model = model.substr(5);
          label = label.substr(0, paren) + "/" + model;
        }
        bars.push_back({r + ": " + label, c["rate"], c["low"], c["high"], palette[ci % 6]});
      }
      md += "\n";
    }
    write_png_atomic(dir / "success.png",
                     bar_chart("success rate (95% Wilson)", bars,
                               {std::max(640, 190 * static_cast<int>(bars.size())), 400}));
    md += "\n![](success.png)\n\n## Example trials\n\n";
    // This run's examples (pictures named by cell); earlier runs' sections are kept.
    std::string examples;
    for (int i = 0; i < std::min(a.examples, a.trials); ++i) {
      if (!outcomes[i]) continue;
      const TrialOutcome& t = *outcomes[i];
      const std::string p = cell_id + "_trial" + std::to_string(i) + "_";
      write_example(dir, p, t, pc.threshold);
      examples += "#### Trial " + std::to_string(i) + " (seed " + std::to_string(t.seed) +
                  "): " + (t.success ? "success" : "failure") + "\n\n";
      if (t.result && !t.result->simulated) {
        examples += "Extract object " + std::to_string(t.result->target) + ", support " +
                    (t.result->support ? std::to_string(*t.result->support) : "none") +
                    ": unreachable (" + t.result->access.why() + "), not executed.\n\n";
      } else if (t.result) {
        examples += "Extract object " + std::to_string(t.result->target) + ", support " +
                    (t.result->support ? std::to_string(*t.result->support) : "none") +
                    "; collapsed: " + std::to_string(t.result->collapsed.size()) +
                    (t.result->blocked != sim::Blocked::no
                         ? std::string("; blocked: ") + sim::to_string(t.result->blocked)
                         : std::string()) +
                    ".\n\n";
      } else {
        examples += "No action: " + t.decision.reason + ".\n\n";
      }
      examples += "| observation | chosen | before | after |\n|---|---|---|---|\n| ![](" + p +
                  "observation.png) | " +
                  (t.decision.plan ? "![](" + p + "chosen.png)" : std::string("-")) + " | ![](" +
                  p + "before.png) | ![](" + p + "after.png) |\n\n";
    }
    write_file_atomic(dir / ("examples_" + cell_id + ".md"), "### " + key + "\n\n" + examples);
    for (const auto& c : cells) {
      const fs::path f = dir / ("examples_" + c["id"].get<std::string>() + ".md");
      if (fs::exists(f)) md += read_file(f);
    }
    write_file_atomic(dir / "report.md", md);
    std::printf("report        %s (%zu cells)\n", (dir / "report.md").string().c_str(),
                cells.size());
  }
  return 0;
}

namespace {

int run_sequences(const RunnerConfig& a, const TrialConfig& tc, const planner::PlannerConfig& pc,
                  const model::PrecisionChoice& precision, int workers) {
  a.sequence.validate("trial");
  SequenceTrialConfig sc;
  sc.trial = tc;
  sc.task = a.mode == "retrieve" ? Task::kRetrieve : Task::kEmpty;
  sc.trial.mode = planner::Mode::kSafest;
  sc.max_actions = a.max_actions >= 0           ? a.max_actions
                   : sc.task == Task::kRetrieve ? a.sequence.max_steps
                                                : 3;
  if (sc.max_actions < 1) throw Error("--max-actions: must be >= 1");
  sc.replan_after_block = !a.stop_on_block;
  std::vector<std::unique_ptr<Policy>> policies;
  for (int w = 0; w < workers; ++w)
    policies.push_back(
        make_sequence_policy(a.policy, sc.task, a.model, pc, a.sequence, precision.precision));
  std::vector<std::optional<SequenceOutcome>> outcomes(a.trials);
  std::vector<std::string> errors;
  const double wall = run_pool(a.trials, workers, a.quiet, errors, [&](int i, int w) {
    SequenceOutcome t = run_sequence_trial(sc, *policies[w], a.seed + i);
    if (i >= a.examples)
      for (auto& s : t.steps) s.decision.plan.reset();
    outcomes[i] = std::move(t);
  });

  int n = 0, successes = 0, removed = 0, before_collapse = 0, collapses = 0, actions = 0;
  int blocked = 0, blocked_episodes = 0, unreachable = 0;
  std::map<std::string, int> ends, not_made;
  std::map<int, int> lengths;  // actions executed -> trials
  std::vector<double> step_ms;
  for (int i = 0; i < a.trials; ++i) {
    if (!outcomes[i]) {
      not_made["pile not generated: " + errors[i]]++;
      continue;
    }
    const SequenceOutcome& t = *outcomes[i];
    ++n;
    successes += t.success;
    removed += t.removed;
    before_collapse += t.removed_before_collapse;
    collapses += t.collapses;
    blocked += t.blocked;
    blocked_episodes += t.blocked > 0;
    unreachable += t.unreachable;
    int acted = 0;
    for (const auto& s : t.steps) {
      step_ms.push_back(s.decision_ms);
      acted += s.result.has_value() && s.result->simulated;
    }
    actions += acted;
    lengths[acted]++;
    std::string e = t.end;
    const auto colon = e.find(": ");
    if (e.rfind("no action", 0) == 0 && colon != std::string::npos) {
      const auto second = e.find(": ", colon + 2);  // "no action: no safe sequence: ..."
      if (second != std::string::npos) e = e.substr(0, second);
    }
    ends[e]++;
  }
  if (n == 0) throw Error("trial: no pile could be generated (see --count)");
  std::sort(step_ms.begin(), step_ms.end());
  const auto pct = [&](double q) {
    return step_ms.empty() ? 0.0
                           : step_ms[std::min(step_ms.size() - 1,
                                              static_cast<std::size_t>(q * step_ms.size()))];
  };
  double mean_ms = 0;
  for (double m : step_ms) mean_ms += m;
  mean_ms /= std::max<std::size_t>(1, step_ms.size());
  const auto [lo, hi] = wilson_interval(successes, n);
  const double rate = double(successes) / n;
  std::printf(
      "trial: policy %s, mode %s, %d %s objects per pile (style %s), %d trials (seeds "
      "%llu..%llu), at most %s%d actions\n",
      a.policy.c_str(), a.mode.c_str(), a.count, tc.world.objects.name.c_str(),
      tc.world.pile.style.c_str(), n, static_cast<unsigned long long>(a.seed),
      static_cast<unsigned long long>(a.seed + a.trials - 1),
      sc.task == Task::kEmpty ? "the boxes + " : "", sc.max_actions);
  const bool searches =
      a.policy == "lookahead" || (a.policy == "network" && sc.task == Task::kRetrieve);
  if (searches)
    std::printf("search        %d steps, beam %d, risk budget %s\n", a.sequence.max_steps,
                a.sequence.beam, number_text(a.sequence.risk_budget).c_str());
  if (a.policy == "network" || a.policy == "greedy" || a.policy == "nosupport" ||
      a.policy == "lookahead")
    std::printf("precision     %s\n", precision.reason.c_str());
  std::printf("%s %d/%d = %s (95%% Wilson %s - %s)\n",
              sc.task == Task::kRetrieve ? "success      " : "full clear   ", successes, n,
              percent(rate).c_str(), percent(lo).c_str(), percent(hi).c_str());
  std::printf("removed       %.2f boxes per pile, %.2f before the first collapse (of %d)\n",
              double(removed) / n, double(before_collapse) / n, a.count);
  std::printf("collapses     %.2f per pile (actions after which something collapsed)\n",
              double(collapses) / n);
  std::printf("blocked       %d pulls in %d piles (%s)\n", blocked, blocked_episodes,
              sc.replan_after_block ? "planned again without the blocked action"
                                    : "--stop-on-block: the episode ended");
  std::printf("unreachable   %d chosen actions (each ended its episode, not executed)\n",
              unreachable);
  std::printf("actions       %.2f per pile:", double(actions) / n);
  for (const auto& [k, c] : lengths) std::printf("  %d: %d", k, c);
  std::printf("\n");
  for (const auto& [e, c] : ends) std::printf("ended         %d: %s\n", c, e.c_str());
  for (const auto& [e, c] : not_made) std::printf("not made      %d: %s\n", c, e.c_str());
  std::printf(
      "decision      %.1f ms mean per step, p95 %.1f, max %.1f (%zu steps); wall %.1f s "
      "with %d workers\n",
      mean_ms, pct(0.95), pct(1.0), step_ms.size(), wall, workers);
  Json j = run_json(a, tc, precision);
  j.update(Json{{"trials", n},
                {"max_actions", sc.max_actions},
                {"successes", successes},
                {"success_rate", rate},
                {"wilson95", {lo, hi}},
                {"removed_per_pile", double(removed) / n},
                {"removed_before_first_collapse", double(before_collapse) / n},
                {"collapses_per_pile", double(collapses) / n},
                {"actions_per_pile", double(actions) / n},
                {"blocked_pulls", blocked},
                {"unreachable_actions", unreachable},
                {"replan_after_block", sc.replan_after_block},
                {"mean_decision_ms_per_step", mean_ms},
                {"p95_decision_ms_per_step", pct(0.95)},
                {"wall_s", wall},
                {"workers", workers}});
  if (searches)
    j["search"] = {{"max_steps", a.sequence.max_steps},
                   {"beam", a.sequence.beam},
                   {"risk_budget", a.sequence.risk_budget}};
  Json je = Json::object();
  for (const auto& [e, c] : ends) je[e] = c;
  j["ended"] = je;
  if (!a.json.empty()) write_file_atomic(a.json, j.dump(2) + "\n");
  if (!a.report.empty()) {
    const fs::path dir = a.report;
    create_folder(dir);
    std::string md = "# shelfpick " + a.mode + " trials: " + a.policy + ", " +
                     std::to_string(a.count) + " " + tc.world.objects.name + "\n\n" +
                     (sc.task == Task::kRetrieve ? "Success" : "Full clear") + " " + percent(rate) +
                     " [" + percent(lo) + ", " + percent(hi) + "] (" + std::to_string(successes) +
                     "/" + std::to_string(n) + "); " + number_text(double(before_collapse) / n) +
                     " boxes removed before the first collapse per pile.\n\n";
    for (int i = 0; i < std::min(a.examples, a.trials); ++i) {
      if (!outcomes[i]) continue;
      const std::string p = "trial" + std::to_string(i) + "_strip.png";
      write_png_atomic(dir / p, sequence_strip(*outcomes[i], tc.world.camera, pc.threshold));
      md += "## Trial " + std::to_string(i) + " (seed " + std::to_string(outcomes[i]->seed) +
            "): " + outcomes[i]->end + "\n\n" + sequence_caption(*outcomes[i]) + "\n\n![](" + p +
            ")\n\n";
    }
    write_file_atomic(dir / "report.md", md);
    std::printf("report        %s\n", (dir / "report.md").string().c_str());
  }
  return 0;
}

}  // namespace

}  // namespace shelfpick::trial
