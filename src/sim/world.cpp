#include "sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/error.hpp"
#include "scene/box_geometry.hpp"
#include "scene/mjcf.hpp"

namespace shelfpick::sim {

const char* to_string(Blocked b) {
  switch (b) {
    case Blocked::no:
      return "no";
    case Blocked::by_support:
      return "support in the pull path";
    case Blocked::grip_lost:
      return "suction cup let go";
  }
  return "?";
}

Json to_json(const std::vector<ObjectMotion>& motions) {
  Json out = Json::array();
  for (const auto& m : motions)
    out.push_back({{"id", m.id},
                   {"translation_mm", m.translation * 1000},
                   {"rotation_deg", m.rotation * 180 / M_PI},
                   {"left_shelf", m.left_shelf},
                   {"collapsed", m.collapsed}});
  return out;
}

Json to_json(const ExtractionResult& r) {
  return {{"extract", r.target},
          {"support", r.support ? Json(*r.support) : Json(nullptr)},
          {"verdict", r.verdict()},
          {"blocked", r.blocked == Blocked::no ? Json(nullptr) : Json(to_string(r.blocked))},
          {"target_removed", r.target_removed},
          {"collapsed", r.collapsed},
          {"collapse_free", r.collapse_free()},
          {"cup_peak_force_n", r.cup_peak_force},
          {"motions", to_json(r.motions)},
          {"access", to_json(r.access)}};
}

void check_overlap(const World& world, const std::string& what) {
  const Overlap overlap = world.deepest_overlap();
  if (overlap.depth <= 0.002) return;
  char mm[32];
  std::snprintf(mm, sizeof mm, "%.1f", overlap.depth * 1000);
  throw Error(what + ": object " + std::to_string(overlap.a) + " overlaps " +
              (overlap.b < 0 ? std::string("the shelf") : "object " + std::to_string(overlap.b)) +
              " by " + mm + " mm (at most 2 mm allowed)");
}

double pull_path_penetration(const Scene& scene, int target, int support, double clearance) {
  double rear = -1e9;
  for (const Vec3& corner : box_corners(scene.objects[target])) rear = std::max(rear, corner.y);
  return swept_penetration(oriented_box(scene.objects[target]),
                           oriented_box(scene.objects[support]), {0, -1, 0}, rear + clearance);
}

const char* ExtractionResult::verdict() const {
  if (!simulated) return "unreachable";
  if (blocked != Blocked::no) return "blocked";
  return collapse_free() ? "collapse-free" : "collapse";
}

World::World(const Scene& scene, const PhysicsSettings& physics)
    : scene_(scene), model_(compile_mjcf(to_mjcf(scene, physics))), data_(make_data(*model_)) {
  const mjModel* m = model_.get();
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    const std::string name = object_name(static_cast<int>(i));
    Body b;
    b.body = mj_name2id(m, mjOBJ_BODY, name.c_str());
    b.geom = mj_name2id(m, mjOBJ_GEOM, name.c_str());
    const int joint = mj_name2id(m, mjOBJ_JOINT, (name + "_x").c_str());
    b.z_joint = mj_name2id(m, mjOBJ_JOINT, (name + "_z").c_str());
    b.x_joint = joint;
    if (b.body < 0 || b.geom < 0 || joint < 0 || b.z_joint < 0)
      throw Error("internal: MJCF lacks " + name);
    b.qpos = m->jnt_qposadr[joint];
    b.dof = m->jnt_dofadr[joint];
    b.geom_quat = scene.objects[i].pose.orientation;
    bodies_.push_back(b);
  }
  reset();
}

void World::reset() {
  mj_resetData(model_.get(), data_.get());
  mj_forward(model_.get(), data_.get());
}

