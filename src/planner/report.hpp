// A plan as JSON (schema: docs/plan.schema.json) and as pictures a person checks at a glance.
#pragma once

#include <filesystem>
#include <string>

#include <opencv2/core.hpp>

#include "common/atomic_file.hpp"
#include "common/json_util.hpp"
#include "planner/planner.hpp"

namespace shelfpick::planner {

constexpr int kPlanFormatVersion = 1;

struct ReportInfo {
  std::string model;  ///< scorer name (model file)
  bool with_timing = false;
};

/// The plan JSON: chosen action (or "no_safe_action"), segments, every candidate ranked.
Json plan_to_json(const Plan& plan, const PlanInput& input, const PlannerConfig& config,
                  const ReportInfo& info);

/// Depth in grey, each segment a colour with its id (scaled up for reading).
cv::Mat segmentation_picture(const cv::Mat& depth_mm, const Plan& plan);
/// One candidate: depth grey, E green, S blue, predicted C red, tool points marked.
cv::Mat candidate_picture(const cv::Mat& depth_mm, const Plan& plan, const Candidate& c,
                          const PlanInput& input, double threshold);
/// The chosen candidate with a caption, or the depth with "no safe action" and the reason.
cv::Mat chosen_picture(const cv::Mat& depth_mm, const Plan& plan, const PlanInput& input,
                       double threshold);
/// All candidates in rank order, each labelled with its r_c, infeasible ones crossed out.
cv::Mat candidates_grid(const cv::Mat& depth_mm, const Plan& plan, const PlanInput& input,
                        double threshold);

/// The plan's pictures by file name: segmentation.png, chosen.png, candidates.png, and
/// scoring_view.png when the network scored another camera's view.
std::vector<std::pair<std::string, cv::Mat>> plan_pictures(const Plan& plan, const PlanInput& input,
                                                           double threshold);

/// Adds segmentation.png, chosen.png and candidates.png in `dir` (created if missing, as by
/// every FileBatch) to a batch of files written together.
void add_plan_pictures(FileBatch& files, const std::filesystem::path& dir, const Plan& plan,
                       const PlanInput& input, double threshold);
/// The same pictures, written at once.
void write_plan_pictures(const std::filesystem::path& dir, const Plan& plan, const PlanInput& input,
                         double threshold);

}  // namespace shelfpick::planner
