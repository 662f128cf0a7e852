#include "dataset/records.hpp"

#include <cmath>
#include <cstdio>
#include <limits>

#include "common/error.hpp"

namespace shelfpick {

std::string scene_folder(int index) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "scenes/%06d", index);
  return buf;
}

Json to_json(const SampleRecord& r) {
  return {{"scene", r.scene},
          {"extract", r.extract},
          {"support", r.support ? Json(*r.support) : Json(nullptr)},
          {"collapsed", r.collapsed},
          {"collapse_free", r.collapse_free()},
          {"verdict", r.verdict()},
          {"blocked", r.blocked ? Json(r.blocked_reason) : Json(nullptr)},
          {"target_removed", r.target_removed},
          {"reachable", r.reachable},
          {"unreachable", r.reachable ? Json(nullptr) : Json(r.unreachable)},
          {"motions", sim::to_json(r.motions)},
          {"object_set", r.object_set},
          {"seed", r.seed},
          {"depth", r.depth},
          {"instance", r.instance},
          {"scene_file", r.scene_file}};
}

namespace {
// Ids are range-checked against their scene when a dataset is opened (Dataset); here they
// only have to fit an int without wrapping.
constexpr long long kIntMin = std::numeric_limits<int>::min();
constexpr long long kIntMax = std::numeric_limits<int>::max();

std::vector<int> int_list(const JsonReader& r, const std::string& key) {
  std::vector<int> out;
  for (const Json& v : r.array(key)) {
    if (!v.is_number_integer() || v.get<long long>() < std::numeric_limits<int>::min() ||
        v.get<long long>() > std::numeric_limits<int>::max() ||
        (v.is_number_unsigned() && v.get<std::uint64_t>() > std::numeric_limits<int>::max()))
      throw Error(r.where(key) + " must hold integers that fit 32 bits");
    out.push_back(v.get<int>());
  }
  return out;
}
}  // namespace

SampleRecord sample_from_json(const Json& j, const std::string& context) {
  const JsonReader r(j, context);
  SampleRecord s;
  s.scene = r.int_in("scene", 0, kIntMax);
  s.extract = r.int_in("extract", kIntMin, kIntMax);
  if (!r.raw("support").is_null()) s.support = r.int_in("support", kIntMin, kIntMax);
  s.collapsed = int_list(r, "collapsed");
  r.boolean("collapse_free", true);
  r.string("verdict", "");
  if (r.has("blocked") && !r.raw("blocked").is_null()) {
    s.blocked = true;
    s.blocked_reason = r.string("blocked");
  }
  s.target_removed = r.boolean("target_removed", true);
  // Datasets written before the tool model have neither field: reachable is then unknown and
  // taken as true (what the simulator assumed then).
  s.reachable = r.boolean("reachable", true);
  if (r.has("unreachable") && !r.raw("unreachable").is_null())
    s.unreachable = r.string("unreachable");
  if (!s.reachable && s.unreachable.empty())
    throw Error(context + ": 'reachable' is false without an 'unreachable' reason");
  for (const Json& m : r.array("motions")) {
    const JsonReader mr(m, context + ": motions");
    sim::ObjectMotion mo;
    mo.id = mr.int_in("id", kIntMin, kIntMax);
    mo.translation = mr.number("translation_mm") / 1000;
    mo.rotation = mr.number("rotation_deg") * M_PI / 180;
    mo.left_shelf = mr.boolean("left_shelf", false);
    mo.collapsed = mr.boolean("collapsed", false);
    mr.finish();
    s.motions.push_back(mo);
  }
  s.object_set = r.string("object_set", "");
  s.seed = r.unsigned_integer("seed");
  s.depth = r.string("depth");
  s.instance = r.string("instance");
  s.scene_file = r.string("scene_file");
  r.finish();
  return s;
}

Json to_json(const SceneRecord& r) {
  return {{"scene", r.scene},
          {"seed", r.seed},
          {"objects", r.objects},
          {"style", r.style},
          {"visible", r.visible},
          {"samples", r.samples},
          {"unstable", r.unstable},
          {"blocked", r.blocked},
          {"phantom_contacts", r.phantom_contacts},
          {"rejected_left", r.rejected_left},
          {"rejected_unsettled", r.rejected_unsettled},
          {"folder", r.folder}};
}

SceneRecord scene_record_from_json(const Json& j, const std::string& context) {
  const JsonReader r(j, context);
  SceneRecord s;
  s.scene = r.int_in("scene", 0, kIntMax);
  s.seed = r.unsigned_integer("seed");
  s.objects = r.int_in("objects", 0, kIntMax);
  s.style = r.string("style", "");
  s.visible = int_list(r, "visible");
  s.samples = r.int_in("samples", 0, kIntMax);
  s.unstable = r.int_in("unstable", 0, 0, kIntMax);
  s.blocked = r.int_in("blocked", 0, 0, kIntMax);
  s.phantom_contacts = r.integer("phantom_contacts", 0);
  s.rejected_left = r.int_in("rejected_left", 0, 0, kIntMax);
  s.rejected_unsettled = r.int_in("rejected_unsettled", 0, 0, kIntMax);
  s.folder = r.string("folder");
  r.finish();
  return s;
}

}  // namespace shelfpick
