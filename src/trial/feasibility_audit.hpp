// The planner's feasibility measured against the simulator's truth (issue 31): for every
// candidate of a plan whose segments are one object each, "feasible" by the planner's rules
// against "the tools can reach (sim::tool_access) and the held support is not in the pull path
// (the simulator's swept-box test)". Precision, recall, and which rule decided wrongly.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "planner/planner.hpp"
#include "sim/world.hpp"

namespace shelfpick::trial {

/// The truth of one (extract, support) action in the true scene, without the physics' pull:
/// "" when feasible, else "cup: ...", "rod: ..." or "pull path: ...".
std::string true_infeasibility(const Scene& scene, int extract, std::optional<int> support,
                               const sim::ExtractionConfig& extraction);

/// The rule of a planner infeasibility reason: "cup", "rod", "workspace", "tool distance",
/// "pull path", "excluded", "view" (outside the training view) or "other".
std::string planner_rule(const std::string& reason);

struct FeasibilityAudit {
  int candidates = 0;                  ///< compared (segments mapped to one object each)
  int unmapped = 0;                    ///< candidates left out: a segment is not one object
  int tp = 0, fp = 0, fn = 0, tn = 0;  ///< positive = feasible
  /// Per planner rule: candidates it rejected that are truly feasible (wrong) / infeasible.
  std::map<std::string, int> rejected_wrongly, rejected_rightly;
  /// Per truth (tool or pull path): truly infeasible candidates the planner let through.
  std::map<std::string, int> passed_wrongly;
  /// Each disagreement: "extract E support S: planner '<reason or feasible>', truth '<...>'".
  std::vector<std::string> disagreements;
  double precision() const { return tp + fp ? double(tp) / (tp + fp) : 1.0; }
  double recall() const { return tp + fn ? double(tp) / (tp + fn) : 1.0; }
  void add(const FeasibilityAudit& o);
};

/// Compares every candidate of `plan`, planned on `obs` (the instance map maps segments to the
/// scene's objects).
FeasibilityAudit audit_plan(const planner::Plan& plan, const Scene& scene, const Observation& obs,
                            const sim::ExtractionConfig& extraction);

}  // namespace shelfpick::trial
