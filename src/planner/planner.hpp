// The planner: from one observation (depth + camera, optionally an external instance mask) to
// a plan: segments, every (E, S) candidate scored by the network and checked for feasibility,
// and the chosen action or "no safe action". Used by `shelfpick plan` and the trial harness.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "camera/camera.hpp"
#include "camera/reproject.hpp"
#include "model/precision.hpp"
#include "perception/segmenter.hpp"
#include "perception/shelf_frame.hpp"
#include "planner/feasibility.hpp"
#include "planner/picture.hpp"
#include "planner/selection.hpp"
#include "planner/verify.hpp"

namespace shelfpick::planner {

/// What the planner sees.
struct PlanInput {
  cv::Mat depth;        ///< CV_16UC1 mm, 0 = no data, size of the camera's intrinsics
  CameraConfig camera;  ///< intrinsics, and the pose relative to the shelf
  /// false: the pose in `camera` is unknown and the planner estimates it from the depth image
  /// (perception/shelf_frame.hpp); Plan::frame says which estimate it used.
  bool pose_known = true;
  cv::Mat instance;  ///< optional external segmentation (CV_8UC1, 0 none, k object k)
  /// Target mode for this plan (overrides the config's mode): a pixel on the target.
  std::optional<cv::Point> target_pixel;
};

/// An action not to plan again, by pixels on its objects: the robot tried it and felt the pull
/// blocked. A candidate whose target segment holds `extract` and whose support segment holds
/// `support` (no support: none) is infeasible. A pixel on no segment excludes nothing.
struct ExcludedAction {
  cv::Point extract;
  std::optional<cv::Point> support;
};

struct PlannerConfig {
  perception::SegmenterConfig segmenter;
  FeasibilityConfig feasibility;
  Mode mode = Mode::kSafest;
  std::optional<int> target;              ///< target mode: the segment id ...
  std::optional<cv::Point> target_pixel;  ///< ... or a pixel on it
  bool no_support = true;                 ///< include (E, no support) candidates
  double threshold = 0.4;                 ///< predicted C: p_C > threshold
  double max_risk = 1.0;                  ///< r_c above this is never chosen
  /// How candidates are ranked (selection.hpp, Ranking): "rc" (the paper's r_c, mean p_C
  /// breaking ties; the default: it beat the outcome risk of the shipped model's heads on the
  /// decision benchmark's tuning seeds, docs/benchmarks.md), "outcome", or "auto" (the outcome
  /// risk where the network has outcome heads, else r_c).
  std::string ranking = "rc";
  OutcomeRisk outcome_risk;        ///< which heads and how much r_c make the outcome risk
  int batch = 16;                  ///< candidates decoded per batch
  bool keep_probabilities = true;  ///< keep each candidate's p_C image (for pictures)
  /// false: only feasible candidates are scored (faster; infeasible ones get no r_c).
  bool score_infeasible = true;
  /// true: candidates are scored from the camera the network was trained with (the simulator's
  /// default view, `training_camera`): the photo's returns are moved into that view first and
  /// p_C is mapped back (camera/reproject.hpp). false: scored in the photo's own pixels.
  bool score_in_training_view = true;
  CameraConfig training_camera;          ///< the generator's camera (dataset.json "camera")
  std::vector<ExcludedAction> excluded;  ///< actions tried and blocked (plan --exclude)
  /// Physics verification of the best candidates (plan --verify K; off by default).
  VerifyConfig verify;
  /// Build the picture of the pile even without verification or feasibility by estimate (the
  /// simulated look-ahead of plan_retrieve / plan_empty sets it).
  bool build_picture = false;
  void validate(const std::string& context) const;
};

/// Milliseconds per stage.
struct Timing {
  double load = 0, segmentation = 0, picture = 0, encoding = 0, scoring = 0, verify = 0, total = 0;
};

/// Scores candidates of one scene: p_C images (CV_32FC1) at the scorer's own resolution (the
/// network's output size; r_c and mean p_C are fractions of the image, so they do not depend
/// on it). The planner resizes them to the depth image's size only to keep them.
class CandidateScorer {
 public:
  virtual ~CandidateScorer() = default;
  /// masks: one CV_8UC1 0/255 mask per segment; candidate i extracts masks[pairs[i].first] and
  /// supports masks[pairs[i].second] (-1 = no support).
  virtual std::vector<cv::Mat> score(const cv::Mat& depth_mm, const std::vector<cv::Mat>& masks,
                                     const std::vector<std::pair<int, int>>& pairs,
                                     Timing& timing) = 0;
  /// p_C images and, from a network with outcome heads, each candidate's head probabilities
  /// (model::kOutcomes' order; `outcomes` empty without heads). By default score() alone.
  struct Scores {
    std::vector<cv::Mat> p_collapse;
    std::vector<std::vector<double>> outcomes;
  };
  virtual Scores score_all(const cv::Mat& depth_mm, const std::vector<cv::Mat>& masks,
                           const std::vector<std::pair<int, int>>& pairs, Timing& timing) {
    return {score(depth_mm, masks, pairs, timing), {}};
  }
  /// A name for reports (e.g. the model file).
  virtual std::string name() const = 0;
};

/// The collapse-prediction network (shared-encoder batches, or one forward pass per candidate
/// when `shared_encoder` is false, for comparison).
/// `precision`: bf16 runs the passes under autocast (model/precision.hpp).
std::unique_ptr<CandidateScorer> network_scorer(
    const std::string& model_path, const std::string& device = "cpu", int batch = 16,
    bool shared_encoder = true, model::Precision precision = model::Precision::fp32);

/// One verified candidate's simulation on one hypothesis, sampled (a replay: the page and
/// Python play it): which hypothesis (Plan::picture's index), its verdict, the estimated objects
/// that collapsed, and every object's poses through the pull and the settling.
struct SimReplay {
  int hypothesis = 0;
  std::string verdict;
  std::vector<int> collapsed;
  sim::Trajectory trajectory;
};

struct Candidate {
  CandidatePair pair;
  double risk = 0;     ///< r_c (0 when not scored)
  double mean_pc = 0;  ///< mean p_C over the image (0 when not scored)
  /// The outcome heads' probabilities (model::kOutcomes' order; empty without heads or when
  /// not scored), and the outcome risk made of them (outcome_risk).
  std::vector<double> outcome;
  double outcome_risk = 0;
  bool scored = true;  ///< false: infeasible and left unscored (score_infeasible = false)
  bool feasible = true;
  std::string infeasible_reason;
  std::optional<ToolPoint> suction, support;
  /// CV_32FC1 at the scorer's output size, in Plan::scoring_view's `to` view (when kept;
  /// pictures map it back with unwarp_image).
  cv::Mat p_collapse;
  /// Verified (plan --verify): the fraction of hypotheses in which it was not collapse-free,
  /// and each hypothesis' verdict.
  std::optional<double> sim_risk;
  std::vector<std::string> sim_verdicts;
  /// With verify.extraction.record_hz > 0 (serve's ?replay=1, plan --replay): the simulations
  /// sampled, one per hypothesis simulated.
  std::vector<SimReplay> sim_replays;
};

/// What the verification did (Plan::verification; the scene it simulated: Plan::picture).
struct PlanVerification {
  int hypotheses = 0;  ///< settled hypotheses simulated (usable ones)
  int simulated = 0;   ///< candidates given a simulated risk
  int considered = 0;  ///< candidates taken up (simulated, not estimated, or cut by the deadline)
  bool deadline_hit = false;                    ///< VerifyConfig::deadline_ms stopped it
  std::optional<CandidatePair> network_choice;  ///< what r_c alone would have chosen
  double ms = 0;
};

struct Plan {
  std::vector<perception::Segment> segments;
  std::vector<Candidate> candidates;  ///< ranked, safest first
  std::optional<std::size_t> chosen;  ///< index into candidates
  std::string no_action_reason;
  std::optional<int> target;        ///< target mode: the target segment
  perception::Smoothing smoothing;  ///< the depth noise measured and the smoothing applied
  perception::ShelfFrame frame;     ///< the camera planned with: the pose given or estimated
  /// The view the network scored (identity when the photo's camera is the training camera, or
  /// with score_in_training_view off); Candidate::p_collapse is in its `to` pixels.
  ViewWarp scoring_view;
  /// The picture of the pile (planner/picture.hpp), built once when verification, feasibility
  /// by estimate or the simulated look-ahead needs it.
  std::optional<ScenePicture> picture;
  std::optional<PlanVerification> verification;  ///< with config.verify enabled
  Ranking ranking = Ranking::kRc;                ///< what ranked the candidates
  Timing timing;
  const Candidate* chosen_candidate() const { return chosen ? &candidates[*chosen] : nullptr; }
  const perception::Segment& segment(int id) const;
};

/// The settings the picture of the pile is built with: config.verify, the box sizes the
/// segmenter was given when the estimate has none of its own.
VerifyConfig picture_settings(const PlannerConfig& config);

/// Simulates plan's best candidates on the hypotheses of plan.picture (built from `depth_mm`
/// first when the plan has none, or too few hypotheses) and re-ranks them: the verified first,
/// by simulated risk (the weighted share of hypotheses in which a candidate is not
/// collapse-free) then r_c; the choice the first of them within verify.max_risk. Planner::plan
/// calls it when enabled.
void verify_plan(Plan& plan, const cv::Mat& depth_mm, const PlannerConfig& config);

class Planner {
 public:
  Planner(std::unique_ptr<CandidateScorer> scorer, PlannerConfig config);
  /// Throws Error for inputs it cannot plan on (bad depth, no object, unknown target).
  Plan plan(const PlanInput& input) const { return plan(input, config_); }
  /// The same with other settings (the scorer's network stays; `config` is validated): a
  /// service's per-request settings.
  Plan plan(const PlanInput& input, const PlannerConfig& config) const;
  const PlannerConfig& config() const { return config_; }
  const CandidateScorer& scorer() const { return *scorer_; }

 private:
  std::unique_ptr<CandidateScorer> scorer_;
  PlannerConfig config_;
  cv::Mat background_;  ///< the empty shelf seen by the training camera (16-bit mm)
};

/// A planner on the network in `model_path` that has already run: its network once at every
/// input shape a plan uses (oneDNN builds and caches a primitive per shape, so each first pass
/// is slow and allocates) and two whole plans of a rendered pile. Its first plan is as fast as
/// the later ones. What serve's workers and the Python Planner are. Throws Error.
std::unique_ptr<Planner> warm_planner(const std::string& model_path, const std::string& device,
                                      model::Precision precision, const PlannerConfig& config);

}  // namespace shelfpick::planner
