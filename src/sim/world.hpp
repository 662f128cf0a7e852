// A scene loaded into MuJoCo: settling, stepping and the extraction of one object.
#pragma once

#include <array>
#include <optional>
#include <stdexcept>
#include <vector>

#include "scene/physics_settings.hpp"
#include "scene/scene.hpp"
#include "sim/access.hpp"
#include "sim/model.hpp"

namespace shelfpick::sim {

/// The physics blew up (MuJoCo's bad-acceleration warning); the state is no longer valid.
class UnstableSimulation : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// When objects count as "at rest".
struct RestCriteria {
  double linear_speed = 0.005;  ///< m/s
  double angular_speed = 0.05;  ///< rad/s
  double hold_time = 0.2;       ///< s the speeds must stay below the thresholds
};

struct SettleReport {
  bool at_rest = false;     ///< every object in the shelf came to rest within the limit
  bool left_shelf = false;  ///< some object's centre left the shelf interior
  double time = 0;          ///< simulated s
};

/// Bringing a scene that was not settled in the simulator (one estimated from a depth image) to
/// rest near its poses: every object is tied to its starting pose by a damped spring (position
/// and orientation, critically damped, stiffness scaled by the object's mass and inertia) whose
/// natural frequency is lowered stage by stage, so that the weight passes to the contacts
/// slowly and nothing gains the speed to topple or slide far; then the springs are gone and the
/// scene settles freely until at rest. An object without support in its estimated pose still
/// falls (slowly) until something holds it: the end is a scene at rest, what the camera would
/// have seen if the estimate's contacts are right (docs/physics.md, "Estimate at rest").
struct HeldSettleConfig {
  std::vector<double> stages_hz = {4, 2, 1, 0.5, 0.25};  ///< the springs' frequencies, in order
  double stage_time = 0.08;                              ///< s per stage
  double free_time = 0.6;  ///< s at most of free settling after the last stage
  RestCriteria rest{0.002, 0.02, 0.1};
};

/// How the robot's two arms act during an extraction (docs/physics.md, "Extraction").
struct ExtractionConfig {
  double pull_speed = 0.2;   ///< m/s, the suction cup's speed toward the camera (-y)
  double ramp_time = 0.05;   ///< s to accelerate to pull_speed (constant acceleration)
  double clearance = 0.01;   ///< m the target's rearmost point ends in front of the shelf
  double settle_time = 1.0;  ///< max s the others may settle after the target has left
  /// Settling ends early once everything is at rest for hold_time (0.1 s; 0.2 s before issue
  /// 32: 0 of 1080 verdicts flip, docs/physics.md).
  RestCriteria rest{0.002, 0.02, 0.1};
  double collapse_translation = 0.010;  ///< m
  double collapse_rotation_deg = 10;    ///< degrees
  /// The suction cup drives the target's y and orientation and lets it rise freely; it
  /// carries the target's weight only once the target has sunk this far (m) below its start
  /// (its support gone), so the target presses on what is below with its own weight only.
  double cup_sag = 0.0005;
  /// Sideways (x) the cup is a damped spring to the target's start: this natural frequency (Hz,
  /// critically damped; the stiffness scales with the target's mass).
  double cup_lateral_hz = 10;
  /// The cup lets go when the horizontal force it needs exceeds this (N); the target stays.
  double cup_max_force = 1.0;
  /// A held support that the target, swept along the pull, would enter deeper than this (m)
  /// blocks the pull: the target does not come out (verdict "blocked", nothing simulated).
  double block_depth = 0.001;
  /// What the arms drive (the target's y and orientation; every dof of the held support)
  /// gets this many times the body's mass or inertia as armature (inertia without weight), so
  /// that no contact moves it within a step; its pose is then set before every step.
  double arm_inertia_factor = 1e4;
  /// 1: end the pull once the speed ramp is over and the target lies wholly in front of every
  /// other object (its rearmost point `clear_margin` m in front of their foremost points) and
  /// touches none: from there it moves only toward the camera and can meet nothing, and the
  /// cup's force (sliding on the floor) stays as it is, so the rest of the pull cannot change
  /// the outcome; the target is taken out at once (docs/physics.md has the measured flips).
  /// 0: always pull the whole way.
  /// 2: also once every other object lies wholly below the target's path (fallen out of the
  /// shelf: it cannot rise into it) or wholly beside it and at rest (nothing but the target,
  /// which touches nothing, could move it into the path).
  int stop_when_clear = 2;
  double clear_margin = 0.005;
  /// 1: settling after the pull does not wait for boxes wholly below the shelf floor's top
  /// (fallen out: they cannot come back or touch a box inside; they count as collapsed).
  int ignore_fallen = 1;
  /// The cup and the rod (sim/access.hpp): every extraction first finds where they can reach.
  ToolConfig tools;
  /// 1: an extraction whose tools cannot reach is not simulated (verdict "unreachable"): the
  /// judge of simulate, trial and the oracle. 0: simulated all the same, the access recorded
  /// (the dataset generator: the collapse labels are physics and do not depend on the tools).
  int require_access = 1;
  /// > 0: ExtractionResult::trajectory samples every object's pose at this rate (Hz) through the
  /// pull and the settling (a replay; it does not change the physics). 0 = none.
  double record_hz = 0;
};

/// The objects' poses along a simulation (a replay): frame k holds every object's pose, by id,
/// at k / hz s after the start; the last frame is the end of the simulation (less than 1 / hz
/// after the one before it).
struct Trajectory {
  double hz = 0;
  std::vector<std::vector<Pose>> frames;
  bool empty() const { return frames.empty(); }
};

/// Why a target did not come out.
enum class Blocked {
  no,
  by_support,  ///< the held support lies in the pull path (found geometrically, not simulated)
  grip_lost,   ///< the pull needed more than the cup's force limit; the cup let go
};
const char* to_string(Blocked b);

/// Motion of one object between the pose before the extraction and after settling.
struct ObjectMotion {
  int id = -1;
  double translation = 0;  ///< m
  double rotation = 0;     ///< rad
  bool left_shelf = false;
  bool collapsed = false;
};

struct ExtractionResult {
  int target = -1;
  std::optional<int> support;
  bool target_removed = false;        ///< target ended entirely in front of the shelf
  Blocked blocked = Blocked::no;      ///< the pull could not be done (target_removed false)
  double cup_peak_force = 0;          ///< N, the largest horizontal force the cup had to apply
  std::vector<ObjectMotion> motions;  ///< every object except the target, by id
  std::vector<int> collapsed;         ///< ids of collapsed objects (sorted)
  std::vector<Pose> final_poses;      ///< every object's pose at the end, by id
  double sim_time = 0;                ///< simulated s
  double pull_time = 0;               ///< simulated s of the pull phase (the rest: settling)
  int phantom_contacts = 0;           ///< impossible contacts dropped (World::phantom_contacts)
  Access access;                      ///< where the tools touch, or which cannot reach and why
  bool simulated = true;              ///< false: unreachable and require_access (no physics)
  Trajectory trajectory;              ///< with ExtractionConfig::record_hz (else empty)
  bool collapse_free() const { return collapsed.empty(); }
  /// "unreachable" (not simulated), "blocked", "collapse" or "collapse-free".
  const char* verdict() const;
  /// The chosen action was done and nothing collapsed: the target came out and nothing else
  /// moved.
  bool success() const { return simulated && target_removed && collapsed.empty(); }
  /// The target's pose at the end of the pull.
  const Pose& target_final() const { return final_poses.at(target); }
  /// The support's pose at the end (call only with a support).
  const Pose& support_final() const { return final_poses.at(support.value()); }
};

/// The result as `simulate --json` prints it: extract, support, verdict, blocked, target_removed,
/// collapsed, collapse_free, cup_peak_force_n, per object motions (mm, degrees) and access
/// (sim/access.hpp's to_json).
Json to_json(const ExtractionResult& r);
/// Motions as the result's and the dataset records' JSON write them: id, translation_mm,
/// rotation_deg, left_shelf, collapsed.
Json to_json(const std::vector<ObjectMotion>& motions);

/// The deepest interpenetration in a state: two objects, or an object and the shelf.
struct Overlap {
  int a = -1;        ///< object id (-1: none found)
  int b = -1;        ///< the other object's id, -1 for the shelf
  double depth = 0;  ///< m
};

/// How deep the target, pulled along -y until its rear is `clearance` in front of the shelf
/// (y = 0), would enter the held support (m; > ExtractionConfig::block_depth: "blocked"). The
/// simulator's pull-path test, exact geometry on the scene's boxes.
double pull_path_penetration(const Scene& scene, int target, int support, double clearance);

class World;
/// Settled piles overlap by <= 0.21 mm (MuJoCo soft contacts, docs/formats.md, "Scene files");
/// a deeper overlap (> 2 mm) is a scene that cannot exist, and the simulation would throw the
/// boxes apart. Throws Error naming `what` and the two objects.
void check_overlap(const World& world, const std::string& what);

class World {
 public:
  World(const Scene& scene, const PhysicsSettings& physics);

