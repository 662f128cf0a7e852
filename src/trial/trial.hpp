// Closed-loop trials in simulation: a new pile, the observation from the camera (with depth
// noise), a policy's decision from the observation, the action executed in the physics
// simulator exactly as the generator executes extractions, and the verdict.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "camera/noise.hpp"
#include "camera/sensor.hpp"
#include "dataset/config.hpp"
#include "planner/planner.hpp"
#include "sim/world.hpp"

namespace shelfpick::trial {

struct TrialConfig {
  GeneratorConfig world;  ///< objects, shelf, material, pile, physics, settle, extraction, camera
  NoiseModel noise;       ///< applied to the observed depth
  planner::Mode mode = planner::Mode::kSafest;  ///< target: the target is drawn per trial
  /// Set: the observation is the real-sensor model's (camera/sensor.hpp) instead of
  /// world.camera's 16-bit render with `noise`: a pose drawn per trial, 8-bit JPEG over a range
  /// set for the pile, labels, bands, seams and dropouts. The planner policies are given the
  /// intrinsics and the range only, estimate the pose from the shelf and segment on their own.
  std::optional<RealSensorModel> sensor;
};

/// What a policy sees.
struct TrialContext {
  const Scene& scene;      ///< the true state (only the oracle may look)
  const Observation& obs;  ///< noisy depth; the instance map is only used to map segments
  const TrialConfig& config;
  std::optional<int> target;  ///< target mode: the scene object to extract
  std::uint64_t seed;         ///< for randomised policies
  /// Sequences: actions the episode still allows, this one included (no limit otherwise).
  int actions_left = 1 << 20;
  /// Sequences: (extract, support) actions of this scene tried before and blocked, not to be
  /// chosen again (a real robot feels the blocked pull and plans again).
  std::vector<std::pair<int, std::optional<int>>> excluded = {};
  /// The real-sensor trials: the camera's intrinsics (its pose is not known: pose_known false)
  /// and the 8-bit range; null: world.camera with its pose, 16-bit depth.
  const CameraConfig* camera = nullptr;
  std::optional<DepthRange> range = std::nullopt;
};

/// What a policy decided, in the scene's object ids (mapped from its segments).
struct Decision {
  bool act = false;            ///< false: no action (the reason says why)
  int extract = -1;            ///< scene object id
  std::optional<int> support;  ///< scene object id
  std::string reason;
  std::optional<planner::Plan> plan;  ///< planner-based policies: the plan
  /// oracle: whether some candidate was collapse-free, and the simulated result of the choice
  std::optional<bool> any_collapse_free;
  std::optional<sim::ExtractionResult> simulated;
  int planned_steps = 1;  ///< sequence policies: actions of the sequence this one begins
};

class Policy {
 public:
  virtual ~Policy() = default;
  virtual Decision decide(const TrialContext& ctx) const = 0;
};

/// "network", "verify" (the network's best candidates simulated on the scene estimated from the
/// observation: planner_config.verify, K = 3 unless set), "random", "nosupport", "heuristic" or
/// "oracle"; the planner-based ones use `planner_config` and (network, verify, nosupport) the
/// model file, run in `precision`.
std::unique_ptr<Policy> make_policy(const std::string& name, const std::string& model,
                                    const planner::PlannerConfig& planner_config,
                                    model::Precision precision = model::Precision::fp32);
extern const std::vector<std::string> kPolicies;

struct TrialOutcome {
  std::uint64_t seed = 0;
  Scene before;
  Observation observation;  ///< depth with noise, instance map without
  CameraConfig camera;      ///< the camera that took it (world.camera, or the sensor's drawn)
  std::optional<DepthRange> range;  ///< the real sensor's: its 8-bit range ...
  cv::Mat sensed;                   ///< ... and its 8-bit image as delivered (decoded)
  SensorArtefacts artefacts;        ///< ... and what the image got
  std::optional<int> target;
  Decision decision;
  std::optional<sim::ExtractionResult> result;  ///< when the decision was executed
  Scene after;                                  ///< poses after the extraction
  bool success = false;                         ///< target fully out and nothing else collapsed
  double decision_ms = 0;
};

/// Scene object seen by most of a segment's pixels (at least half of them), from the
/// renderer's instance map; nullopt if none.
std::optional<int> object_of_segment(const cv::Mat& segment_mask, const cv::Mat& instance);

/// A pixel of object `id` nearest its centroid in the instance map (what a user would click
/// on); nullopt when the object is not visible.
std::optional<cv::Point> pixel_on_object(const cv::Mat& instance, int id);

/// Sets d.extract / d.support to the scene objects under the segments of `pair` in d.plan (which
/// must be set) and d.act; or leaves d.act false with the reason when a segment is not one
/// object (or both are the same one).
void act_on_segments(Decision& d, const planner::CandidatePair& pair, const Observation& obs);

/// One tool model: the judge's cup and rod (extraction.tools) get the planner's diameters
/// (feasibility.suction_diameter_m / --suction-mm, rod_diameter_m).
void use_planner_tools(TrialConfig& config, const planner::PlannerConfig& planner);

/// The verification's simulator is the judge's (physics, extraction, one thread per trial) and
/// the robot knows its catalogue: the object set's sizes for the scene estimate.
void use_trial_world(planner::PlannerConfig& planner, const TrialConfig& config);

/// `config` with the context's excluded actions as pixels on their objects (pixel_on_object).
planner::PlannerConfig with_exclusions(planner::PlannerConfig config, const TrialContext& ctx);

/// Objects covering at least `min_fraction` of the image.
std::vector<int> visible_objects(const Observation& obs, int num_objects, double min_fraction);

/// One trial with pile seed `seed`.
TrialOutcome run_trial(const TrialConfig& config, const Policy& policy, std::uint64_t seed);

/// Pictures of a trial for reports: `<prefix>observation.png` (the observed depth in grey),
/// `<prefix>before.png` and `<prefix>after.png` (objects by colour before and after the
/// extraction; after it the robot has carried a removed target out of view).
void write_trial_pictures(const std::filesystem::path& dir, const std::string& prefix,
                          const TrialOutcome& t, const CameraConfig& camera);

/// 95% Wilson score interval of `successes` out of `n`.
std::pair<double, double> wilson_interval(int successes, int n, double z = 1.959964);

}  // namespace shelfpick::trial
