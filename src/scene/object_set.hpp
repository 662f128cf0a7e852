// Object sets: the box types a pile is drawn from (configs/objects/*.json).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "common/geometry.hpp"
#include "common/json_util.hpp"

namespace shelfpick {

struct BoxType {
  std::string name;
  Vec3 size;  ///< width (x) x depth (y) x height (z) as seen from the camera, metres
};

struct ObjectSet {
  std::string name;
  std::vector<BoxType> boxes;
};

/// Load and validate an object-set file (schema in docs/formats.md, "Object sets").
ObjectSet load_object_set(const std::filesystem::path& path);
ObjectSet object_set_from_json(const Json& j, const std::string& context);
Json to_json(const ObjectSet& set);

}  // namespace shelfpick
