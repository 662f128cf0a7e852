#include "scene/object_set.hpp"

#include "common/error.hpp"

namespace shelfpick {

ObjectSet object_set_from_json(const Json& j, const std::string& context) {
  JsonReader r(j, context);
  ObjectSet set;
  set.name = r.string("name");
  const std::string units = r.string("units", "mm");
  if (units != "mm") throw Error(r.where("units") + " must be \"mm\"");
  const Json& boxes = r.array("boxes");
  if (boxes.empty()) throw Error(r.where("boxes") + " is empty");
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    const std::string ctx = context + ": boxes[" + std::to_string(i) + "]";
    JsonReader b(boxes[i], ctx);
    BoxType box;
    box.name = b.string("name", "box" + std::to_string(i));
    const Json& size = b.array("size");
    if (size.size() != 3) throw Error(ctx + ": 'size' must be [width, depth, height] in mm");
    double v[3];
    for (int k = 0; k < 3; ++k) {
      if (!size[k].is_number()) throw Error(ctx + ": 'size' must hold numbers");
      v[k] = size[k].get<double>();
      if (!(v[k] >= 1 && v[k] <= 5000))
        throw Error(ctx + ": sizes must be in [1, 5000] mm, got " + size.dump());
    }
    box.size = {v[0] / 1000, v[1] / 1000, v[2] / 1000};
    b.finish();
    set.boxes.push_back(box);
  }
  r.finish();
  return set;
}

ObjectSet load_object_set(const std::filesystem::path& path) {
  return object_set_from_json(read_json_file(path), path.string());
}

Json to_json(const ObjectSet& set) {
  Json boxes = Json::array();
  for (const auto& b : set.boxes)
    boxes.push_back(
        {{"name", b.name}, {"size", {b.size.x * 1000, b.size.y * 1000, b.size.z * 1000}}});
  return {{"name", set.name}, {"units", "mm"}, {"boxes", boxes}};
}

ObjectSet random_object_set(const Vec3& min, const Vec3& max, Rng& rng) {
  ObjectSet set;
  set.name = "random";
  const int types = 2 + static_cast<int>(rng.below(4));
  for (int t = 0; t < types; ++t)
    set.boxes.push_back(
        {"R" + std::to_string(t + 1),
         {rng.uniform(min.x, max.x), rng.uniform(min.y, max.y), rng.uniform(min.z, max.z)}});
  return set;
}

}  // namespace shelfpick
