// Candidate (E, S) pairs, the risk index and the choice of the action (the paper's
// "Manipulation Planning"): rank by predicted collapse area, skip infeasible candidates.
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace shelfpick::planner {

enum class Mode {
  kSafest,  ///< every ordered (E, S) of distinct segments, plus (E, no support) for every E
  kTarget,  ///< E fixed by the user; every S != E, plus no support
};

struct CandidatePair {
  int extract = 0;
  std::optional<int> support;  ///< nullopt = no support
  bool operator==(const CandidatePair& o) const {
    return extract == o.extract && support == o.support;
  }
};

/// Candidates over `segment_ids` (in that order). In target mode `target` must be one of them;
/// otherwise throws Error. `no_support` adds the (E, no support) candidates.
std::vector<CandidatePair> enumerate_candidates(const std::vector<int>& segment_ids, Mode mode,
                                                std::optional<int> target = std::nullopt,
                                                bool no_support = true);

/// r_c = area(p_C > threshold) / image area (p_C: CV_32FC1 in [0, 1]).
double risk_index(const cv::Mat& p_collapse, double threshold);
/// Mean of p_C over the image (the tie-breaker).
double mean_probability(const cv::Mat& p_collapse);

/// What ranks the candidates: the paper's r_c (mean p_C breaking ties), or the outcome risk
/// (r_c breaking ties).
enum class Ranking { kRc, kOutcome };
/// "rc" / "outcome".
const char* to_string(Ranking r);

/// The outcome risk of a candidate from its heads' probabilities p_k (model::kOutcomes'
/// order): 1 - prod_k (1 - p_k) over the heads used (the chance that the pull fails in one of
/// their ways, were they independent), plus rc_weight x r_c.
struct OutcomeRisk {
  bool collapse = true, blocked = true;
  /// The reach head counts too (false: the feasibility rules alone judge reach).
  bool unreachable = false;
  double rc_weight = 0;
  double operator()(const std::vector<double>& p, double rc) const;
};

struct RankedCandidate {
  CandidatePair pair;
  double risk = 0;          ///< r_c
  double mean_pc = 0;       ///< mean p_C
  double outcome_risk = 0;  ///< OutcomeRisk's value (Ranking::kOutcome)
  bool feasible = true;
  std::string infeasible_reason;  ///< empty when feasible
  bool scored = true;             ///< false: not scored (infeasible, --feasible-only); no r_c
};

struct Choice {
  std::vector<std::size_t> order;  ///< indices into the candidates, safest first
  std::optional<std::size_t> chosen;
  std::string no_action_reason;  ///< set when nothing is chosen
};

/// Ranks by r_c, then mean p_C (Ranking::kOutcome: by the outcome risk, then r_c, then mean
/// p_C), then (E, S) ids, unscored candidates last (by ids); chooses the first feasible scored
/// candidate whose r_c <= max_risk. Nothing is chosen (with the reason) when none qualifies.
Choice choose(const std::vector<RankedCandidate>& candidates, double max_risk,
              Ranking ranking = Ranking::kRc);

}  // namespace shelfpick::planner