int World::drop_phantom_contacts() {
  const mjModel* m = model_.get();
  mjData* d = data_.get();
  auto box_of = [&](int g) {
    OrientedBox b;
    const mjtNum* p = d->geom_xpos + 3 * g;
    const mjtNum* r = d->geom_xmat + 9 * g;  // row-major; column k is the geom's axis k
    const mjtNum* s = m->geom_size + 3 * g;
    b.centre = {p[0], p[1], p[2]};
    for (int k = 0; k < 3; ++k) b.axes[k] = {r[k], r[3 + k], r[6 + k]};
    b.half = {s[0], s[1], s[2]};
    return b;
  };
  // A contact point cannot lie deeper than the two boxes overlap along every face normal.
  // 1 mm of slack: real overlaps here are below 0.3 mm, the phantoms a box's width (>= 20 mm).
  constexpr double kSlack = 0.001;
  int kept = 0, dropped = 0;
  for (int c = 0; c < d->ncon; ++c) {
    const mjContact& con = d->contact[c];
    bool phantom = false;
    if (m->geom_type[con.geom1] == mjGEOM_BOX && m->geom_type[con.geom2] == mjGEOM_BOX)
      phantom = -con.dist > face_penetration_bound(box_of(con.geom1), box_of(con.geom2)) + kSlack;
    if (phantom) {
      ++dropped;
      continue;
    }
    if (kept != c) d->contact[kept] = con;
    ++kept;
  }
  d->ncon = kept;
  return dropped;
}

void World::step(int n) {
  const mjModel* m = model_.get();
  mjData* d = data_.get();
  for (int i = 0; i < n; ++i) {
    // mj_step of MuJoCo 2.2.2 (mj_checkPos/Vel, mj_forward, mj_checkAcc, mj_Euler), with the
    // position stage written out so that the contacts can be checked between collision
    // detection and the constraint set-up. A test checks it equals mj_step bit for bit.
    mj_checkPos(m, d);
    mj_checkVel(m, d);
    mj_kinematics(m, d);
    mj_comPos(m, d);
    mj_camlight(m, d);
    mj_tendon(m, d);
    mj_transmission(m, d);
    mj_crb(m, d);
    mj_factorM(m, d);
    mj_collision(m, d);
    phantoms_ += drop_phantom_contacts();
    mj_makeConstraint(m, d);
    mj_projectConstraint(m, d);
    mj_forwardSkip(m, d, mjSTAGE_POS, 0);
    mj_checkAcc(m, d);
    mj_Euler(m, d);
    // MuJoCo resets the state (time included, back to 0) when positions, velocities or
    // accelerations blow up; report it instead of going on: a loop over simulated time would
    // never end after such a reset.
    for (int w : {mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC})
      if (d->warning[w].number > 0) {
        d->warning[w].number = 0;
        throw UnstableSimulation("MuJoCo: the simulation became unstable (seed " +
                                 std::to_string(scene_.seed) + ")");
      }
  }
  steps_ += n;
}

double World::time() const { return data_->time; }

Overlap World::deepest_overlap() const {
  auto object_of = [&](int geom) {
    for (std::size_t i = 0; i < bodies_.size(); ++i)
      if (bodies_[i].geom == geom) return static_cast<int>(i);
    return -1;
  };
  Overlap worst;
  for (int c = 0; c < data_->ncon; ++c) {
    const mjContact& con = data_->contact[c];
    if (-con.dist <= worst.depth) continue;
    int a = object_of(con.geom1), b = object_of(con.geom2);
    if (a < 0) std::swap(a, b);
    if (a < 0) continue;  // shelf panels touching each other
    worst = {a, b, -con.dist};
  }
  return worst;
}

Pose World::pose(int id) const {
  const double* q = data_->qpos + bodies_[id].qpos;
  const Quat ball = Quat{q[3], q[4], q[5], q[6]}.normalized();
  return {{q[0], q[1], q[2]}, (ball * bodies_[id].geom_quat).normalized()};
}

Scene World::snapshot() const {
  Scene s = scene_;
  for (std::size_t i = 0; i < s.objects.size(); ++i) s.objects[i].pose = pose(static_cast<int>(i));
  return s;
}

bool World::inside_shelf(int id) const {
  const Vec3 p = pose(id).position;
  return scene_.shelf.contains(p.x, p.y, p.z);
}