  const Scene& scene() const { return scene_; }
  /// The scene with the objects at their current poses.
  Scene snapshot() const;
  Pose pose(int id) const;
  double time() const;
  /// Total MuJoCo steps taken by this world (for benchmarks).
  long long steps() const { return steps_; }
  /// Box-box contacts dropped so far because they were deeper than the two boxes can overlap
  /// (MuJoCo 2.2.2's box-box collider can report a face-to-face contact as deep as a box is
  /// wide; docs/physics.md).
  long long phantom_contacts() const { return phantoms_; }

  /// The deepest overlap among the current contacts (depth 0 when nothing overlaps). A scene
  /// whose boxes overlap by more than MuJoCo's soft contacts allow is physically impossible.
  Overlap deepest_overlap() const;

  /// Restart from the scene's poses with zero velocity.
  void reset();
  /// MuJoCo's mj_step, with every impossible box-box contact dropped before the solver.
  void step(int n = 1);
  /// Simulate until every object is at rest or `max_time` (s) has passed.
  SettleReport settle(const RestCriteria& rest, double max_time);
  /// HeldSettleConfig's staged release from the scene's poses, then settle(). The held phase
  /// counts in the report's time; at_rest and left_shelf are the free settling's.
  SettleReport settle_held(const HeldSettleConfig& config);

