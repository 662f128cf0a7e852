#include "sim/access.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "common/error.hpp"

namespace shelfpick::sim {

namespace {

constexpr double kDeg = M_PI / 180;
/// The tools start this far in front of the shelf's open front (y = 0).
constexpr double kOutside = 0.05;

struct Obstacle {
  OrientedBox box;
  std::string name;
};

struct Face {
  Vec3 centre, normal, u, v;  ///< outward normal; u, v in-plane unit axes
  double hu = 0, hv = 0;      ///< half extents along u, v
};

double half_at(const OrientedBox& b, int k) {
  return k == 0 ? b.half.x : k == 1 ? b.half.y : b.half.z;
}

Face box_face(const OrientedBox& b, int k, double sign) {
  Face f;
  f.normal = b.axes[k] * sign;
  f.centre = b.centre + f.normal * half_at(b, k);
  f.u = b.axes[(k + 1) % 3];
  f.v = b.axes[(k + 2) % 3];
  f.hu = half_at(b, (k + 1) % 3);
  f.hv = half_at(b, (k + 2) % 3);
  return f;
}

/// The face whose outward normal is nearest `direction`.
Face face_toward(const OrientedBox& b, const Vec3& direction) {
  Face best;
  double best_dot = -2;
  for (int k = 0; k < 3; ++k)
    for (double s : {1.0, -1.0}) {
      const double d = (b.axes[k] * s).dot(direction);
      if (d > best_dot) best_dot = d, best = box_face(b, k, s);
    }
  return best;
}

OrientedBox aabb(const Vec3& lo, const Vec3& hi) {
  OrientedBox b;
  b.centre = (lo + hi) * 0.5;
  b.half = (hi - lo) * 0.5;
  return b;
}

/// Patch centres (a, b) in the face's (u, v) coordinates whose disk of radius r stays on the
/// face, nearest the face's centre first. Empty when the face is smaller than the disk.
std::vector<std::pair<double, double>> patch_centres(const Face& f, double r, double step) {
  auto grid = [&](double half) {
    std::vector<double> out;
    const double range = half - r;
    if (range < -1e-9) return out;
    if (range <= 0) return std::vector<double>{0.0};
    for (double a = 0; a < range; a += step) {
      out.push_back(a);
      if (a > 0) out.push_back(-a);
    }
    out.push_back(range), out.push_back(-range);
    return out;
  };
  const std::vector<double> as = grid(f.hu), bs = grid(f.hv);
  std::vector<std::pair<double, double>> out;
  for (double a : as)
    for (double b : bs) out.push_back({a, b});
  std::stable_sort(out.begin(), out.end(), [](const auto& p, const auto& q) {
    return p.first * p.first + p.second * p.second < q.first * q.first + q.second * q.second;
  });
  return out;
}

std::string mm(double m) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.0f", m * 1000);
  return buf;
}

/// The first obstacle `prism` enters deeper than the tolerance (nullptr: none).
const Obstacle* first_hit(const OrientedBox& prism, const std::vector<const Obstacle*>& obstacles,
                          double tolerance) {
  for (const Obstacle* o : obstacles)
    if (penetration_depth(prism, o->box) > tolerance) return o;
  return nullptr;
}

/// The obstacles that `region` (a box containing every swept volume tried) may touch.
std::vector<const Obstacle*> near(const std::vector<Obstacle>& all, const OrientedBox& region,
                                  double tolerance) {
  std::vector<const Obstacle*> out;
  for (const Obstacle& o : all)
    if (penetration_depth(region, o.box) > tolerance) out.push_back(&o);
  return out;
}

struct Reach {
  std::optional<ToolContact> contact;
  OrientedBox swept;
  std::string reason;  ///< when no contact
};

/// The first patch of diameter `d` on `face` (`label`: "the target's front face", ...) whose
/// swept volume `path(centre, margin)` is clear, nearest the face's centre first; `tilt_reach`
/// grows the obstacle search region up and down (a tilted face's patches lie higher or lower).
template <class Path>
Reach reach_face(const Face& face, double d, const std::vector<Obstacle>& obstacles,
                 const ToolConfig& c, const std::string& label, const char* tool,
                 const Vec3& direction, const char* face_name, double tilt_reach, Path path) {
  Reach out;
  const double r = d / 2;
  if (face.hu < r - 1e-9 || face.hv < r - 1e-9) {
    out.reason = label + " (" + mm(2 * face.hu) + " x " + mm(2 * face.hv) +
                 " mm) cannot hold the " + mm(d) + " mm " + tool;
    return out;
  }
  const std::vector<std::pair<double, double>> patches = patch_centres(face, r, c.patch_step);
  OrientedBox region = path(face.centre, std::max(face.hu, face.hv) + 2 * r);  // every patch's
  region.half.z += tilt_reach;
  const std::vector<const Obstacle*> candidates = near(obstacles, region, c.tolerance);
  for (const auto& [a, b] : patches) {
    const Vec3 p = face.centre + face.u * a + face.v * b;
    const OrientedBox prism = path(p, 0);
    const Obstacle* hit = first_hit(prism, candidates, c.tolerance);
    if (!hit) {
      out.contact = ToolContact{p, direction, face_name};
      out.swept = prism;
      return out;
    }
    if (out.reason.empty()) out.reason = hit->name + " is in the way of " + label;
  }
  return out;
}

/// A tool of diameter d pushed along +y (toward `face`, whose normal points to the opening) to
/// a patch on it: the swept prism runs from outside the shelf to the face.
Reach reach_front(const Face& face, double d, const std::vector<Obstacle>& obstacles,
                  const ToolConfig& c, const char* what, const char* tool, const Vec3& direction) {
  return reach_face(
      face, d, obstacles, c, what + std::string(" front face"), tool, direction, "front", 0,
      [&](const Vec3& p, double margin) { return front_path(p, face.normal, d, c, margin); });
}

/// The rod slid in horizontally along +y just above the support's top face, its tip over a
/// patch there, then pressed down.
Reach reach_top(const Face& face, const std::vector<Obstacle>& obstacles, const ToolConfig& c) {
  return reach_face(
      face, c.rod_diameter, obstacles, c, "the support's top face", "rod", face.normal * -1.0,
      "top", std::max(face.hu, face.hv),
      [&](const Vec3& p, double margin) { return top_path(p, face.normal, c, margin); });
}

}  // namespace

