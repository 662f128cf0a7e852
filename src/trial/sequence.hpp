// Closed-loop sequences in simulation (issue 20): retrieve one target by as many actions as the
// policy takes (each observed and decided anew), or empty the shelf one action at a time. Boxes
// taken out, and boxes that fell off the shelf, leave the scene; the rest stay where the
// extraction left them.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "planner/sequence.hpp"
#include "trial/trial.hpp"

namespace shelfpick::trial {

enum class Task {
  kRetrieve,  ///< the target (drawn as in target mode) out, nothing collapsed on the way
  kEmpty,     ///< every box out, one action at a time
};

struct SequenceTrialConfig {
  TrialConfig trial;
  Task task = Task::kRetrieve;
  int max_actions = 3;  ///< retrieve: actions executed at most; empty: boxes + this many
  /// A blocked pull (the target did not come out) with nothing collapsed: the episode goes on,
  /// that (extract, support) action excluded from later decisions (it counts as an action).
  /// false: the episode ends there.
  bool replan_after_block = true;
};

struct StepRecord {
  Scene before;
  std::vector<int> ids;  ///< the first scene's id of each object of `before`
  Observation observation;
  Decision decision;
  std::optional<int> target;  ///< retrieve: the target's id in `before`
  std::optional<sim::ExtractionResult> result;
  /// The step's objects in the ids of the first scene (the pile as made).
  std::optional<int> extract_original, support_original;
  std::vector<int> collapsed_original;
  double decision_ms = 0;
};

struct SequenceOutcome {
  std::uint64_t seed = 0;
  Scene initial;
  std::optional<int> target;  ///< retrieve: in the first scene's ids
  std::vector<StepRecord> steps;
  bool success = false;  ///< retrieve: target out, no collapse; empty: every box out, none
  int removed = 0;       ///< boxes taken out by the robot
  int removed_before_collapse = 0;
  int collapses = 0;    ///< actions after which something collapsed
  int blocked = 0;      ///< pulls that did not take their box out
  int unreachable = 0;  ///< chosen actions the tools could not reach (the episode ends there)
  std::string end;      ///< why the episode ended
};

/// A policy for `task`. Retrieve: "network" searches sequences (planner::plan_retrieve with
/// `sequence`), "greedy" is today's planner (the target's safest action at once). Empty:
/// "network" and "greedy" are today's planner (the safest action of all, one at a time),
/// "lookahead" searches the next removals (planner::plan_empty). Both: "oracle" searches
/// simulated sequences on the true state; the others as make_policy. Actions in
/// TrialContext::excluded are never chosen by the planner-based ones.
std::unique_ptr<Policy> make_sequence_policy(const std::string& name, Task task,
                                             const std::string& model,
                                             const planner::PlannerConfig& planner_config,
                                             const planner::SequenceConfig& sequence,
                                             model::Precision precision);

SequenceOutcome run_sequence_trial(const SequenceTrialConfig& config, const Policy& policy,
                                   std::uint64_t seed);

/// A strip of an episode for reports, one frame per step: above, the observation with the
/// chosen action (E green, S blue, predicted C red when the policy planned); below, the objects
/// after the action (the box taken out carried away); a caption line with the step and its
/// verdict. BGR.
cv::Mat sequence_strip(const SequenceOutcome& outcome, const CameraConfig& camera,
                       double threshold);
/// One line per step: "1. extract 3, support 0: collapse-free (412 ms)".
std::string sequence_caption(const SequenceOutcome& outcome);

}  // namespace shelfpick::trial
