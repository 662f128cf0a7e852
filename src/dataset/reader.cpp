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
void for_lines(const fs::path& path, F f) {
  if (!fs::exists(path))
    throw Error(path.string() + ": missing (not a complete shelfpick dataset)");
  std::istringstream in(read_file(path));
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    f(parse_json(line, path.string() + ":" + std::to_string(n)),
      path.string() + ":" + std::to_string(n));
  }
}

/// A path from a manifest or scene list: relative, and inside the dataset folder once resolved
/// (no "..", no absolute path, no link out of it), naming an existing file (or folder).
/// `root` is weakly_canonical(folder), computed once per dataset.
void check_inside(const fs::path& folder, const fs::path& root, const std::string& rel,
                  const std::string& where, const char* field, bool is_folder = false) {
  const fs::path p(rel);
  auto bad = [&](const std::string& why) {
    throw Error(where + ": '" + field + "' " + why + " ('" + rel + "')");
  };
  if (rel.empty()) bad("is empty");
  if (p.is_absolute() || p.has_root_name() || p.has_root_directory())
    bad("must be a path relative to the dataset folder");
  for (const auto& part : p.lexically_normal())
    if (part == "..") bad("must not leave the dataset folder");
  std::error_code ec;
  const fs::path real = fs::weakly_canonical(folder / p, ec);
  const auto rel_to_root = real.lexically_relative(root);
  if (ec || rel_to_root.empty() || *rel_to_root.begin() == "..")
    bad("resolves outside the dataset folder");
  if (is_folder ? !fs::is_directory(real) : !fs::is_regular_file(real))
    bad(is_folder ? "names no folder" : "names no file");
}

void check_id(int id, int objects, const std::string& where, const char* field) {
  if (id < 0 || id >= objects)
    throw Error(where + ": '" + field + "' is object " + std::to_string(id) +
                ", but the scene has objects 0.." + std::to_string(objects - 1));
}
}  // namespace

Dataset::Dataset(const fs::path& folder, bool with_blocked) : folder_(folder) {
  if (!fs::is_directory(folder)) throw Error(folder.string() + ": dataset folder does not exist");
  config_ = read_json_file(folder / "dataset.json");
  if (!config_.is_object() || config_.value("format", "") != "shelfpick-dataset")
    throw Error((folder / "dataset.json").string() + ": not a shelfpick dataset config");
  // Every reader opens a dataset here, so this is where a shared dataset is checked: every
  // path stays inside the folder and names a file, every index is in range.
  std::map<int, int> objects_of;  // scene index -> its number of objects
  std::error_code root_ec;
  const fs::path root = fs::weakly_canonical(folder, root_ec);
  if (root_ec) throw Error(folder.string() + ": cannot resolve the dataset folder");
  for_lines(folder / "scenes.jsonl", [&](const Json& j, const std::string& where) {
    SceneRecord r = scene_record_from_json(j, where);
    if (r.objects < 1 || r.objects > kInstanceShelf - 1)
      throw Error(where + ": 'objects' must be in [1, " + std::to_string(kInstanceShelf - 1) +
                  "], got " + std::to_string(r.objects));
    if (!objects_of.emplace(r.scene, r.objects).second)
      throw Error(where + ": scene " + std::to_string(r.scene) + " is listed twice");
    for (int id : r.visible) check_id(id, r.objects, where, "visible");
    check_inside(folder, root, r.folder, where, "folder", true);
    for (const char* f : {"depth.png", "instance.png", "scene.json"})
      check_inside(folder, root, r.folder + "/" + f, where, "folder");
    scenes_.push_back(std::move(r));
  });
  std::set<std::string> checked;  // the scene images are shared by a scene's samples
  for_lines(folder / "manifest.jsonl", [&](const Json& j, const std::string& where) {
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
      if (checked.insert(*path).second) check_inside(folder, root, *path, where, field);
    if (r.blocked) ++blocked_;  // no collapse label: the pull was never done
    if (!r.blocked || with_blocked) samples_.push_back(std::move(r));
  });
}

const SampleRecord& Dataset::record(std::size_t i) const {
  if (i >= samples_.size())
    throw Error(folder_.string() + ": sample " + std::to_string(i) + " out of range (" +
                std::to_string(samples_.size()) + " samples)");
  return samples_[i];
}

void Dataset::load_images(const std::string& depth, const std::string& instance, cv::Mat& d,
                          cv::Mat& inst) const {
  d = read_png(folder_ / depth);
  inst = read_png(folder_ / instance);
  if (d.type() != CV_16UC1)
    throw Error((folder_ / depth).string() + ": depth must be a 16-bit single-channel PNG");
  if (inst.type() != CV_8UC1)
    throw Error((folder_ / instance).string() + ": instance map must be an 8-bit grey PNG");
  if (d.size() != inst.size())
    throw Error((folder_ / instance).string() + ": size differs from its depth image");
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
  if (i >= scenes_.size()) throw Error(folder_.string() + ": scene index out of range");
  SceneView v;
  v.record = scenes_[i];
  load_images(v.record.folder + "/depth.png", v.record.folder + "/instance.png", v.depth,
              v.instance);
  v.scene = load_scene(folder_ / v.record.folder / "scene.json");
  return v;
}

}  // namespace shelfpick