OrientedBox front_path(const Vec3& p, const Vec3& n, double d, const ToolConfig& c, double margin) {
  const double r = d / 2;
  // The prism ends where it first meets the face's plane (its nearest corner).
  double y_end = p.y;
  if (n.y < -1e-6) {
    y_end = 1e9;
    for (double dx : {-r, r})
      for (double dz : {-r, r}) y_end = std::min(y_end, p.y - (n.x * dx + n.z * dz) / n.y);
  }
  return aabb(
      {p.x - r - margin, -kOutside - c.cup_length, p.z - r - margin},
      {p.x + r + margin, std::max(y_end, -kOutside - c.cup_length + 1e-6), p.z + r + margin});
}

OrientedBox top_path(const Vec3& p, const Vec3& n, const ToolConfig& c, double margin) {
  const double d = c.rod_diameter, r = d / 2;
  double z_low = p.z;  // the face's highest point under the rod's tip
  if (n.z > 1e-6) {
    z_low = -1e9;
    for (double dx : {-r, r})
      for (double dy : {-r, r}) z_low = std::max(z_low, p.z - (n.x * dx + n.y * dy) / n.z);
  }
  z_low += c.rod_gap;
  return aabb({p.x - r - margin, -kOutside, z_low},
              {p.x + r + margin, p.y + r + margin, z_low + d});
}

std::vector<std::pair<OrientedBox, std::string>> shelf_obstacles(const Shelf& s) {
  std::vector<std::pair<OrientedBox, std::string>> out;
  for (const ShelfPanel& p : shelf_panels(s)) {
    OrientedBox b;
    b.centre = p.centre;
    b.half = p.half_size;
    const std::string name = p.name;  // "shelf_left" -> "the shelf's left wall"
    out.push_back({b, "the shelf's " + name.substr(6) + (name == "shelf_floor" ? "" : " wall")});
  }
  // The compartment's top: the board of the shelf above (no box reaches it in a pile).
  OrientedBox top;
  top.centre = {0, (s.depth + s.wall) / 2, s.height + s.wall / 2};
  top.half = {s.width / 2 + s.wall, (s.depth + s.wall) / 2, s.wall / 2};
  out.push_back({top, "the shelf's top board"});
  return out;
}

const char* to_string(Tool t) {
  switch (t) {
    case Tool::none:
      return "none";
    case Tool::cup:
      return "cup";
    case Tool::rod:
      return "rod";
  }
  return "?";
}

std::string Access::why() const {
  if (reachable) return "";
  return std::string(to_string(tool)) + ": " + reason;
}

Json to_json(const Access& a) {
  auto contact = [](const std::optional<ToolContact>& t) -> Json {
    if (!t) return nullptr;
    return {{"point_mm", {t->point.x * 1000, t->point.y * 1000, t->point.z * 1000}},
            {"direction", {t->direction.x, t->direction.y, t->direction.z}},
            {"face", t->face}};
  };
  return {{"reachable", a.reachable},
          {"tool", a.reachable ? Json(nullptr) : Json(to_string(a.tool))},
          {"reason", a.reachable ? Json(nullptr) : Json(a.reason)},
          {"cup", contact(a.cup)},
          {"rod", contact(a.rod)}};
}

