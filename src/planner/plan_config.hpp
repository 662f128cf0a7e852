// Planner settings from a JSON file (sections "segmentation" and "feasibility"; every field
// optional, unknown fields are errors).
#pragma once

#include <filesystem>

#include "common/json_util.hpp"
#include "planner/planner.hpp"

namespace shelfpick::planner {

/// Every field the JSON gives replaces that of `base` (the defaults unless given): a service's or
/// a Python Planner's settings, then a request's on top of them.
PlannerConfig planner_config_from_json(const Json& j, const std::string& context,
                                       PlannerConfig base = {});
PlannerConfig planner_config_from_file(const std::filesystem::path& path, PlannerConfig base = {});
/// The segmentation and feasibility settings as JSON (same fields as read).
Json to_json(const PlannerConfig& c);

}  // namespace shelfpick::planner
