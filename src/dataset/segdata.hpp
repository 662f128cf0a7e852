// `shelfpick segdata`: training images for the learned segmenter (issue 33). Settled piles of
// every style and count (no extractions), each seen by several cameras drawn at random — pose,
// focal length and size — through the sensor model (projector shadows, dark labels, a dark
// shelf, noise and dropouts, 8-bit and JPEG depth, a hand in view), with the render's exact
// instance masks. Sharded and resumable like `generate` (dataset/writer.hpp); deterministic in
// the config and the pile index, whatever the worker count.
//
// The shelf, material, physics and settling are the generator's defaults.
//
// Folder: segdata.json (the config), piles.jsonl (one line per finished pile), manifest.jsonl
// (one line per image, SegImageRecord), piles/NNNNNN/vK-depth.png (16-bit mm as the sensor
// delivers it, 0 = no return) and vK-instance.png (8-bit: 0 nothing, id + 1 object id,
// kInstanceHand a hand or tool, kInstanceShelf the shelf).
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "common/json_util.hpp"
#include "scene/object_set.hpp"
#include "scene/physics_settings.hpp"
#include "scene/spawn.hpp"
#include "sim/pile.hpp"

namespace shelfpick {

/// Instance value of a hand or tool in front of the shelf (not an object to segment).
constexpr int kInstanceHand = 254;

struct SegDataConfig {
  std::vector<ObjectSet> sets;      ///< one drawn per pile (default: same and various)
  std::vector<std::string> styles;  ///< one drawn per pile (default: every pile style)
  /// A pile draws, with this probability, a set of its own instead: 2-5 box types whose width,
  /// depth and height are each uniform in random_box_min_m..random_box_max_m (object_set
  /// "random"), so that the network meets sizes beyond the named sets'.
  double random_set_probability = 0.5;
  Vec3 random_box_min_m{0.06, 0.06, 0.015}, random_box_max_m{0.16, 0.17, 0.06};
  int min_objects = 3, max_objects = 10;  ///< boxes per pile, uniform (flat/spread: at most 9)
  int views = 10;                         ///< images per pile
  /// Camera: distance from the shelf's opening, lateral offset, height, aim, yaw and pitch.
  FrontPoseRange pose{0.4, 1.2, 0.08, 0.17, {0, 0.15, 0.08}, 15, 15};
  double height_jitter_m = 0.08;                ///< camera height drawn in pose.height_m +- this
  int min_width = 256, max_width = 640;         ///< image width in px (height: 3/4 or 4/5 of it)
  double min_hfov_deg = 55, max_hfov_deg = 75;  ///< horizontal field of view (real sensors)
  double shadow_probability = 0.6;              ///< projector shadows in an image
  double min_baseline_m = 0.04, max_baseline_m = 0.10;
  int max_labels = 3;  ///< dark labels: 0..max_labels per image
  double dark_shelf_probability = 0.3;
  double eight_bit_probability = 0.5;  ///< depth stored as 8 bits over the shelf's range
  double jpeg_probability = 0.5;       ///< of the 8-bit images: JPEG-compressed (quality 80-95)
  double hand_probability = 0.3;       ///< a gripper-sized block in front of the pile
  /// What real sensors show beyond that (issue 40's comparison with the real photos; each
  /// drawn only when its value is above zero, so that sets made before stay as they were):
  int max_bands = 2;              ///< printed bands without returns across a face: 0..max per image
  int max_marks = 2;              ///< text-like marks: 0..max boxes per image
  double seam_probability = 0.6;  ///< no return along the seams between boxes ...
  int max_seam_px = 3;            ///< ... 1..max px on each side
  double tool_probability = 0.2;  ///< a rod-like tool held into the view
  /// 8-bit images: the range is drawn min_range_mm..max_range_mm long, starting
  /// near_margin_mm (0..this) before the shelf's opening; nearer returns clip to 255 (read as no
  /// return, as plan reads them). Both 0: the range of sets made before (2 cm before the
  /// opening to 40 cm behind it, nearer returns lost).
  double min_range_mm = 150, max_range_mm = 450, near_margin_mm = 60;
  /// Another sensor family: active stereo (no projector shadows; holes where the second camera
  /// cannot see, beside foreground edges; flying pixels; noise growing with z^2 drawn from
  /// zero up to stereo_noise).
  double stereo_probability = 0.25;
  double min_stereo_baseline_m = 0.04, max_stereo_baseline_m = 0.1;
  int max_flying_px = 2;
  NoiseModel stereo_noise;
  /// The sensor noise's largest terms (default_segdata_config: gaussian 3 mm, 2 % dropouts,
  /// scale 0.003, edge dropouts 2 px).
  NoiseModel noise;
  /// Each image draws every term of `noise` uniformly from zero up to it (edge: 0..edge_px), so
  /// that exact and clean renders are in the data too; false: every image gets `noise` itself.
  bool noise_from_zero = true;
  std::uint64_t seed = 1;
  int piles = 3000;
  int shard = 0, num_shards = 1;
};

/// The config with the defaults filled in: the object sets of `source_dir`/configs/objects
/// (same, various; `novel` stays out, it is kept for testing) and every pile style.
SegDataConfig default_segdata_config(const std::filesystem::path& source_dir);
Json to_json(const SegDataConfig& config);
/// Applies a settings file's fields (any of to_json's but sets, seed, piles and shards;
/// `sets` as paths of object-set files) onto `config`. Unknown fields and invalid values are
/// errors naming `context`.
void apply_segdata_settings(SegDataConfig& config, const Json& settings,
                            const std::string& context);
/// Throws Error naming the field when a value is out of range.
void validate(const SegDataConfig& config);

/// One image of the dataset (a manifest line).
struct SegImageRecord {
  int pile = 0, view = 0;
  std::string depth, instance;  ///< paths relative to the dataset folder
  CameraConfig camera;          ///< the true camera (intrinsics and pose)
  std::string object_set, style;
  int objects = 0;
  double shadow_baseline_m = 0;
  int labels = 0;
  bool dark_shelf = false, eight_bit = false, jpeg = false, hand = false;
  std::string noise;  ///< the noise this image got (a noise spec)
  /// Sets made since the real-sensor artefacts (empty / 0 before): "structured" or "stereo",
  /// the artefacts as a spec (camera/noise.hpp), a tool in view, the 8-bit range.
  std::string sensor, artefacts;
  bool tool = false;
  double near_mm = 0, far_mm = 0;
};
Json to_json(const SegImageRecord& r);
SegImageRecord seg_image_from_json(const Json& j, const std::string& context);

/// What one pile gives: its images (depth as delivered, instance) and their records.
struct SegPile {
  std::vector<SegImageRecord> records;
  std::vector<cv::Mat> depth, instance;
  Scene scene;  ///< the settled pile
  int objects = 0;
  std::string object_set, style;
  std::uint64_t seed = 0;
};
/// Pile `index` of the dataset (deterministic in config and index).
SegPile make_seg_pile(const SegDataConfig& config, int index);

/// One image of a scene seen by `camera` through the sensor model of `config`, its artefacts
/// drawn from `rng`: fills the record's sensor fields; returns depth (16-bit mm) and instance.
std::pair<cv::Mat, cv::Mat> render_sensor_view(const Scene& scene, const CameraConfig& camera,
                                               const SegDataConfig& config, Rng& rng,
                                               SegImageRecord& record);

struct SegDataSummary {
  int piles_before = 0, piles_new = 0, piles_total = 0;
  long long images = 0;
  double wall_s = 0;
  bool complete = false;
};
struct SegDataOptions {
  int workers = 0;  ///< 0 = all cores
  std::function<void(int done, int total, double elapsed_s)> progress;
  const std::atomic<bool>* stop = nullptr;
};

/// Generate (or continue) the dataset of `config` in `folder`.
SegDataSummary generate_segdata(const SegDataConfig& config, const std::filesystem::path& folder,
                                const SegDataOptions& options = {});

/// The manifest of a segdata folder (its complete lines). Throws Error naming the file.
std::vector<SegImageRecord> read_segdata_manifest(const std::filesystem::path& folder);

}  // namespace shelfpick
