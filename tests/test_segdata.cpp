// The segmentation training images (dataset/segdata): what the records say is what was
// rendered, and a cut run resumes to the same files.
#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "dataset/segdata.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {

namespace fs = std::filesystem;

SegDataConfig small_config() {
  SegDataConfig c = default_segdata_config(SHELFPICK_SOURCE_DIR);
  c.piles = 3;
  c.views = 2;
  c.min_objects = 3;
  c.max_objects = 5;
  c.min_width = c.max_width = 256;
  return c;
}

// With every artefact and the noise off, each image is the exact render of the pile by the
// camera its record names: a record that does not describe its image would train the network
// on wrong intrinsics. The pile is remade from its seed the way make_seg_pile makes it.
TEST(SegData, RecordsDescribeTheirImagesAndArtefactsOnlyRemoveReturns) {
  SegDataConfig c = small_config();
  c.shadow_probability = c.dark_shelf_probability = c.eight_bit_probability = 0;
  c.hand_probability = c.tool_probability = c.seam_probability = c.stereo_probability = 0;
  c.max_labels = c.max_bands = c.max_marks = 0;
  c.noise = parse_noise("none", "noise");
  const SegPile exact = make_seg_pile(c, 1);
  ASSERT_EQ(exact.records.size(), 2u);
  for (std::size_t v = 0; v < 2; ++v) {
    const CameraConfig& cam = exact.records[v].camera;
    EXPECT_EQ(exact.depth[v].cols, cam.intrinsics.width);
    EXPECT_EQ(exact.depth[v].rows, cam.intrinsics.height);
    const Observation truth = render(exact.scene, cam);
    EXPECT_EQ(cv::norm(truth.depth, exact.depth[v], cv::NORM_INF), 0);
    EXPECT_EQ(cv::norm(truth.instance, exact.instance[v], cv::NORM_INF), 0);
    // Objects fill some of the image, and the shelf is seen around them.
    EXPECT_GT(cv::countNonZero((exact.instance[v] > 0) & (exact.instance[v] < kInstanceHand)), 100);
    EXPECT_GT(cv::countNonZero(exact.instance[v] == kInstanceShelf), 100);
  }
  // The same pile with the sensor model on: the same cameras and masks; the artefacts only
  // take returns away (shadows, labels, bands, marks, seams, a dark shelf) and move the rest by
  // noise. (Active stereo's flying pixels move returns off their surface: off here.)
  SegDataConfig noisy = small_config();
  noisy.shadow_probability = noisy.dark_shelf_probability = noisy.seam_probability = 1;
  noisy.hand_probability = noisy.tool_probability = noisy.stereo_probability = 0;
  noisy.eight_bit_probability = 0;
  const SegPile seen = make_seg_pile(noisy, 1);
  for (std::size_t v = 0; v < 2; ++v) {
    EXPECT_EQ(cv::norm(seen.instance[v], exact.instance[v], cv::NORM_INF), 0);
    const cv::Mat lost = (seen.depth[v] == 0) & (exact.depth[v] > 0);
    EXPECT_GT(cv::countNonZero(lost), 0) << "a dark shelf and shadows lose returns";
    EXPECT_EQ(cv::countNonZero((seen.depth[v] > 0) & (exact.depth[v] == 0)), 0);
    // No return on the shelf at all (dark shelf).
    EXPECT_EQ(cv::countNonZero((seen.depth[v] > 0) & (seen.instance[v] == kInstanceShelf)), 0);
  }
}

