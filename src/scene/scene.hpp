// Scene: a shelf with a pile of boxes, the value type every stage passes forward.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/geometry.hpp"
#include "common/json_util.hpp"
#include "scene/shelf.hpp"

namespace shelfpick {

struct SceneObject {
  std::string type;  ///< box type name from the object set
  Vec3 size;         ///< full extents along the box's own x, y, z (m)
  Pose pose;         ///< centre and orientation in the shelf frame
};

struct Scene {
  Shelf shelf;
  Material material;
  std::string object_set;            ///< name of the object set the boxes came from
  std::string style;                 ///< pile style it was spawned with ("" if unknown)
  std::uint64_t seed = 0;            ///< seed of the pile (informational)
  std::vector<SceneObject> objects;  ///< object id = index in this vector
};

/// Scene file (JSON, SI units, exact round trip); schema in docs/formats.md, "Scene files".
Json to_json(const Scene& scene);
Scene scene_from_json(const Json& j, const std::string& context);
Scene load_scene(const std::filesystem::path& path);
/// The text of a scene file (what save_scene writes).
std::string scene_file_text(const Scene& scene);
void save_scene(const Scene& scene, const std::filesystem::path& path);

/// Throws Error naming `context` if an object id is out of range.
void check_object_id(const Scene& scene, long long id, const std::string& context);

/// Corner points of an object's box in the shelf frame.
std::vector<Vec3> box_corners(const SceneObject& object);

}  // namespace shelfpick
