// Physics verification of a plan (plan --verify K): the K candidates the network ranks safest
// are simulated on H hypotheses of the scene estimated from the depth image
// (perception/box_estimate.hpp), each settled first; a candidate's simulated risk is the
// fraction of hypotheses in which it collapses, is blocked or cannot be reached by the tools
// (sim/access.hpp). The plan then chooses by that risk, r_c breaking ties.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "perception/box_estimate.hpp"
#include "perception/scene_fit.hpp"
#include "scene/physics_settings.hpp"
#include "sim/world.hpp"

namespace shelfpick::planner {

/// Boxes the camera cannot see (planner/picture.hpp): where the fitted estimate, released,
/// moves a seen box, hidden boxes are proposed under it.
struct CompletionConfig {
  bool enabled = true;
  /// A seen box that moves farther than this (m) on its way to rest needs support.
  double motion_m = 0.004;
  int max_completions = 3;  ///< completions kept (the estimate without hidden boxes counts)
  int proposals = 3;        ///< hidden boxes tried per box that needs support
  /// A completion's weight: exp(-(the farthest a seen box moves to rest) / this).
  double weight_motion_m = 0.003;
  void validate(const std::string& context) const;
};

struct VerifyConfig {
  int candidates = 0;  ///< K: the network's best feasible candidates simulated (0 = off)
  /// When none of the K is safe in every hypothesis, the next K are simulated too, up to this
  /// many in all (0: 2 K).
  int max_candidates = 0;
  /// Every candidate whose r_c is within this of the best one's is simulated too (up to
  /// max_candidates): the network cannot tell them apart (issue 39: most wrong choices are
  /// ties at r_c ~ 0). 0: the first K only.
  double margin = 0.02;
  /// Candidates beyond the first K are simulated only while the verification has taken less
  /// than this (ms, wall time; 0: no limit).
  double time_budget_ms = 600;
  /// The verification's deadline (ms, wall time, from the start of the picture; 0: none): no
  /// hypothesis is settled and no candidate simulated after it, and a candidate not simulated
  /// on every hypothesis by then is left unverified. The plan says how much it verified.
  double deadline_ms = 2000;
  perception::HypothesisConfig hypotheses;  ///< H and the spread of the poses
  perception::BoxEstimateConfig estimate;   ///< box sizes (plan --objects), tolerances
  perception::FitConfig fit;                ///< render and compare
  CompletionConfig completion;              ///< boxes the camera cannot see
  /// How each hypothesis comes to rest before anything is pulled: "held" (the estimate at rest:
  /// sim::HeldSettleConfig's staged release, then free settling until at rest; a hypothesis
  /// still moving at the end is left out) or "free" (issue 32: settled freely at most
  /// settle_time_s, whatever its state at the end).
  std::string settle = "held";
  sim::HeldSettleConfig held;
  double settle_time_s = 0.5;  ///< "free": each hypothesis settles at most this long (s) first
  /// A hypothesis in which a box moves farther than this (m) while settling is left out.
  /// 0 (the default since issue 39): kept whatever moved, since the held settling brings it
  /// to rest near the estimate (issue 32's free settling used 0.005).
  double max_settle_motion_m = 0;
  /// A candidate whose simulated risk is above this is never chosen (1: the least risky is).
  double max_risk = 1.0;
  int threads = 2;         ///< hypotheses simulated in parallel
  std::uint64_t seed = 0;  ///< of the hypotheses' draws
  PhysicsSettings physics;
  sim::ExtractionConfig extraction;  ///< its tools: the planner's (tool_model of feasibility)
  bool enabled() const { return candidates > 0; }
  void validate(const std::string& context) const;
};

/// One hypothesis settled: the scene the candidates start from.
struct SettledHypothesis {
  Scene scene;
  bool at_rest = false;
  double moved_m = 0;         ///< the farthest a box moved while settling
  std::vector<double> moved;  ///< how far each box moved while settling (m), by object
  double ms = 0;              ///< the settling's wall time
  bool usable = true;         ///< false: it blew up, a box left the shelf or moved too far settling
};

/// Hypothesis `index` of `estimate` (perception::hypothesis), settled in the simulator.
SettledHypothesis settle_hypothesis(const perception::SceneEstimate& estimate,
                                    const VerifyConfig& config, int index);

/// The simulated outcome of one action on one settled scene: "collapse-free", "collapse",
/// "blocked" or "unreachable" (the extraction's verdict; "unstable" if MuJoCo blew up).
struct SimulatedAction {
  std::string verdict;
  std::vector<int> collapsed;  ///< estimated object ids
  sim::Trajectory trajectory;  ///< with config.extraction.record_hz (a replay)
  bool safe() const { return verdict == "collapse-free"; }
};
SimulatedAction simulate_action(const Scene& scene, int extract, std::optional<int> support,
                                const VerifyConfig& config);

/// Runs work(0 .. jobs - 1) on up to `threads` threads (the calling one among them).
void parallel_jobs(int threads, int jobs, const std::function<void(int)>& work);

}  // namespace shelfpick::planner
