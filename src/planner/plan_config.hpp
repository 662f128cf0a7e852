// Planner settings from a JSON file (sections "segmentation" and "feasibility"; every field
// optional, unknown fields are errors).
#pragma once

#include <filesystem>

#include "common/json_util.hpp"
#include "planner/planner.hpp"

namespace shelfpick::planner {

PlannerConfig planner_config_from_json(const Json& j, const std::string& context);
PlannerConfig planner_config_from_file(const std::filesystem::path& path);
/// The segmentation and feasibility settings as JSON (same fields as read).
Json to_json(const PlannerConfig& c);

}  // namespace shelfpick::planner
