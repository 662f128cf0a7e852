#include "trial/feasibility_audit.hpp"

#include "trial/trial.hpp"

namespace shelfpick::trial {

std::string true_infeasibility(const Scene& scene, int extract, std::optional<int> support,
                               const sim::ExtractionConfig& extraction) {
  const sim::Access a = sim::tool_access(scene, extract, support, extraction.tools);
  if (!a.reachable) return a.why();
  // The simulator's own pull-path test (sim::World::extract).
  if (support && sim::pull_path_penetration(scene, extract, *support, extraction.clearance) >
                     extraction.block_depth)
    return "pull path: the held support is in the way";
  return "";
}

std::string planner_rule(const std::string& r) {
  auto has = [&](const char* s) { return r.find(s) != std::string::npos; };
  if (has("excluded")) return "excluded";
  if (has("not in the view")) return "view";
  if (has("pull path")) return "pull path";
  if (has("cup's path")) return "cup path";
  if (has("rod's path")) return "rod path";
  if (has("workspace")) return "workspace";
  if (has("tool points")) return "tool distance";
  if (r.rfind("target", 0) == 0) return "cup";
  if (r.rfind("support", 0) == 0) return "rod";
  return "other";
}

void FeasibilityAudit::add(const FeasibilityAudit& o) {
  candidates += o.candidates, unmapped += o.unmapped;
  tp += o.tp, fp += o.fp, fn += o.fn, tn += o.tn;
  for (const auto& [k, v] : o.rejected_wrongly) rejected_wrongly[k] += v;
  for (const auto& [k, v] : o.rejected_rightly) rejected_rightly[k] += v;
  for (const auto& [k, v] : o.passed_wrongly) passed_wrongly[k] += v;
  disagreements.insert(disagreements.end(), o.disagreements.begin(), o.disagreements.end());
}

FeasibilityAudit audit_plan(const planner::Plan& plan, const Scene& scene, const Observation& obs,
                            const sim::ExtractionConfig& extraction) {
  FeasibilityAudit a;
  std::map<int, std::optional<int>> object;  // segment -> scene object
  for (const auto& s : plan.segments) object[s.id] = object_of_segment(s.mask, obs.instance);
  for (const planner::Candidate& c : plan.candidates) {
    const std::optional<int> e = object.at(c.pair.extract);
    std::optional<int> s;
    if (c.pair.support) s = object.at(*c.pair.support);
    if (!e || (c.pair.support && (!s || *s == *e))) {
      ++a.unmapped;
      continue;
    }
    ++a.candidates;
    const std::string truth = true_infeasibility(scene, *e, s, extraction);
    const bool truly = truth.empty();
    if (c.feasible != truly)
      a.disagreements.push_back("extract " + std::to_string(*e) + " support " +
                                (s ? std::to_string(*s) : "none") + ": planner '" +
                                (c.feasible ? "feasible" : c.infeasible_reason) + "', truth '" +
                                (truly ? "feasible" : truth) + "'");
    if (c.feasible && truly) ++a.tp;
    if (c.feasible && !truly) {
      ++a.fp;
      ++a.passed_wrongly[truth.substr(0, truth.find(':'))];
    }
    if (!c.feasible) {
      const std::string rule = planner_rule(c.infeasible_reason);
      if (truly) {
        ++a.fn;
        ++a.rejected_wrongly[rule];
      } else {
        ++a.tn;
        ++a.rejected_rightly[rule];
      }
    }
  }
  return a;
}

}  // namespace shelfpick::trial
