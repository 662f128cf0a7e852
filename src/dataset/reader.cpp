#include "dataset/reader.hpp"

#include <sstream>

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
}  // namespace

Dataset::Dataset(const fs::path& folder, bool with_blocked) : folder_(folder) {
  if (!fs::is_directory(folder)) throw Error(folder.string() + ": dataset folder does not exist");
  config_ = read_json_file(folder / "dataset.json");
  if (!config_.is_object() || config_.value("format", "") != "shelfpick-dataset")
    throw Error((folder / "dataset.json").string() + ": not a shelfpick dataset config");
  for_lines(folder / "manifest.jsonl", [&](const Json& j, const std::string& where) {
    SampleRecord r = sample_from_json(j, where);
    if (r.blocked) ++blocked_;  // no collapse label: the pull was never done
    if (!r.blocked || with_blocked) samples_.push_back(std::move(r));
  });
  for_lines(folder / "scenes.jsonl", [&](const Json& j, const std::string& where) {
    scenes_.push_back(scene_record_from_json(j, where));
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
