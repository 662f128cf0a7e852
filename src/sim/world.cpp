#include "sim/world.hpp"

#include <algorithm>
#include <cmath>

#include "common/error.hpp"
#include "scene/mjcf.hpp"

namespace shelfpick::sim {

World::World(const Scene& scene, const PhysicsSettings& physics)
    : scene_(scene), model_(compile_mjcf(to_mjcf(scene, physics))), data_(make_data(*model_)) {
  const mjModel* m = model_.get();
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    const std::string name = object_name(static_cast<int>(i));
    Body b;
    b.body = mj_name2id(m, mjOBJ_BODY, name.c_str());
    b.geom = mj_name2id(m, mjOBJ_GEOM, name.c_str());
    const int joint = mj_name2id(m, mjOBJ_JOINT, name.c_str());
    if (b.body < 0 || b.geom < 0 || joint < 0) throw Error("internal: MJCF lacks " + name);
    b.qpos = m->jnt_qposadr[joint];
    b.dof = m->jnt_dofadr[joint];
    bodies_.push_back(b);
  }
  mass0_.assign(m->body_mass, m->body_mass + m->nbody);
  inertia0_.assign(m->body_inertia, m->body_inertia + 3 * m->nbody);
  reset();
}

void World::reset() {
  // mj_resetData clears applied forces; keep those of kinematic bodies (gravity compensation).
  std::vector<double> applied(data_->xfrc_applied, data_->xfrc_applied + 6 * model_->nbody);
  mj_resetData(model_.get(), data_.get());
  std::copy(applied.begin(), applied.end(), data_->xfrc_applied);
  mj_forward(model_.get(), data_.get());
}

void World::step(int n) {
  for (int i = 0; i < n; ++i) {
    mj_step(model_.get(), data_.get());
    // MuJoCo resets the state when accelerations blow up; report it instead of going on.
    if (data_->warning[mjWARN_BADQACC].number > 0) {
      data_->warning[mjWARN_BADQACC].number = 0;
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
  return {{q[0], q[1], q[2]}, Quat{q[3], q[4], q[5], q[6]}.normalized()};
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

void World::hold(int id, const Pose& pose, const Vec3& velocity) {
  double* q = data_->qpos + bodies_[id].qpos;
  q[0] = pose.position.x, q[1] = pose.position.y, q[2] = pose.position.z;
  q[3] = pose.orientation.w, q[4] = pose.orientation.x, q[5] = pose.orientation.y,
  q[6] = pose.orientation.z;
  double* v = data_->qvel + bodies_[id].dof;
  v[0] = velocity.x, v[1] = velocity.y, v[2] = velocity.z, v[3] = v[4] = v[5] = 0;
}

void World::set_kinematic(int id, bool on, double mass_factor) {
  mjModel* m = model_.get();
  const Body& b = bodies_[id];
  const double f = on ? mass_factor : 1.0;
  m->body_mass[b.body] = mass0_[b.body] * f;
  for (int k = 0; k < 3; ++k) m->body_inertia[3 * b.body + k] = inertia0_[3 * b.body + k] * f;
  m->geom_contype[b.geom] = m->geom_conaffinity[b.geom] = on ? kKinematicBits : kObjectBits;
  // Cancel gravity on a kinematic body: its (large) weight must not press on what is below.
  double* force = data_->xfrc_applied + 6 * b.body;
  for (int k = 0; k < 6; ++k) force[k] = 0;
  if (on) force[2] = m->body_mass[b.body] * -m->opt.gravity[2];
}

ExtractionResult World::extract(int target, std::optional<int> support, const ExtractionConfig& c) {
  const int n = static_cast<int>(bodies_.size());
  if (target < 0 || target >= n) throw Error("extraction: target id out of range");
  if (support && (*support < 0 || *support >= n || *support == target))
    throw Error("extraction: support id out of range or equal to the target");
  if (!(c.pull_speed > 0)) throw Error("extraction: pull_speed must be > 0");

  mjModel* m = model_.get();
  // Make E and S kinematic for this extraction; the guard restores the model afterwards,
  // also when the simulation throws.
  struct Restore {
    World& w;
    int target;
    std::optional<int> support;
    ~Restore() {
      w.set_kinematic(target, false, 1);
      if (support) w.set_kinematic(*support, false, 1);
      mj_setConst(w.model_.get(), w.data_.get());
      w.reset();
    }
  } restore{*this, target, support};
  set_kinematic(target, true, c.kinematic_mass_factor);
  if (support) set_kinematic(*support, true, c.kinematic_mass_factor);
  mj_setConst(m, data_.get());
  reset();

  const Pose start = scene_.objects[target].pose;
  const Pose support_pose = support ? scene_.objects[*support].pose : Pose{};
  double rear = -1e9;
  for (const Vec3& p : box_corners(scene_.objects[target])) rear = std::max(rear, p.y);
  const double distance = rear + c.clearance;  // travel until the rear is in front of y = 0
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
  auto hold_all = [&](double t) {
    Pose p = start;
    p.position.y -= offset(t);
    hold(target, p, {0, -speed(t), 0});
    if (support) hold(*support, support_pose, {0, 0, 0});
  };

  // Pull phase.
  while (data_->time < pull_time) {
    hold_all(data_->time);
    step();
  }
  hold_all(pull_time);
  // The target is out: it no longer touches anything.
  m->geom_contype[bodies_[target].geom] = m->geom_conaffinity[bodies_[target].geom] = 0;

  // Settling phase, ending early once every object still in the shelf is at rest.
  const double settle_start = data_->time;
  double calm_since = data_->time;
  while (data_->time - settle_start < c.settle_time) {
    hold_all(pull_time);
    step();
    bool calm = true;
    for (int i = 0; i < n && calm; ++i) {
      if (i == target || (support && i == *support) || !inside_shelf(i)) continue;
      calm = linear_speed(i) < c.rest.linear_speed && angular_speed(i) < c.rest.angular_speed;
    }
    if (!calm) calm_since = data_->time;
    if (data_->time - calm_since >= c.rest.hold_time) break;
  }
  hold_all(pull_time);
  mj_forward(m, data_.get());

  ExtractionResult r;
  r.target = target;
  r.support = support;
  r.sim_time = data_->time;
  for (int i = 0; i < n; ++i) r.final_poses.push_back(pose(i));
  double front = -1e9;
  SceneObject moved = scene_.objects[target];
  moved.pose = r.target_final();
  for (const Vec3& p : box_corners(moved)) front = std::max(front, p.y);
  r.target_removed = front < 0;
  const double max_rot = c.collapse_rotation_deg * M_PI / 180;
  for (int i = 0; i < n; ++i) {
    if (i == target) continue;
    const Pose before = scene_.objects[i].pose, after = pose(i);
    ObjectMotion mo;
    mo.id = i;
    mo.translation = (after.position - before.position).norm();
    mo.rotation = rotation_between(before.orientation, after.orientation);
    mo.left_shelf = !inside_shelf(i);
    mo.collapsed =
        mo.left_shelf || mo.translation > c.collapse_translation || mo.rotation > max_rot;
    if (mo.collapsed) r.collapsed.push_back(i);
    r.motions.push_back(mo);
  }
  return r;
}

}  // namespace shelfpick::sim
