#include "dataset/records.hpp"

#include <cmath>
#include <cstdio>

#include "common/error.hpp"

namespace shelfpick {

std::string scene_folder(int index) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "scenes/%06d", index);
  return buf;
}

Json to_json(const SampleRecord& r) {
  Json motions = Json::array();
  for (const auto& m : r.motions)
    motions.push_back({{"id", m.id},
                       {"translation_mm", m.translation * 1000},
                       {"rotation_deg", m.rotation * 180 / M_PI},
                       {"left_shelf", m.left_shelf},
                       {"collapsed", m.collapsed}});
  return {{"scene", r.scene},
          {"extract", r.extract},
          {"support", r.support ? Json(*r.support) : Json(nullptr)},
          {"collapsed", r.collapsed},
          {"collapse_free", r.collapse_free()},
          {"verdict", r.verdict()},
          {"blocked", r.blocked ? Json(r.blocked_reason) : Json(nullptr)},
          {"target_removed", r.target_removed},
          {"motions", motions},
          {"object_set", r.object_set},
          {"seed", r.seed},
          {"depth", r.depth},
          {"instance", r.instance},
          {"scene_file", r.scene_file}};
}

namespace {
std::vector<int> int_list(const JsonReader& r, const std::string& key) {
  std::vector<int> out;
  for (const Json& v : r.array(key)) {
    if (!v.is_number_integer()) throw Error(r.where(key) + " must hold integers");
    out.push_back(v.get<int>());
  }
  return out;
}
}  // namespace

SampleRecord sample_from_json(const Json& j, const std::string& context) {
  const JsonReader r(j, context);
  SampleRecord s;
  s.scene = static_cast<int>(r.integer("scene"));
  s.extract = static_cast<int>(r.integer("extract"));
  if (!r.raw("support").is_null()) s.support = static_cast<int>(r.integer("support"));
  s.collapsed = int_list(r, "collapsed");
  r.boolean("collapse_free", true);
  r.string("verdict", "");
  if (r.has("blocked") && !r.raw("blocked").is_null()) {
    s.blocked = true;
    s.blocked_reason = r.string("blocked");
  }
  s.target_removed = r.boolean("target_removed", true);
  for (const Json& m : r.array("motions")) {
    const JsonReader mr(m, context + ": motions");
    sim::ObjectMotion mo;
    mo.id = static_cast<int>(mr.integer("id"));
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
  s.scene = static_cast<int>(r.integer("scene"));
  s.seed = r.unsigned_integer("seed");
  s.objects = static_cast<int>(r.integer("objects"));
  s.style = r.string("style", "");
  s.visible = int_list(r, "visible");
  s.samples = static_cast<int>(r.integer("samples"));
  s.unstable = static_cast<int>(r.integer("unstable", 0));
  s.blocked = static_cast<int>(r.integer("blocked", 0));
  s.phantom_contacts = r.integer("phantom_contacts", 0);
  s.rejected_left = static_cast<int>(r.integer("rejected_left", 0));
  s.rejected_unsettled = static_cast<int>(r.integer("rejected_unsettled", 0));
  s.folder = r.string("folder");
  r.finish();
  return s;
}

}  // namespace shelfpick