void validate(const ToolConfig& c, const std::string& context) {
  auto in = [&](double v, double lo, double hi, const char* key) {
    if (!(v >= lo && v <= hi))
      throw Error(context + ": " + key + " must be in [" + std::to_string(lo) + ", " +
                  std::to_string(hi) + "]");
  };
  in(c.cup_diameter, 0.001, 0.5, "cup_diameter_m");
  in(c.cup_length, 0, 2, "cup_length_m");
  in(c.rod_diameter, 0.001, 0.5, "rod_diameter_m");
  in(c.max_face_tilt_deg, 0, 89, "max_face_tilt_deg");
  in(c.rod_gap, 0, 0.1, "rod_gap_m");
  in(c.tolerance, 0, 0.01, "tolerance_m");
  in(c.patch_step, 1e-4, 0.05, "patch_step_m");
  in(c.rod_front_face, 0, 1, "rod_front_face");
}

Access tool_access(const Scene& scene, int target, std::optional<int> support,
                   const ToolConfig& c) {
  const int n = static_cast<int>(scene.objects.size());
  if (target < 0 || target >= n) throw Error("tool access: target id out of range");
  if (support && (*support < 0 || *support >= n || *support == target))
    throw Error("tool access: support id out of range or equal to the target");
  std::vector<Obstacle> obstacles;
  for (int i = 0; i < n; ++i)
    obstacles.push_back({oriented_box(scene.objects[i]), "object " + std::to_string(i)});
  for (const auto& [box, name] : shelf_obstacles(scene.shelf)) obstacles.push_back({box, name});
  const double tilt_cos = std::cos(c.max_face_tilt_deg * kDeg) - 1e-9;
  char buf[200];

  Access a;
  const OrientedBox tbox = oriented_box(scene.objects[target]);
  const Face tface = face_toward(tbox, {0, -1, 0});
  Reach cup;
  if (-tface.normal.y < tilt_cos) {
    std::snprintf(buf, sizeof buf,
                  "the target has no face toward the opening (the nearest is %.0f deg off the "
                  "pull axis, at most %.0f allowed)",
                  std::acos(std::clamp(-tface.normal.y, -1.0, 1.0)) / kDeg, c.max_face_tilt_deg);
    cup.reason = buf;
  } else {
    cup = reach_front(tface, c.cup_diameter, obstacles, c, "the target's", "cup", {0, -1, 0});
  }
  if (!cup.contact) {
    a.reachable = false;
    a.tool = Tool::cup;
    a.reason = cup.reason;
    return a;
  }
  a.cup = cup.contact;
  if (!support) return a;

  // The rod, whose path must also stay out of the cup's: first beside the cup's patch found
  // above; failing that, the rod alone and then the cup again, around the rod's path.
  const OrientedBox sbox = oriented_box(scene.objects[*support]);
  auto reach_rod = [&](const std::vector<Obstacle>& obs) {
    std::string why_top, why_front;
    const Face top = face_toward(sbox, {0, 0, 1});
    Reach rod;
    if (top.normal.z < tilt_cos) {
      std::snprintf(buf, sizeof buf, "the support has no top face within %.0f deg of horizontal",
                    c.max_face_tilt_deg);
      why_top = buf;
    } else {
      rod = reach_top(top, obs, c);
      why_top = rod.reason;
    }
    if (!rod.contact && c.rod_front_face) {
      const Face front = face_toward(sbox, {0, -1, 0});
      if (-front.normal.y < tilt_cos) {
        why_front = "the support has no face toward the opening";
      } else {
        rod = reach_front(front, c.rod_diameter, obs, c, "the support's", "rod", {0, 1, 0});
        why_front = rod.reason;
      }
    }
    if (!rod.contact) rod.reason = why_top + (c.rod_front_face ? "; " + why_front : std::string());
    return rod;
  };
  std::vector<Obstacle> with_cup = obstacles;
  with_cup.push_back({cup.swept, "the cup's path"});
  Reach rod = reach_rod(with_cup);
  if (!rod.contact) {
    const Reach alone = reach_rod(obstacles);
    if (!alone.contact) {
      a.reachable = false;
      a.tool = Tool::rod;
      a.reason = alone.reason;
      return a;
    }
    std::vector<Obstacle> with_rod = obstacles;
    with_rod.push_back({alone.swept, "the rod's path"});
    const Reach cup2 =
        reach_front(tface, c.cup_diameter, with_rod, c, "the target's", "cup", {0, -1, 0});
    if (!cup2.contact) {
      a.reachable = false;
      a.tool = Tool::rod;
      a.reason = "every path of the rod to the support crosses the cup's (" + rod.reason + ")";
      return a;
    }
    a.cup = cup2.contact;
    rod = alone;
  }
  a.rod = rod.contact;
  return a;
}

}  // namespace shelfpick::sim
