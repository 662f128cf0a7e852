// Closed-loop trials in simulation: a new pile, the observation from the camera (with depth
// noise), a policy's decision from the observation, the action executed in the physics
// simulator exactly as the generator executes extractions, and the verdict.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "camera/noise.hpp"
#include "dataset/config.hpp"
#include "planner/planner.hpp"
#include "sim/world.hpp"

namespace shelfpick::trial {

struct TrialConfig {
  GeneratorConfig world;  ///< objects, shelf, material, pile, physics, settle, extraction, camera
  NoiseModel noise;       ///< applied to the observed depth
};

/// What a policy decided, in the scene's object ids (mapped from its segments).
struct Decision {
  bool act = false;                   ///< false: no safe action
  int extract = -1;                   ///< scene object id
  std::optional<int> support;         ///< scene object id
  std::string reason;                 ///< why not acting, or why the decision could not be mapped
  std::optional<planner::Plan> plan;  ///< planner-based policies: the plan
};

struct TrialOutcome {
  std::uint64_t seed = 0;
  Scene before;
  Observation observation;  ///< depth with noise, instance map without
  Decision decision;
  std::optional<sim::ExtractionResult> result;  ///< when the decision was executed
  Scene after;                                  ///< poses after the extraction
  bool success = false;                         ///< target fully out and nothing else collapsed
  double decision_ms = 0;
};

/// Scene object seen by most of a segment's pixels (at least half of them), from the
/// renderer's instance map; nullopt if none.
std::optional<int> object_of_segment(const cv::Mat& segment_mask, const cv::Mat& instance);

/// The planner as a policy ("network"): plans on the noisy depth, maps E and S to objects.
class NetworkPolicy {
 public:
  explicit NetworkPolicy(std::unique_ptr<planner::Planner> planner);
  Decision decide(const Observation& obs, const CameraConfig& camera) const;
  const planner::Planner& planner() const { return *planner_; }

 private:
  std::unique_ptr<planner::Planner> planner_;
};

/// One trial with pile seed `seed`.
TrialOutcome run_trial(const TrialConfig& config, const NetworkPolicy& policy, std::uint64_t seed);

}  // namespace shelfpick::trial