// Each image draws every noise term uniformly from zero up to the configured one (so the data
// has clean images as well as noisy ones); with noise_from_zero off every image gets the
// configured noise itself. The record names the noise its image got.
TEST(SegData, EachImageDrawsItsNoiseFromZeroUpToTheConfiguredTerms) {
  SegDataConfig c = small_config();
  c.views = 12;
  c.min_width = c.max_width = 64;
  c.noise = parse_noise("gaussian=3,dropout=0.02,scale=0.003,edge=2", "noise");
  c.stereo_noise = parse_noise("gaussian=8,dropout=0.03,scale=0.005,edge=1", "noise");
  c.stereo_probability = 0.5;  // the active-stereo images draw from their own noise
  const SegPile drawn = make_seg_pile(c, 0);
  std::set<double> gaussians;
  std::set<int> edges;
  std::set<std::string> sensors;
  for (const auto& r : drawn.records) {
    const NoiseModel n = parse_noise(r.noise, r.depth);
    const NoiseModel& most = r.sensor == "stereo" ? c.stereo_noise : c.noise;
    sensors.insert(r.sensor);
    EXPECT_GE(n.gaussian_mm, 0);
    EXPECT_LE(n.gaussian_mm, most.gaussian_mm);
    EXPECT_LE(n.dropout, most.dropout);
    EXPECT_LE(n.scale, most.scale);
    EXPECT_LE(n.edge_px, most.edge_px);
    gaussians.insert(n.gaussian_mm);
    edges.insert(n.edge_px);
  }
  EXPECT_EQ(sensors, (std::set<std::string>{"stereo", "structured"}));
  EXPECT_EQ(gaussians.size(), drawn.records.size()) << "each image draws its own";
  EXPECT_TRUE(edges.count(0)) << "some images have no edge dropouts";
  c.noise_from_zero = false;
  c.stereo_probability = 0;
  for (const auto& r : make_seg_pile(c, 0).records) EXPECT_EQ(r.noise, to_string(c.noise));
}

// A pile may draw a box set of its own: then every box's size lies in the configured range,
// and the record names the set "random"; with the probability 0 no pile does.
TEST(SegData, RandomSetsDrawBoxSizesInTheirRange) {
  SegDataConfig c = small_config();
  c.views = 1;
  c.min_width = c.max_width = 64;
  c.random_set_probability = 1;
  c.random_box_min_m = {0.05, 0.06, 0.02};
  c.random_box_max_m = {0.08, 0.09, 0.04};
  const SegPile p = make_seg_pile(c, 0);
  EXPECT_EQ(p.object_set, "random");
  EXPECT_EQ(p.records.at(0).object_set, "random");
  ASSERT_FALSE(p.scene.objects.empty());
  for (const auto& o : p.scene.objects) {
    EXPECT_GE(o.size.x, 0.05 - 1e-9);
    EXPECT_LE(o.size.x, 0.08 + 1e-9);
    EXPECT_GE(o.size.y, 0.06 - 1e-9);
    EXPECT_LE(o.size.y, 0.09 + 1e-9);
    EXPECT_GE(o.size.z, 0.02 - 1e-9);
    EXPECT_LE(o.size.z, 0.04 + 1e-9);
  }
  c.random_set_probability = 0;
  EXPECT_NE(make_seg_pile(c, 0).object_set, "random");
}

// A run cut after a pile and its manifest lines (files of the next pile half written) gives,
// run again, the same manifest and the same images as one uncut run, whatever the workers.
TEST(SegData, ACutRunResumesToTheSameFiles) {
  const SegDataConfig c = small_config();
  const fs::path a = test::work_dir("segdata_whole"), b = test::work_dir("segdata_cut");
  SegDataOptions two;
  two.workers = 2;
  const SegDataSummary whole = generate_segdata(c, a, two);
  EXPECT_TRUE(whole.complete);
  EXPECT_EQ(whole.images, 6);
  SegDataOptions one;
  one.workers = 1;
  generate_segdata(c, b, one);
  // Cut: the last pile's line is gone, its manifest lines half there, one image missing.
  std::string piles = read_file(b / "piles.jsonl");
  piles.erase(piles.rfind('\n', piles.size() - 2) + 1);
  write_file_atomic(b / "piles.jsonl", piles);
  std::string manifest = read_file(b / "manifest.jsonl");
  manifest.resize(manifest.size() - 40);
  write_file_atomic(b / "manifest.jsonl", manifest);
  fs::remove(b / "piles/000002/v1-depth.png");
  const SegDataSummary resumed = generate_segdata(c, b, one);
  EXPECT_EQ(resumed.piles_before, 2);
  EXPECT_EQ(resumed.piles_new, 1);
  EXPECT_EQ(read_file(a / "manifest.jsonl"), read_file(b / "manifest.jsonl"));
  for (const auto& r : read_segdata_manifest(b)) {
    EXPECT_EQ(read_file(a / r.depth), read_file(b / r.depth)) << r.depth;
    EXPECT_EQ(read_file(a / r.instance), read_file(b / r.instance)) << r.instance;
  }
  // Another config into the same folder is refused, naming what differs.
  SegDataConfig other = c;
  other.views = 3;
  try {
    generate_segdata(other, b, one);
    FAIL() << "a different config was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'views' differs"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace shelfpick