double World::linear_speed(int id) const {
  const double* v = data_->qvel + bodies_[id].dof;
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

double World::angular_speed(int id) const {
  const double* v = data_->qvel + bodies_[id].dof + 3;
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

SettleReport World::settle(const RestCriteria& rest, double max_time) {
  SettleReport report;
  const double start = time();
  double calm_since = time();
  const int n = static_cast<int>(bodies_.size());
  while (time() - start < max_time) {
    step();
    bool calm = true;
    for (int i = 0; i < n && calm; ++i) {
      if (!inside_shelf(i)) {
        report.left_shelf = true;
        report.time = time() - start;
        return report;
      }
      calm = linear_speed(i) < rest.linear_speed && angular_speed(i) < rest.angular_speed;
    }
    if (!calm) calm_since = time();
    if (time() - calm_since >= rest.hold_time) {
      report.at_rest = true;
      break;
    }
  }
  report.time = time() - start;
  return report;
}

SettleReport World::settle_held(const HeldSettleConfig& config) {
  const mjModel* m = model_.get();
  mjData* d = data_.get();
  const double start = time();
  for (double hz : config.stages_hz) {
    const double w = 2 * M_PI * hz;
    const double stage_end = time() + config.stage_time;
    while (time() < stage_end) {
      for (std::size_t i = 0; i < bodies_.size(); ++i) {
        const Body& b = bodies_[i];
        const double mass = m->body_mass[b.body];
        // The principal axes are the geom's, not the joint's: the largest moment for all three.
        const double* in = m->body_inertia + 3 * b.body;
        const double inertia = std::max({in[0], in[1], in[2]});
        const double* q = d->qpos + b.qpos;
        const double* v = d->qvel + b.dof;
        double* f = d->qfrc_applied + b.dof;
        const Vec3& p0 = scene_.objects[i].pose.position;
        const double x[3] = {q[0] - p0.x, q[1] - p0.y, q[2] - p0.z};
        for (int k = 0; k < 3; ++k) f[k] = -mass * w * w * x[k] - 2 * mass * w * v[k];
        // The ball joint starts at identity (the geom carries the orientation): its rotation
        // vector is the orientation error, in the body's frame as its angular velocity is.
        Quat ball = Quat{q[3], q[4], q[5], q[6]}.normalized();
        if (ball.w < 0) ball = Quat{-ball.w, -ball.x, -ball.y, -ball.z};
        const double s = std::sqrt(ball.x * ball.x + ball.y * ball.y + ball.z * ball.z);
        const double angle = 2 * std::atan2(s, ball.w);
        const double scale = s > 1e-12 ? angle / s : 2.0;
        const double r[3] = {ball.x * scale, ball.y * scale, ball.z * scale};
        for (int k = 0; k < 3; ++k) f[3 + k] = -inertia * (w * w * r[k] + 2 * w * v[3 + k]);
      }
      step();
    }
  }
  for (const Body& b : bodies_)
    for (int k = 0; k < 6; ++k) d->qfrc_applied[b.dof + k] = 0;
  SettleReport report = settle(config.rest, config.free_time);
  report.time = time() - start;
  return report;
}

void World::hold(int id, const Pose& pose, const Vec3& velocity) {
  double* q = data_->qpos + bodies_[id].qpos;
  const Quat ball = (pose.orientation * bodies_[id].geom_quat.conjugate()).normalized();
  q[0] = pose.position.x, q[1] = pose.position.y, q[2] = pose.position.z;
  q[3] = ball.w, q[4] = ball.x, q[5] = ball.y, q[6] = ball.z;
  double* v = data_->qvel + bodies_[id].dof;
  v[0] = velocity.x, v[1] = velocity.y, v[2] = velocity.z;
  v[3] = v[4] = v[5] = 0;
}

void World::set_rigid(int id, std::array<bool, 4> dofs, double factor) {
  mjModel* m = model_.get();
  const Body& b = bodies_[id];
  const double* inertia = m->body_inertia + 3 * b.body;
  const double rot = factor * std::max({inertia[0], inertia[1], inertia[2]});
  for (int k = 0; k < 3; ++k) {
    m->dof_armature[b.dof + k] = dofs[k] ? factor * m->body_mass[b.body] : 0;
    m->dof_armature[b.dof + 3 + k] = dofs[3] ? rot : 0;
  }
}

void World::apply_inertia() {
  // MuJoCo 2.2.2 bakes dof armature into constants at compile time (dof_M0, invweight0):
  // recompute them. The solver's scale (stat.meaninertia) stays that of the plain pile, so
  // the arms' large armature does not loosen its tolerance for every other contact.
  // mj_setConst computes at qpos0 in the data: keep the state as it was.
  const mjModel* m = model_.get();
  mjData* d = data_.get();
  const std::vector<mjtNum> qpos(d->qpos, d->qpos + m->nq), qvel(d->qvel, d->qvel + m->nv),
      warm(d->qacc_warmstart, d->qacc_warmstart + m->nv);
  const mjtNum time = d->time;
  const mjStatistic stat = model_->stat;
  mj_setConst(model_.get(), d);
  model_->stat = stat;
  std::copy(qpos.begin(), qpos.end(), d->qpos);
  std::copy(qvel.begin(), qvel.end(), d->qvel);
  std::copy(warm.begin(), warm.end(), d->qacc_warmstart);
  d->time = time;
  mj_forward(m, d);
}

void World::set_target(int id, bool on, const ExtractionConfig& c) {
  mjModel* m = model_.get();
  const Body& b = bodies_[id];
  // The arm drives y and the orientation. x hangs on the cup's lateral compliance (a damped
  // spring to the start, mass-scaled: cup_lateral_hz). z is free upward and stops cup_sag
  // below the start (a one-sided joint limit: the cup catches the target, never presses it
  // down).
  set_rigid(id, {false, on, false, on}, c.arm_inertia_factor);
  const double w = 2 * M_PI * c.cup_lateral_hz, mass = m->body_mass[b.body];
  m->jnt_stiffness[b.x_joint] = on ? mass * w * w : 0;
  m->dof_damping[b.dof] = on ? 2 * mass * w : 0;
  m->qpos_spring[b.qpos] = scene_.objects[id].pose.position.x;
  m->jnt_limited[b.z_joint] = on ? 1 : 0;
  const double z0 = scene_.objects[id].pose.position.z;
  m->jnt_range[2 * b.z_joint] = z0 - c.cup_sag;
  m->jnt_range[2 * b.z_joint + 1] = z0 + 10;
  m->jnt_solref[mjNREF * b.z_joint] = 2 * m->opt.timestep;
  m->jnt_solref[mjNREF * b.z_joint + 1] = 1;
  m->geom_contype[b.geom] = m->geom_conaffinity[b.geom] = on ? kTargetBits : kObjectBits;
}

double World::horizontal_constraint_force(int id) const {
  const double* f = data_->qfrc_constraint + bodies_[id].dof;
  return std::hypot(f[0], f[1]);
}

ExtractionResult World::extract(int target, std::optional<int> support, const ExtractionConfig& c) {
  const int n = static_cast<int>(bodies_.size());
  if (target < 0 || target >= n) throw Error("extraction: target id out of range");
  if (support && (*support < 0 || *support >= n || *support == target))
    throw Error("extraction: support id out of range or equal to the target");
  if (!(c.pull_speed > 0)) throw Error("extraction: pull_speed must be > 0");

  ExtractionResult r;
  r.target = target;
  r.support = support;
  const Pose start = scene_.objects[target].pose;
  const Pose support_pose = support ? scene_.objects[*support].pose : Pose{};
  auto rear_at = [&](const Pose& p) {  // the target's rearmost y at pose p
    SceneObject moved = scene_.objects[target];
    moved.pose = p;
    double y = -1e9;
    for (const Vec3& corner : box_corners(moved)) y = std::max(y, corner.y);
    return y;
  };
  const double distance = rear_at(start) + c.clearance;  // until the rear is in front of y = 0
  auto record = [&](bool moved) {  // final poses and motions of every object but the target
    for (int i = 0; i < n; ++i) r.final_poses.push_back(pose(i));
    const double max_rot = c.collapse_rotation_deg * M_PI / 180;
    for (int i = 0; i < n; ++i) {
      if (i == target) continue;
      const Pose before = scene_.objects[i].pose, after = pose(i);
      ObjectMotion mo;
      mo.id = i;
      mo.translation = (after.position - before.position).norm();
      mo.rotation = rotation_between(before.orientation, after.orientation);
      mo.left_shelf = moved && !inside_shelf(i);
      mo.collapsed =
          mo.left_shelf || mo.translation > c.collapse_translation || mo.rotation > max_rot;
      if (mo.collapsed) r.collapsed.push_back(i);
      r.motions.push_back(mo);
    }
  };

  // Where the tools touch: the access test's contact patches (the cup drives the target's pose
  // and the rod holds the support rigid, so where on the face they touch does not change the
  // physics; it decides only whether the robot can act at all).
  r.access = tool_access(scene_, target, support, c.tools);
  if (!r.access.reachable && c.require_access) {
    r.simulated = false;
    r.target_removed = false;
    reset();
    record(false);
    return r;
  }

  // A held support in the pull path: the target cannot come out. Geometry decides it exactly,
  // before any simulation (the rod holds the support, the cup cannot push through it).
  if (support) {
    if (pull_path_penetration(scene_, target, *support, c.clearance) > c.block_depth) {
      reset();
      r.blocked = Blocked::by_support;
      record(false);
      return r;
    }
  }

  mjModel* m = model_.get();
  // The guard restores the model afterwards, also when the simulation throws.
  struct Restore {
    World& w;
    int target;
    std::optional<int> support;
    const ExtractionConfig& c;
    ~Restore() {
      w.set_target(target, false, c);
      if (support) {
        w.set_rigid(*support, {false, false, false, false}, 0);
        const Body& b = w.bodies_[*support];
        w.model_->geom_contype[b.geom] = w.model_->geom_conaffinity[b.geom] = kObjectBits;
      }
      w.apply_inertia();
      w.reset();
    }
  } restore{*this, target, support, c};
  set_target(target, true, c);
  if (support) {
    // The rod holds the support fixed in the world: rigid in every dof, its pose set before
    // every step; it touches the other objects, not the shelf and not the target.
    set_rigid(*support, {true, true, true, true}, c.arm_inertia_factor);
    const Body& b = bodies_[*support];
    m->geom_contype[b.geom] = m->geom_conaffinity[b.geom] = kSupportBits;
  }
  apply_inertia();
  reset();
  const long long phantoms0 = phantoms_;

  const double ramp = std::max(c.ramp_time, 0.0);
  const double pull_time = distance / c.pull_speed + ramp / 2;
  auto offset = [&](double t) {  // distance travelled at time t (trapezoidal speed profile)
    if (t <= 0) return 0.0;
    if (t < ramp) return c.pull_speed * t * t / (2 * ramp);
    return std::min(distance, c.pull_speed * (t - ramp / 2));
  };
  auto speed = [&](double t) {
    if (t >= pull_time) return 0.0;
    return t < ramp ? c.pull_speed * t / ramp : c.pull_speed;
  };
  bool gripped = true;
  // The arms before every step: the cup sets the target's y and orientation (x hangs on the
  // cup's spring, z is its own), the rod the support's whole pose.
  auto arms = [&](double t) {
    if (gripped) {
      Pose p = pose(target);
      p.position.y = start.position.y - offset(t);
      p.orientation = start.orientation;
      const double* v = data_->qvel + bodies_[target].dof;
      hold(target, p, {v[0], -speed(t), v[2]});
    }
    if (support) hold(*support, support_pose);
  };

  // Foremost point of every other object (they may move: checked against the current pose).
  SceneObject start_box = scene_.objects[target];
  double start_bottom = 1e9;
  for (const Vec3& corner : box_corners(start_box)) start_bottom = std::min(start_bottom, corner.z);
  // Axis-aligned bounds of object i at its current pose.
  auto bounds_now = [&](int i, Vec3& lo, Vec3& hi) {
    SceneObject o = scene_.objects[i];
    o.pose = pose(i);
    lo = {1e9, 1e9, 1e9}, hi = {-1e9, -1e9, -1e9};
    for (const Vec3& p : box_corners(o))
      lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)},
      hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  };
  auto clear_of_others = [&] {
    const double rear = rear_at(pose(target));
    Vec3 lo, hi;
    bounds_now(target, lo, hi);
    // The cup never lets the target sink below its start (less cup_sag): its lowest point on
    // the rest of the pull.
    const double bottom = std::min(lo.z, start_bottom - c.cup_sag);
    for (int i = 0; i < n; ++i) {
      if (i == target) continue;
      Vec3 olo, ohi;
      bounds_now(i, olo, ohi);
      if (olo.y >= rear + c.clear_margin) continue;  // wholly behind the target
      if (c.stop_when_clear >= 2) {
        // Wholly below the target's path (a box fallen out of the shelf): it cannot rise into it.
        if (ohi.z < bottom - c.clear_margin) continue;
        // Wholly beside the path and at rest: nothing can move it into the path but the target
        // itself, which no longer touches it.
        const bool beside = ohi.x < lo.x - c.clear_margin || olo.x > hi.x + c.clear_margin;
        if (beside && linear_speed(i) < c.rest.linear_speed &&
            angular_speed(i) < c.rest.angular_speed)
          continue;
      }
      return false;
    }
    const int g = bodies_[target].geom;
    for (int k = 0; k < data_->ncon; ++k) {  // the shelf below it does not count
      const mjContact& con = data_->contact[k];
      if (con.geom1 != g && con.geom2 != g) continue;
      const int other = con.geom1 == g ? con.geom2 : con.geom1;
      for (int i = 0; i < n; ++i)
        if (i != target && bodies_[i].geom == other) return false;
    }
    return true;
  };

  // The replay's frames (ExtractionConfig::record_hz): the start, then one each 1 / hz.
  const double t_start = data_->time;
  int frames_taken = 0;
  auto sample = [&](bool last) {
    if (!(c.record_hz > 0)) return;
    if (!last && data_->time - t_start + 1e-9 < frames_taken / c.record_hz) return;
    std::vector<Pose> frame(n);
    for (int i = 0; i < n; ++i) frame[i] = pose(i);
    r.trajectory.frames.push_back(std::move(frame));
    ++frames_taken;
  };
  r.trajectory.hz = c.record_hz;
  sample(false);

  // Pull phase.
  while (data_->time < pull_time) {
    // Not before the ramp has ended: from then on the cup's force against the floor's sliding
    // friction is steady, so its force limit has been tested (a lone box still loses grip).
    if (c.stop_when_clear && gripped && data_->time > ramp && clear_of_others()) {
      Pose p = pose(target);  // the cup takes it the rest of the way at once
      p.position.y = start.position.y - distance;
      p.orientation = start.orientation;
      hold(target, p, {0, 0, 0});
      break;
    }
    arms(data_->time);
    step();
    sample(false);
    r.cup_peak_force = std::max(r.cup_peak_force, horizontal_constraint_force(target));
    if (r.cup_peak_force > c.cup_max_force) {
      set_target(target, false, c);  // the cup lets go: the target is an ordinary box again
      apply_inertia();
      gripped = false;
      r.blocked = Blocked::grip_lost;
      break;
    }
  }
  // The target is out: it no longer touches anything, and the cup holds it still.
  const bool out = gripped;
  if (out) {
    arms(pull_time);
    set_rigid(target, {true, true, true, true}, c.arm_inertia_factor);
    apply_inertia();
    m->jnt_limited[bodies_[target].z_joint] = 0;
    m->geom_contype[bodies_[target].geom] = m->geom_conaffinity[bodies_[target].geom] = 0;
  }
  r.pull_time = data_->time;
  const Pose held = pose(target);
  auto hold_after = [&] {
    if (out) hold(target, held);
    if (support) hold(*support, support_pose);
  };

  // Settling phase, ending early once every other object is at rest.
  const double settle_start = data_->time;
  double calm_since = data_->time;
  while (data_->time - settle_start < c.settle_time) {
    hold_after();
    step();
    sample(false);
    bool calm = true;
    for (int i = 0; i < n && calm; ++i) {
      // Boxes that left the shelf count too: they land on the room floor. With
      // ignore_fallen, not once wholly below the shelf floor's top: from there nothing can
      // bring them back or let them touch a box in the shelf, and they count as collapsed.
      if (i == target || (support && i == *support)) continue;
      if (c.ignore_fallen) {
        SceneObject o = scene_.objects[i];
        o.pose = pose(i);
        double top = -1e9;
        for (const Vec3& p : box_corners(o)) top = std::max(top, p.z);
        if (top < -c.clear_margin) continue;
      }
      calm = linear_speed(i) < c.rest.linear_speed && angular_speed(i) < c.rest.angular_speed;
    }
    if (!calm) calm_since = data_->time;
    if (data_->time - calm_since >= c.rest.hold_time) break;
  }
  hold_after();
  mj_forward(m, data_.get());

  r.sim_time = data_->time;
  r.phantom_contacts = static_cast<int>(phantoms_ - phantoms0);
  r.target_removed = out && rear_at(pose(target)) < 0;
  sample(true);
  record(true);
  return r;
}

}  // namespace shelfpick::sim
