// The trial runner behind `shelfpick trial`: a policy's closed-loop trials (or sequence
// episodes) on a pool of workers, the summary table on stdout, the results as JSON and the
// Markdown report with pictures (docs/usage.md, "trial").
#pragma once

#include <cstdint>
#include <string>

#include "model/precision.hpp"
#include "planner/plan_config.hpp"
#include "planner/sequence.hpp"
#include "trial/trial.hpp"

namespace shelfpick::trial {

/// What one `trial` run does; the world, noise and mode are in TrialConfig, the planner's
/// settings in PlannerConfig.
struct RunnerConfig {
  /// trial::make_policy's / make_sequence_policy's names; "" = the mode's default: "verify" in
  /// safest and target mode (issue 39), "network" (the search) in retrieve and empty mode.
  std::string policy;
  std::string model;            ///< the network's model file
  std::string mode = "safest";  ///< safest, target, retrieve or empty
  int count = 6;                ///< objects per pile (for the tables)
  int trials = 200;
  int workers = 0;                   ///< parallel trials (0: every core)
  int examples = 3;                  ///< example trials with pictures in the report
  std::uint64_t seed = 1000000;      ///< trial i uses seed + i
  bool quiet = false;                ///< no progress line on a terminal
  planner::SequenceConfig sequence;  ///< retrieve: the network's search
  int max_actions = -1;              ///< retrieve: sequence.max_steps; empty: boxes + 3
  bool stop_on_block = false;        ///< retrieve, empty: a blocked pull ends the episode
  std::string report;                ///< folder for the Markdown report ("" = none)
  std::string json;                  ///< file for the results as JSON ("" = none)
};

/// Runs the trials, prints the summary (success with its 95 % Wilson interval, collapses,
/// blocked and unreachable choices, no-actions, decision time) and writes the JSON and the
/// report (atomically). Returns the exit status (0). Throws Error when no pile could be made.
/// The policy a run uses: config.policy, or the mode's default.
std::string policy_of(const RunnerConfig& config);

int run_trials(const RunnerConfig& config, const TrialConfig& trial,
               const planner::PlannerConfig& planner, const model::PrecisionChoice& precision);

}  // namespace shelfpick::trial