  /// Extract `target` (pulled horizontally out of the front as if by a suction cup) while
  /// `support` is held still, then let the others settle; starts from the scene's poses and
  /// returns to them afterwards (the end state is in the result's final_poses).
  ExtractionResult extract(int target, std::optional<int> support, const ExtractionConfig& config);

 private:
  struct Body {
    int body = -1, geom = -1, qpos = -1, dof = -1, x_joint = -1, z_joint = -1;
    Quat geom_quat;  ///< the scene's orientation, carried by the geom (ball joint at identity)
  };
  bool inside_shelf(int id) const;
  double linear_speed(int id) const;
  double angular_speed(int id) const;
  /// Set a body's pose and its linear velocity; its angular velocity becomes zero.
  void hold(int id, const Pose& pose, const Vec3& velocity = {});
  /// Give the dofs in `dofs` (x, y, z, rotation) armature `factor` times mass or inertia.
  void set_rigid(int id, std::array<bool, 4> dofs, double factor);
  void set_target(int id, bool on, const ExtractionConfig& c);
  void apply_inertia();
  double horizontal_constraint_force(int id) const;
  int drop_phantom_contacts();

  Scene scene_;
  ModelPtr model_;
  DataPtr data_;
  std::vector<Body> bodies_;
  long long steps_ = 0, phantoms_ = 0;
};

}  // namespace shelfpick::sim
