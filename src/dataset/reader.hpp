// Reading a generated dataset: samples as (depth, E mask, S mask, label), and scenes.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <vector>

#include "common/json_util.hpp"
#include "dataset/records.hpp"
#include "dataset/store.hpp"
#include "scene/scene.hpp"

namespace shelfpick {

/// One training sample, images in the pixel space of the view before the extraction.
struct Sample {
  cv::Mat depth;         ///< CV_16UC1, mm
  cv::Mat extract_mask;  ///< CV_8UC1, 0/255
  cv::Mat support_mask;  ///< CV_8UC1, 0/255 (all 0 for "no support")
  cv::Mat label;         ///< CV_8UC1, class ids 0 B, 1 E, 2 S, 3 C
  SampleRecord record;
};

/// The stored view of one scene.
struct SceneView {
  SceneRecord record;
  cv::Mat depth, instance;
  Scene scene;
};

class Dataset {
 public:
  /// Opens `folder` (dataset.json, manifest.jsonl, scenes.jsonl), or a packed dataset (one tar
  /// file of such a folder, `shelfpick pack`); throws Error naming the file when something is
  /// missing or malformed.
  /// `with_blocked`: keep the blocked samples too (labelled by label_of; for training).
  explicit Dataset(const std::filesystem::path& folder, bool with_blocked = false);

  /// The labelled samples: every manifest line but the blocked ones (verdict "blocked"),
  /// unless opened with_blocked.
  std::size_t size() const { return samples_.size(); }
  /// Manifest lines whose pull was blocked (left out unless opened with_blocked).
  std::size_t blocked() const { return blocked_; }
  const SampleRecord& record(std::size_t i) const;
  const std::vector<SampleRecord>& records() const { return samples_; }
  /// Sample i with its images (labels derived from the instance map on load).
  Sample sample(std::size_t i) const;

  const std::vector<SceneRecord>& scenes() const { return scenes_; }
  SceneView scene(std::size_t i) const;

  const Json& config() const { return config_; }
  /// The folder (or archive) it was opened from.
  const std::filesystem::path& folder() const { return store_.path(); }
  const DatasetStore& store() const { return store_; }

 private:
  /// Depth and instance map of a scene folder, checked for type and size.
  void load_images(const std::string& depth, const std::string& instance, cv::Mat& d,
                   cv::Mat& inst) const;
  DatasetStore store_;
  Json config_;
  std::vector<SampleRecord> samples_;
  std::vector<SceneRecord> scenes_;
  std::size_t blocked_ = 0;
};

}  // namespace shelfpick
