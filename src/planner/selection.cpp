#include "planner/selection.hpp"

#include <algorithm>
#include <cstdio>
#include <numeric>

#include "common/error.hpp"

namespace shelfpick::planner {

std::vector<CandidatePair> enumerate_candidates(const std::vector<int>& ids, Mode mode,
                                                std::optional<int> target, bool no_support) {
  std::vector<int> extracts = ids;
  if (mode == Mode::kTarget) {
    if (!target) throw Error("target mode needs a target id");
    if (std::find(ids.begin(), ids.end(), *target) == ids.end())
      throw Error("--target " + std::to_string(*target) + ": no such object among the " +
                  std::to_string(ids.size()) + " segments");
    extracts = {*target};
  }
  std::vector<CandidatePair> out;
  for (int e : extracts) {
    if (no_support) out.push_back({e, std::nullopt});
    for (int s : ids)
      if (s != e) out.push_back({e, s});
  }
  return out;
}

double risk_index(const cv::Mat& p, double threshold) {
  if (p.empty() || p.type() != CV_32FC1) throw Error("risk index: p_C must be a float image");
  return static_cast<double>(cv::countNonZero(p > threshold)) / static_cast<double>(p.total());
}

double mean_probability(const cv::Mat& p) { return cv::mean(p)[0]; }

const char* to_string(Ranking r) { return r == Ranking::kRc ? "rc" : "outcome"; }

double OutcomeRisk::operator()(const std::vector<double>& p, double rc) const {
  const bool use[3] = {collapse, blocked, unreachable};
  double ok = 1;
  for (std::size_t k = 0; k < p.size() && k < 3; ++k)
    if (use[k]) ok *= 1 - p[k];
  return 1 - ok + rc_weight * rc;
}

Choice choose(const std::vector<RankedCandidate>& c, double max_risk, Ranking ranking) {
  Choice out;
  out.order.resize(c.size());
  std::iota(out.order.begin(), out.order.end(), 0);
  const bool by_outcome = ranking == Ranking::kOutcome;
  std::stable_sort(out.order.begin(), out.order.end(), [&](std::size_t a, std::size_t b) {
    if (c[a].scored != c[b].scored) return c[a].scored;
    if (by_outcome && c[a].scored && c[a].outcome_risk != c[b].outcome_risk)
      return c[a].outcome_risk < c[b].outcome_risk;
    if (c[a].scored && c[a].risk != c[b].risk) return c[a].risk < c[b].risk;
    if (c[a].scored && c[a].mean_pc != c[b].mean_pc) return c[a].mean_pc < c[b].mean_pc;
    if (c[a].pair.extract != c[b].pair.extract) return c[a].pair.extract < c[b].pair.extract;
    return c[a].pair.support.value_or(-1) < c[b].pair.support.value_or(-1);
  });
  bool any_feasible = false;
  for (std::size_t i : out.order) {
    if (!c[i].feasible || !c[i].scored) continue;
    any_feasible = true;
    if (c[i].risk <= max_risk) {
      out.chosen = i;
      return out;
    }
  }
  if (c.empty())
    out.no_action_reason = "no candidates";
  else if (!any_feasible)
    out.no_action_reason = "no candidate is feasible";
  else {
    char buf[128];
    std::snprintf(buf, sizeof buf, "every feasible candidate has r_c above the maximum %.3f",
                  max_risk);
    out.no_action_reason = buf;
  }
  return out;
}

}  // namespace shelfpick::planner
