// Planner settings from a JSON file (sections "segmentation" and "feasibility"; every field
// optional, unknown fields are errors).
#pragma once

#include <filesystem>

#include "common/json_util.hpp"
#include "planner/planner.hpp"

namespace shelfpick::planner {

/// The settings `plan`, `serve`, `trial`, `demo` and Python start from before any settings file:
/// the library's defaults with physics verification on (verify.candidates 3, issue 39: it won
/// on fresh seeds, docs/benchmarks.md). `"verify": {"candidates": 0}` (or `plan --verify 0`)
/// turns it off. The library's PlannerConfig{} keeps it off (searches, benchmarks).
PlannerConfig front_end_config();

/// Every field the JSON gives replaces that of `base` (the defaults unless given): a service's or
/// a Python Planner's settings, then a request's on top of them.
PlannerConfig planner_config_from_json(const Json& j, const std::string& context,
                                       PlannerConfig base = {});
PlannerConfig planner_config_from_file(const std::filesystem::path& path, PlannerConfig base = {});
/// The segmentation and feasibility settings as JSON (same fields as read).
Json to_json(const PlannerConfig& c);

}  // namespace shelfpick::planner
