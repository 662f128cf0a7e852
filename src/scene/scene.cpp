#include "scene/scene.hpp"

#include <cstdio>

#include "common/atomic_file.hpp"
#include "common/error.hpp"

namespace shelfpick {

Json to_json(const Scene& scene) {
  Json objects = Json::array();
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    const auto& o = scene.objects[i];
    const Quat& q = o.pose.orientation;
    objects.push_back({{"id", i},
                       {"type", o.type},
                       {"size_m", vec3_json(o.size)},
                       {"position_m", vec3_json(o.pose.position)},
                       {"quaternion_wxyz", {q.w, q.x, q.y, q.z}}});
  }
  const auto& s = scene.shelf;
  const auto& m = scene.material;
  return {
      {"format", "shelfpick-scene"},
      {"version", 1},
      {"shelf",
       {{"width_m", s.width}, {"depth_m", s.depth}, {"height_m", s.height}, {"wall_m", s.wall}}},
      {"material",
       {{"static_friction", m.static_friction},
        {"dynamic_friction", m.dynamic_friction},
        {"restitution", m.restitution},
        {"density_kg_m3", m.density}}},
      {"object_set", scene.object_set},
      {"seed", scene.seed},
      {"style", scene.style},
      {"objects", objects}};
}

Scene scene_from_json(const Json& j, const std::string& context) {
  JsonReader r(j, context);
  if (!r.has("format") || !r.raw("format").is_string() || r.string("format") != "shelfpick-scene")
    throw Error(context + ": not a shelfpick scene file ('format' is not \"shelfpick-scene\")");
  if (r.integer("version") != 1) throw Error(r.where("version") + " must be 1");
  Scene scene;
  JsonReader s = r.child("shelf");
  scene.shelf.width = s.number_in("width_m", scene.shelf.width, 0.05, 5, "m");
  scene.shelf.depth = s.number_in("depth_m", scene.shelf.depth, 0.05, 5, "m");
  scene.shelf.height = s.number_in("height_m", scene.shelf.height, 0.05, 5, "m");
  scene.shelf.wall = s.number_in("wall_m", scene.shelf.wall, 0.001, 0.5, "m");
  s.finish();
  JsonReader m = r.child("material");
  scene.material.static_friction =
      m.number_in("static_friction", scene.material.static_friction, 1e-3, 5);
  scene.material.dynamic_friction =
      m.number_in("dynamic_friction", scene.material.dynamic_friction, 1e-3, 5);
  scene.material.restitution = m.number_in("restitution", scene.material.restitution, 0, 0.99);
  scene.material.density = m.number_in("density_kg_m3", scene.material.density, 1, 50000, "kg/m^3");
  m.finish();
  scene.object_set = r.string("object_set", "");
  if (r.has("seed")) scene.seed = r.unsigned_integer("seed");
  scene.style = r.string("style", "");
  const Json& objects = r.array("objects");
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const std::string ctx = context + ": objects[" + std::to_string(i) + "]";
    JsonReader o(objects[i], ctx);
    if (o.has("id") && o.integer("id") != static_cast<long long>(i))
      throw Error(ctx + ": 'id' must equal its index " + std::to_string(i));
    SceneObject obj;
    obj.type = o.string("type", "");
    obj.size = vec3_from_json(o.array("size_m"), ctx + ": 'size_m'");
    for (double x : {obj.size.x, obj.size.y, obj.size.z})
      if (!(x >= 0.001 && x <= 5))
        throw Error(ctx + ": 'size_m' must be in [0.001, 5] m in every dimension, got " +
                    number_text(x));
    obj.pose.position = vec3_from_json(o.array("position_m"), ctx + ": 'position_m'");
    const Json& q = o.array("quaternion_wxyz");
    if (q.size() != 4 || !q[0].is_number() || !q[1].is_number() || !q[2].is_number() ||
        !q[3].is_number())
      throw Error(ctx + ": 'quaternion_wxyz' must be an array of 4 numbers");
    obj.pose.orientation = {q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                            q[3].get<double>()};
    const Quat& qq = obj.pose.orientation;
    const double n2 = qq.w * qq.w + qq.x * qq.x + qq.y * qq.y + qq.z * qq.z;
    if (!(n2 > 0.98 && n2 < 1.02))
      throw Error(ctx + ": 'quaternion_wxyz' must be a unit quaternion");
    o.finish();
    const Vec3& c = obj.pose.position;
    if (!scene.shelf.contains(c.x, c.y, c.z)) {
      char text[200];
      std::snprintf(text, sizeof text,
                    ": 'position_m' [%.3f, %.3f, %.3f] lies outside the shelf interior (x within "
                    "+-%.3f, y 0..%.3f, z 0..%.3f m)",
                    c.x, c.y, c.z, scene.shelf.width / 2, scene.shelf.depth, scene.shelf.height);
      throw Error(ctx + text);
    }
    scene.objects.push_back(obj);
  }
  r.finish();
  return scene;
}

Scene load_scene(const std::filesystem::path& path) {
  return scene_from_json(read_json_file(path), path.string());
}

std::string scene_file_text(const Scene& scene) { return to_json(scene).dump(2) + "\n"; }

void save_scene(const Scene& scene, const std::filesystem::path& path) {
  write_file_atomic(path, scene_file_text(scene));
}

void check_object_id(const Scene& scene, long long id, const std::string& context) {
  if (id < 0 || id >= static_cast<long long>(scene.objects.size()))
    throw Error(context + ": object id " + std::to_string(id) + " is out of range (the scene has " +
                std::to_string(scene.objects.size()) + " objects, ids 0.." +
                std::to_string(static_cast<long long>(scene.objects.size()) - 1) + ")");
}

std::vector<Vec3> box_corners(const SceneObject& object) {
  std::vector<Vec3> corners;
  for (int i = 0; i < 8; ++i) {
    const Vec3 local{(i & 1 ? 0.5 : -0.5) * object.size.x, (i & 2 ? 0.5 : -0.5) * object.size.y,
                     (i & 4 ? 0.5 : -0.5) * object.size.z};
    corners.push_back(object.pose.position + object.pose.orientation.rotate(local));
  }
  return corners;
}

}  // namespace shelfpick
