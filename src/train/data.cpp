#include "train/data.hpp"

#include <algorithm>
#include <opencv2/core.hpp>
#include <set>

#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/labels.hpp"
#include "model/input.hpp"

namespace shelfpick::train {

SampleCache::SampleCache(const Dataset& dataset, const model::ModelConfig& config)
    : config_(config), records_(dataset.records()) {
  if (records_.empty()) throw Error(dataset.folder().string() + ": the dataset has no samples");
  for (std::size_t i = 0; i < dataset.scenes().size(); ++i) {
    SceneView v = dataset.scene(i);
    scenes_[v.record.scene] = {v.depth, model::resize_nearest(v.instance, config_)};
  }
  for (const auto& r : records_)
    if (!scenes_.count(r.scene))
      throw Error(dataset.folder().string() + ": a sample refers to scene " +
                  std::to_string(r.scene) + ", which scenes.jsonl does not list");
}

const SampleCache::SceneImages& SampleCache::scene_of(std::size_t i) const {
  return scenes_.at(records_.at(i).scene);
}

cv::Mat SampleCache::label(std::size_t i) const {
  const SampleRecord& r = records_.at(i);
  return make_label(scene_of(i).instance, r.extract, r.support, r.collapsed);
}

Batch SampleCache::batch(const std::vector<std::size_t>& indices, const Augmentation& aug,
                         std::uint64_t seed) const {
  std::vector<torch::Tensor> depth, extract, support, label;
  for (std::size_t k = 0; k < indices.size(); ++k) {
    const std::size_t i = indices[k];
    const SampleRecord& r = records_.at(i);
    const SceneImages& s = scene_of(i);
    Rng rng(derive_seed(seed, k));
    cv::Mat d = aug.noise.enabled() ? apply_noise(s.depth, aug.noise, rng) : s.depth;
    cv::Mat inst = s.instance;
    if (aug.flip && rng.uniform() < 0.5) {
      cv::Mat fd, fi;
      cv::flip(d, fd, 1);
      cv::flip(inst, fi, 1);
      d = fd, inst = fi;
    }
    const std::string what = "sample " + std::to_string(i);
    depth.push_back(model::depth_input(d, config_, what));
    extract.push_back(model::mask_input(object_mask(inst, r.extract), config_, what));
    support.push_back(model::mask_input(object_mask(inst, r.support), config_, what));
    cv::Mat l = make_label(inst, r.extract, r.support, r.collapsed);
    label.push_back(torch::from_blob(l.data, {1, l.rows, l.cols}, torch::kUInt8).to(torch::kLong));
  }
  return {torch::cat(depth), torch::cat(extract), torch::cat(support), torch::cat(label)};
}

Split split_by_scene(const std::vector<SampleRecord>& records, double val_fraction,
                     std::uint64_t seed) {
  std::set<int> ids;
  for (const auto& r : records) ids.insert(r.scene);
  std::vector<int> scenes(ids.begin(), ids.end());
  Rng rng(derive_seed(seed, 0x5157));
  for (std::size_t i = scenes.size(); i > 1; --i) std::swap(scenes[i - 1], scenes[rng.below(i)]);
  std::size_t n_val = static_cast<std::size_t>(std::lround(val_fraction * scenes.size()));
  if (val_fraction > 0 && n_val == 0 && scenes.size() >= 2) n_val = 1;
  const std::set<int> val(scenes.begin(), scenes.begin() + static_cast<long>(n_val));
  Split s;
  for (std::size_t i = 0; i < records.size(); ++i)
    (val.count(records[i].scene) ? s.val : s.train).push_back(i);
  return s;
}

}  // namespace shelfpick::train
