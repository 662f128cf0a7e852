// Retrieve mode: a short sequence of (E, S) actions that ends with the target out, searched with
// the network's r_c a few steps ahead (beam search). The boxes taken out before the target are
// predicted away by "virtual removal": their pixels become the empty shelf seen by the same
// camera (what is behind them is unknown until the camera looks again), and the next step is
// planned on that image with the remaining segments. Only the first action is meant to be
// executed: the robot observes again and plans again (closed loop).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "common/json_util.hpp"
#include "planner/planner.hpp"

namespace shelfpick::planner {

struct SequenceConfig {
  int max_steps = 3;  ///< actions in a sequence, the target's included (1 = one action)
  int beam = 3;       ///< predicted states kept at each step
  /// The sum of r_c a sequence may have; the safest sequence above it is not chosen.
  double risk_budget = 0.15;
  /// Added to a sequence's cost per action: between equally safe sequences, the shorter.
  double step_cost = 0.002;
  /// How the next state is predicted: "virtual" (the removed box's pixels become empty shelf;
  /// nothing moves) or "simulate" (the scene estimated from the observation, the action
  /// simulated in it, the rest settled, the new state rendered by the observation's camera and
  /// planned on: planner.config().verify's simulator, estimate and tools).
  std::string predict = "virtual";
  /// With predict "simulate": a step the simulation shows not collapse-free (collapse, blocked,
  /// unreachable) costs this much more than its r_c (0: r_c alone decides).
  double sim_penalty = 1.0;
  /// With predict "simulate": children simulated per state kept (the cheapest by r_c first).
  int simulate_per_state = 2;
  void validate(const std::string& context) const;
};

/// One action of a sequence, in the segments of the observation planned on.
struct SequenceStep {
  CandidatePair pair;
  double risk = 0;  ///< r_c predicted for this action in its (predicted) state
  /// predict "simulate": the simulated verdict of this action in its predicted state.
  std::string sim_verdict;
  std::optional<ToolPoint> suction, support;
};

struct SequencePlan {
  Plan first;                 ///< the plan on the observation itself (safest mode: every candidate)
  std::optional<int> target;  ///< the target segment
  std::vector<SequenceStep> steps;  ///< the safest sequence found (empty: none within budget)
  double total_risk = 0;            ///< sum of the steps' r_c
  std::string no_action_reason;
  int states_planned = 0;  ///< plans run (the observation's and the predicted states')
  int simulated = 0;       ///< predict "simulate": actions simulated
  double ms = 0;           ///< the whole search
  bool found() const { return !steps.empty(); }
};

/// The depth image after segment `removed`'s pixels are taken away: the empty shelf of `camera`
/// there (CV_16UC1 mm).
cv::Mat remove_segment(const cv::Mat& depth, const cv::Mat& segment_mask,
                       const cv::Mat& empty_shelf);

/// Searches sequences for the target: a pixel on it (input.target_pixel, else
/// config.target_pixel; a pixel on no segment takes the nearest segment within 8 px) or its
/// segment id (config.target), as target mode takes it; `config`'s mode is not used. Throws Error
/// for an input the planner cannot plan on, or no such target.
SequencePlan plan_retrieve(const Planner& planner, const PlanInput& input,
                           const PlannerConfig& config, const SequenceConfig& sequence);

/// The state after `extract` (held `support`) is taken out of `scene` in the simulator: the
/// other boxes where the extraction left them (settled), the target gone. `ids` follows the
/// objects (the removed one erased). Returns the extraction's result.
sim::ExtractionResult simulate_removal(Scene& scene, std::vector<int>& ids, int extract,
                                       std::optional<int> support, const VerifyConfig& config);

/// Empty mode's look-ahead: the safest sequence of min(sequence.max_steps, segments) removals
/// of any boxes (the same beam search without a target); its first action is the one to take.
SequencePlan plan_empty(const Planner& planner, const PlanInput& input, const PlannerConfig& config,
                        const SequenceConfig& sequence);

/// The plan JSON's "sequence" (docs/plan.schema.json): found, the search settings, total_risk,
/// states_planned, ms and the steps (extract, support, risk), the first the action to execute.
Json sequence_to_json(const SequencePlan& plan, const SequenceConfig& config);

}  // namespace shelfpick::planner
