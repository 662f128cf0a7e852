// The decision benchmark's measure (issue 38): a pile is planned, every candidate of it is
// simulated on the true scene by the trials' judge, and the planner's choice is classified
// against that truth: collapse-free, or lost to the ranking, to the feasibility rules, to the
// segmentation, or because no candidate is free at all; with the score's AUC for free against
// not free. `shelfpick_bench_decisions` runs it per cell (docs/benchmarks.md).
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "planner/planner.hpp"
#include "trial/trial.hpp"

namespace shelfpick::trial {

/// The judge's verdict on one (extract, support) action of the true scene.
struct CandidateTruth {
  int extract = -1;
  std::optional<int> support;
  /// "free" (target out, nothing else collapsed), "collapse", "blocked", "unreachable" (the
  /// tools cannot reach: not simulated), "not removed" or "unstable".
  std::string verdict;
  bool free() const { return verdict == "free"; }
};

/// Every candidate the oracle considers: each extract in `extracts`, with no support and with
/// each other object of `visible`, simulated by `config`'s judge (physics, extraction).
std::vector<CandidateTruth> simulate_candidates(const Scene& scene,
                                                const std::vector<int>& extracts,
                                                const std::vector<int>& visible,
                                                const TrialConfig& config);

/// The verdict of an executed extraction, as CandidateTruth::verdict.
std::string verdict_of(const sim::ExtractionResult& r);

/// One plan against the truth.
struct DecisionResult {
  bool any_free = false;  ///< some candidate of the truth is free
  /// "free" (the choice is free), "no free candidate" (none is), or the loss: "ranking" (a
  /// free candidate was feasible by the rules but ranked below the choice, or nothing was
  /// chosen though one was), "feasibility" (every free candidate the segments allow was
  /// rejected by the rules) or "segmentation" (the segments allow no free candidate, or the
  /// choice's segments are not one object each).
  std::string outcome;
  /// The choice's truth verdict, "no action", or "unmapped" (its segments are not objects).
  std::string chosen;
  /// Per scored candidate whose segments are one object each: the planner's ranking score
  /// (r_c or the outcome risk, Plan::ranking; lower is safer), truly free, feasible by the
  /// rules.
  struct Scored {
    double score = 0;
    bool free = false, feasible = false;
  };
  std::vector<Scored> scored;
};

/// The ranking score of a candidate (lower is safer): r_c, or the outcome risk.
double ranking_score(const planner::Candidate& c, planner::Ranking ranking);

/// Classifies `plan` (made on `obs`, whose instance map maps segments to objects) against
/// `truth`.
DecisionResult classify_decision(const planner::Plan& plan, const Observation& obs,
                                 const std::vector<CandidateTruth>& truth);

/// Area under the ROC curve of a score that should be lower for the positives: the chance that
/// a random positive scores below a random negative, ties counting one half. NaN without a
/// positive or a negative.
double auc_lower_is_positive(const std::vector<std::pair<double, bool>>& score_positive);

/// A cell's totals.
struct DecisionCell {
  int piles = 0, with_free = 0, free_chosen = 0;
  std::map<std::string, int> losses;  ///< ranking, feasibility, segmentation (piles with_free)
  int no_free = 0;                    ///< piles without a free candidate
  int chosen_blocked = 0, chosen_unreachable = 0, no_action = 0;
  std::vector<std::pair<double, bool>> all, feasible;  ///< AUC inputs
  void add(const DecisionResult& r);
  double auc_all() const { return auc_lower_is_positive(all); }
  double auc_feasible() const { return auc_lower_is_positive(feasible); }
};

}  // namespace shelfpick::trial
