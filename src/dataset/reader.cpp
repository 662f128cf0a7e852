#include "dataset/reader.hpp"

#include <map>
#include <set>
#include <sstream>

#include "camera/camera.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "dataset/labels.hpp"

namespace shelfpick {
namespace fs = std::filesystem;

namespace {
template <class F>
void for_lines(const DatasetStore& store, const std::string& rel, F f) {
  if (!store.has_file(rel))
    throw Error(store.name(rel) + ": missing (not a complete shelfpick dataset)");
  std::istringstream in(store.read(rel));
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    const std::string where = store.name(rel) + ":" + std::to_string(n);
    f(parse_json(line, where), where);
  }
}

void check_id(int id, int objects, const std::string& where, const char* field) {
  if (id < 0 || id >= objects)
    throw Error(where + ": '" + field + "' is object " + std::to_string(id) +
                ", but the scene has objects 0.." + std::to_string(objects - 1));
}
}  // namespace

Dataset::Dataset(const fs::path& folder, bool with_blocked) : store_(folder) {
  if (!store_.has_file("dataset.json"))
    throw Error(store_.name("dataset.json") + ": missing (not a complete shelfpick dataset)");
  config_ = parse_json(store_.read("dataset.json"), store_.name("dataset.json"));
  if (!config_.is_object() || config_.value("format", "") != "shelfpick-dataset")
    throw Error(store_.name("dataset.json") + ": not a shelfpick dataset config");
  // Every reader opens a dataset here, so this is where a shared dataset is checked: every
  // path stays inside the folder (or archive) and names a file, every index is in range.
  std::map<int, int> objects_of;  // scene index -> its number of objects
  for_lines(store_, "scenes.jsonl", [&](const Json& j, const std::string& where) {
    SceneRecord r = scene_record_from_json(j, where);
    if (r.objects < 1 || r.objects > kInstanceShelf - 1)
      throw Error(where + ": 'objects' must be in [1, " + std::to_string(kInstanceShelf - 1) +
                  "], got " + std::to_string(r.objects));
    if (!objects_of.emplace(r.scene, r.objects).second)
      throw Error(where + ": scene " + std::to_string(r.scene) + " is listed twice");
    for (int id : r.visible) check_id(id, r.objects, where, "visible");
    store_.check(r.folder, where, "folder", true);
    for (const char* f : {"depth.png", "instance.png", "scene.json"})
      store_.check(r.folder + "/" + f, where, "folder");
    scenes_.push_back(std::move(r));
  });
  std::set<std::string> checked;  // the scene images are shared by a scene's samples
  for_lines(store_, "manifest.jsonl", [&](const Json& j, const std::string& where) {
    SampleRecord r = sample_from_json(j, where);
    const auto scene = objects_of.find(r.scene);
    if (scene == objects_of.end())
      throw Error(where + ": scene " + std::to_string(r.scene) + " is not in scenes.jsonl");
    const int n = scene->second;
    check_id(r.extract, n, where, "extract");
    if (r.support) {
      check_id(*r.support, n, where, "support");
      if (*r.support == r.extract) throw Error(where + ": 'support' equals 'extract'");
    }
    for (int id : r.collapsed) check_id(id, n, where, "collapsed");
    for (const auto& m : r.motions) check_id(m.id, n, where, "motions.id");
    const std::pair<const std::string*, const char*> files[] = {
        {&r.depth, "depth"}, {&r.instance, "instance"}, {&r.scene_file, "scene_file"}};
    for (const auto& [path, field] : files)
      if (checked.insert(*path).second) store_.check(*path, where, field);
    if (r.blocked) ++blocked_;  // no collapse label: the pull was never done
    if (!r.blocked || with_blocked) samples_.push_back(std::move(r));
  });
}

const SampleRecord& Dataset::record(std::size_t i) const {
  if (i >= samples_.size())
    throw Error(store_.path().string() + ": sample " + std::to_string(i) + " out of range (" +
                std::to_string(samples_.size()) + " samples)");
  return samples_[i];
}

void Dataset::load_images(const std::string& depth, const std::string& instance, cv::Mat& d,
                          cv::Mat& inst) const {
  d = decode_image(store_.read(depth), store_.name(depth));
  inst = decode_image(store_.read(instance), store_.name(instance));
  if (d.type() != CV_16UC1)
    throw Error(store_.name(depth) + ": depth must be a 16-bit single-channel PNG");
  if (inst.type() != CV_8UC1)
    throw Error(store_.name(instance) + ": instance map must be an 8-bit grey PNG");
  if (d.size() != inst.size())
    throw Error(store_.name(instance) + ": size differs from its depth image");
}

Sample Dataset::sample(std::size_t i) const {
  const SampleRecord& r = record(i);
  Sample s;
  s.record = r;
  cv::Mat instance;
  load_images(r.depth, r.instance, s.depth, instance);
  s.extract_mask = object_mask(instance, r.extract);
  s.support_mask = object_mask(instance, r.support);
  s.label = label_of(instance, r);
  return s;
}

SceneView Dataset::scene(std::size_t i) const {
  if (i >= scenes_.size()) throw Error(store_.path().string() + ": scene index out of range");
  SceneView v;
  v.record = scenes_[i];
  load_images(v.record.folder + "/depth.png", v.record.folder + "/instance.png", v.depth,
              v.instance);
  const std::string scene_file = v.record.folder + "/scene.json";
  v.scene = scene_from_json(parse_json(store_.read(scene_file), store_.name(scene_file)),
                            store_.name(scene_file));
  return v;
}

}  // namespace shelfpick
