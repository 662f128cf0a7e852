// Exact geometry of oriented boxes: how deep two boxes interpenetrate (separating-axis test),
// and how deep a box sweeps into another when it is translated. Used by the simulator to reject
// impossible contacts and to find a held support in the pull path, and by its tests.
#pragma once

#include <array>
#include <vector>

#include "common/geometry.hpp"
#include "scene/scene.hpp"

namespace shelfpick {

struct OrientedBox {
  Vec3 centre;
  std::array<Vec3, 3> axes{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};  ///< unit, right-handed
  Vec3 half;                                                    ///< half extents along axes
};

OrientedBox oriented_box(const SceneObject& object);
/// The shelf's panels (shelf_panels) as oriented boxes.
std::vector<OrientedBox> shelf_panel_boxes(const Shelf& shelf);

/// Overlap of the two boxes' projections on a unit axis (m; <= 0: the axis separates them).
double projected_overlap(const OrientedBox& a, const OrientedBox& b, const Vec3& axis);

/// Penetration depth bound of two boxes by the separating-axis theorem: the smallest projected
/// overlap over the 15 candidate axes (the 3 face normals of each box and the 9 edge-edge
/// cross products). <= 0 when the boxes are apart (then it is minus a lower bound of their
/// distance); > 0 is the depth that a translation along the best axis must remove.
double penetration_depth(const OrientedBox& a, const OrientedBox& b);

/// The same bound over the 6 face normals only (never smaller than penetration_depth): an
/// upper bound of how deep any contact point between the two boxes can lie.
double face_penetration_bound(const OrientedBox& a, const OrientedBox& b);

/// The deepest penetration_depth of `moving` into `fixed` while `moving` is translated by
/// s * direction for s in [0, distance] (sampled every `step` m, both ends included).
double swept_penetration(const OrientedBox& moving, const OrientedBox& fixed, const Vec3& direction,
                         double distance, double step = 0.001);

}  // namespace shelfpick
