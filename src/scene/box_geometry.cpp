#include "scene/box_geometry.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace shelfpick {

OrientedBox oriented_box(const SceneObject& o) {
  OrientedBox b;
  b.centre = o.pose.position;
  const Quat q = o.pose.orientation.normalized();
  b.axes = {q.rotate({1, 0, 0}), q.rotate({0, 1, 0}), q.rotate({0, 0, 1})};
  b.half = o.size * 0.5;
  return b;
}

std::vector<OrientedBox> shelf_panel_boxes(const Shelf& shelf) {
  std::vector<OrientedBox> out;
  for (const ShelfPanel& p : shelf_panels(shelf)) {
    OrientedBox b;
    b.centre = p.centre;
    b.half = p.half_size;
    out.push_back(b);
  }
  return out;
}

namespace {

double radius(const OrientedBox& b, const Vec3& axis) {
  return b.half.x * std::abs(b.axes[0].dot(axis)) + b.half.y * std::abs(b.axes[1].dot(axis)) +
         b.half.z * std::abs(b.axes[2].dot(axis));
}

}  // namespace

double projected_overlap(const OrientedBox& a, const OrientedBox& b, const Vec3& axis) {
  return radius(a, axis) + radius(b, axis) - std::abs((b.centre - a.centre).dot(axis));
}

double face_penetration_bound(const OrientedBox& a, const OrientedBox& b) {
  double best = std::numeric_limits<double>::infinity();
  for (const Vec3& axis : a.axes) best = std::min(best, projected_overlap(a, b, axis));
  for (const Vec3& axis : b.axes) best = std::min(best, projected_overlap(a, b, axis));
  return best;
}

double penetration_depth(const OrientedBox& a, const OrientedBox& b) {
  double best = face_penetration_bound(a, b);
  for (const Vec3& ea : a.axes)
    for (const Vec3& eb : b.axes) {
      const Vec3 c = ea.cross(eb);
      const double n = c.norm();
      if (n < 1e-6) continue;  // parallel edges: covered by the face normals
      best = std::min(best, projected_overlap(a, b, c * (1.0 / n)));
    }
  return best;
}

double swept_penetration(const OrientedBox& moving, const OrientedBox& fixed, const Vec3& direction,
                         double distance, double step) {
  const Vec3 d = direction.normalized();
  const int n = std::max(1, static_cast<int>(std::ceil(distance / step)));
  double deepest = -std::numeric_limits<double>::infinity();
  OrientedBox m = moving;
  for (int i = 0; i <= n; ++i) {
    m.centre = moving.centre + d * (distance * i / n);
    deepest = std::max(deepest, penetration_depth(m, fixed));
  }
  return deepest;
}

}  // namespace shelfpick
