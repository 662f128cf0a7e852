#include "trial/decisions.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace shelfpick::trial {

std::string verdict_of(const sim::ExtractionResult& r) {
  if (r.success()) return "free";  // the trials' success: reached, out, nothing collapsed
  if (!r.simulated) return "unreachable";
  if (r.blocked != sim::Blocked::no) return "blocked";
  if (!r.collapsed.empty()) return "collapse";
  return "not removed";
}

std::vector<CandidateTruth> simulate_candidates(const Scene& scene,
                                                const std::vector<int>& extracts,
                                                const std::vector<int>& visible,
                                                const TrialConfig& config) {
  std::vector<CandidateTruth> out;
  sim::World world(scene, config.world.physics);
  for (int e : extracts) {
    std::vector<std::optional<int>> supports = {std::nullopt};
    for (int s : visible)
      if (s != e) supports.push_back(s);
    for (const auto& s : supports) {
      CandidateTruth t{e, s, ""};
      try {
        t.verdict = verdict_of(world.extract(e, s, config.world.extraction));
      } catch (const sim::UnstableSimulation&) {
        t.verdict = "unstable";
      }
      out.push_back(t);
    }
  }
  return out;
}

double ranking_score(const planner::Candidate& c, planner::Ranking ranking) {
  return ranking == planner::Ranking::kOutcome ? c.outcome_risk : c.risk;
}

DecisionResult classify_decision(const planner::Plan& plan, const Observation& obs,
                                 const std::vector<CandidateTruth>& truth) {
  DecisionResult r;
  for (const auto& t : truth) r.any_free = r.any_free || t.free();
  std::map<int, std::optional<int>> object;  // segment -> scene object
  for (const auto& s : plan.segments) object[s.id] = object_of_segment(s.mask, obs.instance);
  // The truth of a plan candidate, when its segments are one object each.
  const auto truth_of = [&](const planner::CandidatePair& p) -> const CandidateTruth* {
    const std::optional<int> e = object.at(p.extract);
    std::optional<int> s;
    if (!e) return nullptr;
    if (p.support) {
      s = object.at(*p.support);
      if (!s || *s == *e) return nullptr;
    }
    for (const auto& t : truth)
      if (t.extract == *e && t.support == s) return &t;
    return nullptr;
  };
  bool free_allowed = false, free_feasible = false;
  for (const auto& c : plan.candidates) {
    const CandidateTruth* t = truth_of(c.pair);
    if (!t) continue;
    free_allowed = free_allowed || t->free();
    free_feasible = free_feasible || (t->free() && c.feasible);
    if (c.scored) r.scored.push_back({ranking_score(c, plan.ranking), t->free(), c.feasible});
  }
  const planner::Candidate* chosen = plan.chosen_candidate();
  const CandidateTruth* ct = chosen ? truth_of(chosen->pair) : nullptr;
  r.chosen = !chosen ? "no action" : ct ? ct->verdict : "unmapped";
  if (!r.any_free)
    r.outcome = "no free candidate";
  else if (ct && ct->free())
    r.outcome = "free";
  else if (!free_allowed || (chosen && !ct))
    r.outcome = "segmentation";
  else if (!free_feasible)
    r.outcome = "feasibility";
  else
    r.outcome = "ranking";
  return r;
}

double auc_lower_is_positive(const std::vector<std::pair<double, bool>>& v) {
  std::vector<std::pair<double, bool>> s = v;
  std::sort(s.begin(), s.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  double positives = 0, negatives = 0;
  for (const auto& x : s) (x.second ? positives : negatives) += 1;
  if (positives == 0 || negatives == 0) return std::numeric_limits<double>::quiet_NaN();
  // Over groups of equal scores: a positive beats every negative above its group and ties with
  // the negatives inside it.
  double wins = 0, negatives_up_to = 0;
  for (std::size_t i = 0; i < s.size();) {
    std::size_t j = i;
    double pos = 0, neg = 0;
    for (; j < s.size() && s[j].first == s[i].first; ++j) (s[j].second ? pos : neg) += 1;
    negatives_up_to += neg;
    wins += pos * (negatives - negatives_up_to) + 0.5 * pos * neg;
    i = j;
  }
  return wins / (positives * negatives);
}

void DecisionCell::add(const DecisionResult& r) {
  ++piles;
  if (r.any_free) {
    ++with_free;
    if (r.outcome == "free")
      ++free_chosen;
    else
      ++losses[r.outcome];
  } else {
    ++no_free;
  }
  if (r.chosen == "blocked") ++chosen_blocked;
  if (r.chosen == "unreachable") ++chosen_unreachable;
  if (r.chosen == "no action") ++no_action;
  for (const auto& s : r.scored) {
    all.emplace_back(s.score, s.free);
    if (s.feasible) feasible.emplace_back(s.score, s.free);
  }
}

}  // namespace shelfpick::trial
