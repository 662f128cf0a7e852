#include "train/data.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <opencv2/core.hpp>
#include <set>
#include <tuple>

#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/labels.hpp"
#include "model/input.hpp"

namespace shelfpick::train {

DataSource parse_data_source(const std::string& text, const std::string& flag) {
  DataSource s{text, 1};
  const std::size_t colon = text.rfind(':');
  if (colon != std::string::npos && colon + 1 < text.size()) {
    const std::string w = text.substr(colon + 1);
    char* end = nullptr;
    const double v = std::strtod(w.c_str(), &end);
    if (end && *end == '\0') {  // "DIR:NUMBER"
      if (!(v > 0) || !std::isfinite(v))
        throw Error(flag + " " + text + ": the weight must be a number > 0, got '" + w + "'");
      s.folder = text.substr(0, colon);
      s.weight = v;
    }
  }
  if (s.folder.empty()) throw Error(flag + ": empty dataset folder");
  return s;
}

SampleCache::SampleCache(const std::vector<DataSource>& sources, const model::ModelConfig& config,
                         std::size_t cache_bytes, bool with_blocked)
    : config_(config), capacity_bytes_(cache_bytes) {
  if (sources.empty()) throw Error("training data: no dataset given");
  for (const auto& s : sources) {
    datasets_.emplace_back(s.folder, with_blocked);
    weights_.push_back(s.weight);
  }
  open();
}

SampleCache::SampleCache(const Dataset& dataset, const model::ModelConfig& config,
                         std::size_t cache_bytes)
    : config_(config), datasets_{dataset}, weights_{1.0}, capacity_bytes_(cache_bytes) {
  open();
}

void SampleCache::open() {
  scene_pos_.resize(datasets_.size());
  for (std::size_t d = 0; d < datasets_.size(); ++d) {
    const Dataset& ds = datasets_[d];
    if (ds.size() == 0) throw Error(ds.folder().string() + ": the dataset has no samples");
    for (std::size_t i = 0; i < ds.scenes().size(); ++i) scene_pos_[d][ds.scenes()[i].scene] = i;
    for (std::size_t i = 0; i < ds.size(); ++i) {
      if (!scene_pos_[d].count(ds.record(i).scene))
        throw Error(ds.folder().string() + ": a sample refers to scene " +
                    std::to_string(ds.record(i).scene) + ", which scenes.jsonl does not list");
      index_.push_back({static_cast<std::uint32_t>(d), static_cast<std::uint32_t>(i)});
    }
  }
}

const SampleRecord& SampleCache::record(std::size_t i) const {
  const Entry& e = index_.at(i);
  return datasets_[e.source].record(e.record);
}

std::size_t SampleCache::loads() const {
  std::lock_guard<std::mutex> lock(mu_);
  return loads_;
}

std::size_t SampleCache::peak_scenes() const {
  std::lock_guard<std::mutex> lock(mu_);
  return peak_;
}

std::shared_ptr<const SampleCache::SceneImages> SampleCache::scene_of(std::size_t i) const {
  const Entry& e = index_.at(i);
  const int scene = datasets_[e.source].record(e.record).scene;
  const Key key = pile_key(i);
  {
    std::lock_guard<std::mutex> lock(mu_);
    const auto it = cached_.find(key);
    if (it != cached_.end()) {
      lru_.splice(lru_.begin(), lru_, it->second);
      return it->second->second;
    }
  }
  // Read outside the lock (decoding is the slow part); a rare double read is harmless.
  SceneView v = datasets_[e.source].scene(scene_pos_[e.source].at(scene));
  auto images = std::make_shared<SceneImages>(
      SceneImages{v.depth, model::resize_nearest(v.instance, config_)});
  std::lock_guard<std::mutex> lock(mu_);
  ++loads_;
  if (!cached_.count(key)) {
    lru_.emplace_front(key, images);
    cached_[key] = lru_.begin();
    held_bytes_ += images->bytes();
    while (held_bytes_ > capacity_bytes_ && lru_.size() > 1) {
      held_bytes_ -= lru_.back().second->bytes();
      cached_.erase(lru_.back().first);
      lru_.pop_back();
    }
    peak_ = std::max(peak_, lru_.size());
  }
  return images;
}

cv::Mat SampleCache::label(std::size_t i) const {
  const SampleRecord& r = record(i);
  return label_of(scene_of(i)->instance, r);
}

std::array<float, 3> outcome_label(const SampleRecord& r) {
  return {r.collapse_free() ? 0.f : 1.f, r.blocked ? 1.f : 0.f, r.reachable ? 0.f : 1.f};
}

std::uint64_t SampleCache::pile_key(std::size_t i) const {
  return (std::uint64_t(index_.at(i).source) << 32) | static_cast<std::uint32_t>(record(i).scene);
}

namespace {

torch::Tensor outcome_tensor(std::vector<std::array<float, 3>> rows) {
  return torch::from_blob(rows.data(), {static_cast<std::int64_t>(rows.size()), 3}, torch::kFloat32)
      .clone();
}

/// One draw of the augmentation for a depth image and its instance map (at the model's size):
/// the noise (drawn from zero with noise_from_zero), then a left-right flip of both.
std::pair<cv::Mat, cv::Mat> augmented(const cv::Mat& depth, const cv::Mat& instance,
                                      const Augmentation& aug, Rng& rng) {
  const NoiseModel noise = aug.noise_from_zero ? noise_from_zero(aug.noise, rng) : aug.noise;
  cv::Mat d = noise.enabled() ? apply_noise(depth, noise, rng) : depth;
  cv::Mat inst = instance;
  if (aug.flip && rng.uniform() < 0.5) {
    cv::Mat fd, fi;
    cv::flip(d, fd, 1);
    cv::flip(inst, fi, 1);
    d = fd, inst = fi;
  }
  return {d, inst};
}

torch::Tensor label_tensor(const cv::Mat& l) {
  return torch::from_blob(l.data, {1, l.rows, l.cols}, torch::kUInt8).to(torch::kLong);
}

}  // namespace

PileBatch SampleCache::pile_batch(const std::vector<std::size_t>& indices, const Augmentation& aug,
                                  std::uint64_t seed) const {
  PileBatch out;
  std::vector<torch::Tensor> depth, masks, label;
  std::vector<std::array<float, 3>> outcome;
  std::uint64_t key = 0;
  cv::Mat inst;
  std::map<int, std::int64_t> mask_of;  // this pile's object id -> row in masks
  for (std::size_t k = 0; k < indices.size(); ++k) {
    const std::size_t i = indices[k];
    const SampleRecord& r = record(i);
    const std::string what = "sample " + std::to_string(i);
    if (k == 0 || pile_key(i) != key) {  // a new pile: its depth, one draw of augmentation
      key = pile_key(i);
      const std::shared_ptr<const SceneImages> s = scene_of(i);
      Rng rng(derive_seed(seed, depth.size()));
      cv::Mat d;
      std::tie(d, inst) = augmented(s->depth, s->instance, aug, rng);
      depth.push_back(model::depth_input(d, config_, what));
      mask_of.clear();
    }
    auto mask_row = [&](int id) {
      const auto it = mask_of.find(id);
      if (it != mask_of.end()) return it->second;
      masks.push_back(model::mask_input(object_mask(inst, id), config_, what));
      return mask_of[id] = static_cast<std::int64_t>(masks.size()) - 1;
    };
    out.pairs.pile.push_back(static_cast<std::int64_t>(depth.size()) - 1);
    out.pairs.extract.push_back(mask_row(r.extract));
    out.pairs.support.push_back(r.support ? mask_row(*r.support) : -1);
    label.push_back(label_tensor(label_of(inst, r)));
    outcome.push_back(outcome_label(r));
  }
  out.pairs.depth3 = torch::cat(depth);
  out.pairs.masks = torch::cat(masks);
  out.label = torch::cat(label);
  out.outcome = outcome_tensor(outcome);
  return out;
}

Batch SampleCache::batch(const std::vector<std::size_t>& indices, const Augmentation& aug,
                         std::uint64_t seed) const {
  std::vector<torch::Tensor> depth, extract, support, label;
  std::vector<std::array<float, 3>> outcome;
  for (std::size_t k = 0; k < indices.size(); ++k) {
    const std::size_t i = indices[k];
    const SampleRecord& r = record(i);
    const std::shared_ptr<const SceneImages> s = scene_of(i);
    Rng rng(derive_seed(seed, k));
    const auto [d, inst] = augmented(s->depth, s->instance, aug, rng);
    const std::string what = "sample " + std::to_string(i);
    depth.push_back(model::depth_input(d, config_, what));
    extract.push_back(model::mask_input(object_mask(inst, r.extract), config_, what));
    support.push_back(model::mask_input(object_mask(inst, r.support), config_, what));
    label.push_back(label_tensor(label_of(inst, r)));
    outcome.push_back(outcome_label(r));
  }
  return {torch::cat(depth), torch::cat(extract), torch::cat(support), torch::cat(label),
          outcome_tensor(outcome)};
}

namespace {

/// Splits (source, scene) piles; `source` may be all zeros (one dataset).
Split split_piles(std::size_t n, const std::function<std::size_t(std::size_t)>& source,
                  const std::function<int(std::size_t)>& scene, double val_fraction,
                  std::uint64_t seed) {
  std::map<std::size_t, std::set<int>> ids;
  for (std::size_t i = 0; i < n; ++i) ids[source(i)].insert(scene(i));
  std::set<std::pair<std::size_t, int>> val;
  for (const auto& [src, set] : ids) {
    std::vector<int> scenes(set.begin(), set.end());
    Rng rng(src == 0 ? derive_seed(seed, 0x5157) : derive_seed(seed, 0x5157, src));
    for (std::size_t i = scenes.size(); i > 1; --i) std::swap(scenes[i - 1], scenes[rng.below(i)]);
    std::size_t n_val = static_cast<std::size_t>(std::lround(val_fraction * scenes.size()));
    if (val_fraction > 0 && n_val == 0 && scenes.size() >= 2) n_val = 1;
    for (std::size_t k = 0; k < n_val; ++k) val.insert({src, scenes[k]});
  }
  Split s;
  for (std::size_t i = 0; i < n; ++i)
    (val.count({source(i), scene(i)}) ? s.val : s.train).push_back(i);
  return s;
}

}  // namespace

Split split_by_scene(const std::vector<SampleRecord>& records, double val_fraction,
                     std::uint64_t seed) {
  return split_piles(
      records.size(), [](std::size_t) { return std::size_t(0); },
      [&](std::size_t i) { return records[i].scene; }, val_fraction, seed);
}

Split split_by_scene(const SampleCache& samples, double val_fraction, std::uint64_t seed) {
  return split_piles(
      samples.size(), [&](std::size_t i) { return samples.source_of(i); },
      [&](std::size_t i) { return samples.record(i).scene; }, val_fraction, seed);
}

std::vector<std::size_t> epoch_order(const SampleCache& samples,
                                     const std::vector<std::size_t>& train, std::size_t count,
                                     std::uint64_t seed) {
  Rng rng(seed);
  auto shuffle = [&rng](std::vector<std::size_t>& v) {
    for (std::size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[rng.below(i)]);
  };
  bool equal = true;
  for (std::size_t d = 1; d < samples.sources(); ++d)
    equal = equal && samples.weight(d) == samples.weight(0);
  std::vector<std::size_t> order;
  if (equal) {
    order = train;
    shuffle(order);
    if (count > 0 && count < order.size()) order.resize(count);
    return order;
  }
  if (count == 0) count = train.size();
  std::vector<std::vector<std::size_t>> by_source(samples.sources());
  for (std::size_t i : train) by_source[samples.source_of(i)].push_back(i);
  double total = 0;
  for (std::size_t d = 0; d < by_source.size(); ++d)
    total += samples.weight(d) * double(by_source[d].size());
  for (std::size_t d = 0; d < by_source.size(); ++d) {
    if (by_source[d].empty()) continue;
    const auto share = static_cast<std::size_t>(
        std::llround(double(count) * samples.weight(d) * double(by_source[d].size()) / total));
    std::vector<std::size_t> pass;
    for (std::size_t k = 0; k < share; ++k) {
      if (pass.empty()) {  // a new shuffled pass over this source
        pass = by_source[d];
        shuffle(pass);
      }
      order.push_back(pass.back());
      pass.pop_back();
    }
  }
  shuffle(order);
  return order;
}

std::vector<std::vector<std::size_t>> pile_steps(const SampleCache& samples,
                                                 const std::vector<std::size_t>& order,
                                                 std::size_t batch) {
  if (batch < 1) throw Error("pile steps: batch must be >= 1");
  std::vector<std::uint64_t> piles;  // in the order of their first sample
  std::unordered_map<std::uint64_t, std::vector<std::size_t>> of;
  for (std::size_t i : order) {
    const std::uint64_t key = samples.pile_key(i);
    auto& v = of[key];
    if (v.empty()) piles.push_back(key);
    v.push_back(i);
  }
  std::vector<std::vector<std::size_t>> steps;
  std::vector<std::size_t> step;
  for (std::uint64_t key : piles) {
    const auto& v = of[key];
    for (std::size_t a = 0; a < v.size(); a += batch) {
      const std::size_t len = std::min(batch, v.size() - a);
      if (!step.empty() && step.size() + len > batch) steps.push_back(std::move(step)), step = {};
      step.insert(step.end(), v.begin() + static_cast<long>(a),
                  v.begin() + static_cast<long>(a + len));
    }
  }
  if (!step.empty()) steps.push_back(std::move(step));
  return steps;
}

}  // namespace shelfpick::train
