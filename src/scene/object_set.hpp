// Object sets: the box types a pile is drawn from (configs/objects/*.json).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "common/geometry.hpp"
#include "common/json_util.hpp"
#include "common/rng.hpp"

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

/// A set of its own for one pile (named "random"): 2-5 box types whose width, depth and height
/// are each uniform in [min, max] (segdata's and generate's random sets).
ObjectSet random_object_set(const Vec3& min, const Vec3& max, Rng& rng);

}  // namespace shelfpick
