// A plan as JSON (schema: docs/plan.schema.json) and as pictures a person checks at a glance.
#pragma once

#include <filesystem>
#include <string>

#include <opencv2/core.hpp>

#include "common/atomic_file.hpp"
#include "common/json_util.hpp"
#include "dataset/labels.hpp"
#include "planner/planner.hpp"

namespace shelfpick::planner {

constexpr int kPlanFormatVersion = 1;
/// The rate the front ends record replays at (plan --replay, serve's ?replay=1; Hz).
constexpr double kReplayHz = 30;

struct ReportInfo {
  std::string model;  ///< scorer name (model file)
  bool with_timing = false;
};

/// The picture of the pile as the plan JSON's "picture": the estimate (boxes with their fit
/// residuals and sigmas, hidden ones marked), the completions and the hypotheses' weights.
Json picture_json(const ScenePicture& picture);

/// The plan JSON: chosen action (or "no_safe_action"), segments, every candidate ranked.
Json plan_to_json(const Plan& plan, const PlanInput& input, const PlannerConfig& config,
                  const ReportInfo& info);

/// The pictures of one plan (what they share, the depth's grey view and its tints, is made
/// once); the depth and the camera are the input's. It refers to `plan` and `input`: use it
/// while they live.
class PlanPainter {
 public:
  PlanPainter(const Plan& plan, const PlanInput& input, double threshold);
  /// Depth in grey, each segment a colour with its id (scaled up for reading).
  cv::Mat segmentation() const;
  /// One candidate: depth grey, E green, S blue, predicted C red, tool points marked.
  cv::Mat candidate(const Candidate& c) const;
  /// The same at `size` (the grid's tiles are drawn at theirs).
  cv::Mat candidate(const Candidate& c, cv::Size size) const;
  /// The chosen candidate with a caption, or the depth with "no safe action" and the reason.
  cv::Mat chosen() const;
  /// All candidates in rank order, each labelled with its r_c, infeasible ones crossed out.
  cv::Mat grid() const;
  /// The chosen candidate in the view the network scored (when not the photo's).
  cv::Mat scoring_view() const;
  /// Every picture by file name (as plan_pictures); without the grid (candidates.png) where
  /// `with_grid` is false (the page draws its candidates from regions()).
  std::vector<std::pair<std::string, cv::Mat>> all(bool with_grid = true) const;
  /// The predicted C region of `c` at the depth's size: 255 where p_C > threshold (empty
  /// probabilities: none). What the pictures paint red.
  cv::Mat collapse_mask(const Candidate& c) const;
  /// What a page needs to draw any candidate itself (issue 41): the image size, each segment's
  /// mask and each candidate's (rank order) predicted C region as mask_runs, its tool points'
  /// pixels (null where none). docs/service.md "Regions".
  Json regions() const;
  /// The observation's point cloud in the shelf frame (the plan's pose), for the page's 3D view:
  /// every `step_px`-th pixel with a return in each direction (the step that keeps at most
  /// `max_points`), as "points_mm" [x0, y0, z0, x1, ...] (integer mm) and "segment" (the
  /// point's segment id, -1 none). docs/service.md "The 3D view".
  Json cloud(int max_points = 12000) const;
  /// The depth as the pictures show it, 8-bit grey at the depth's size (near bright).
  const cv::Mat& depth_grey() const { return preview_.grey(); }

 private:
  const Plan& plan_;
  const PlanInput& in_;
  double threshold_;
  LabelPreview preview_;
};

/// A binary mask (8-bit, non-zero inside) as run lengths in row-major order, alternating
/// outside and inside and starting outside (the first run may be 0).
std::vector<int> mask_runs(const cv::Mat& mask);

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
