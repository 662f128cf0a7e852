#include <gtest/gtest.h>

#include "sim/access.hpp"

#include <fstream>
#include <map>
#include <set>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "dataset/export.hpp"
#include "dataset/generator.hpp"
#include "dataset/labels.hpp"
#include "dataset/merge.hpp"
#include "dataset/reader.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {
namespace fs = std::filesystem;

/// A small, quick config: 3 boxes per pile, 96 x 96 images.
GeneratorConfig small_config(int scenes) {
  GeneratorConfig c;
  c.objects = load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json");
  c.pile.num_objects = 3;
  c.camera = camera_from_json({{"width", 96}, {"height", 96}}, "camera");
  c.scenes = scenes;
  c.seed = 42;
  return c;
}

GenerateOptions workers(int n) {
  GenerateOptions o;
  o.workers = n;
  return o;
}

TEST(Dataset, SameSeedGivesIdenticalFilesWithOneAndTwoWorkers) {
  const auto a = test::fresh_dir("det1"), b = test::fresh_dir("det2");
  const GeneratorConfig c = small_config(4);
  const GenerateSummary sa = generate_dataset(c, a, workers(1));
  const GenerateSummary sb = generate_dataset(c, b, workers(2));
  EXPECT_TRUE(sa.complete && sb.complete);
  EXPECT_GT(sa.samples, 4);
  EXPECT_EQ(sa.samples, sb.samples);
  EXPECT_EQ(test::tree_digest(a), test::tree_digest(b));
}

TEST(Dataset, ResumeAfterAStopEqualsAnUninterruptedRun) {
  const GeneratorConfig c = small_config(4);
  const auto full = test::fresh_dir("resume_full"), part = test::fresh_dir("resume_part");
  generate_dataset(c, full, workers(2));

  GenerateOptions first = workers(2);
  first.max_new_scenes = 2;
  const GenerateSummary s1 = generate_dataset(c, part, first);
  EXPECT_FALSE(s1.complete);
  EXPECT_EQ(s1.scenes, 2);
  // Simulate a kill in the middle of the next scene: a partial manifest line and a half-made
  // scene folder that never reached scenes.jsonl.
  {
    std::ofstream m(part / "manifest.jsonl", std::ios::app);
    m << "{\"scene\":2,\"extract\":0,\"supp";
  }
  fs::create_directories(part / "scenes/000002");
  write_file_atomic(part / "scenes/000002/depth.png", "garbage");
  const GenerateSummary s2 = generate_dataset(c, part, workers(1));
  EXPECT_TRUE(s2.complete);
  EXPECT_EQ(s2.scenes_before, 2);
  EXPECT_EQ(test::tree_digest(full), test::tree_digest(part));
  // Once more on the complete folder: nothing to do, returns at once (it used to wait forever).
  const GenerateSummary s3 = generate_dataset(c, part, workers(2));
  EXPECT_TRUE(s3.complete);
  EXPECT_EQ(s3.scenes_new, 0);
  EXPECT_EQ(test::tree_digest(full), test::tree_digest(part));
}

TEST(Dataset, ShardsMergeIntoTheUnshardedDataset) {
  const GeneratorConfig c = small_config(3);
  const auto whole = test::fresh_dir("shard_whole");
  generate_dataset(c, whole, workers(2));
  std::vector<fs::path> shards;
  for (int k = 0; k < 2; ++k) {
    GeneratorConfig ck = c;
    ck.shard = k;
    ck.num_shards = 2;
    shards.push_back(test::fresh_dir("shard_" + std::to_string(k)));
    generate_dataset(ck, shards.back(), workers(1));
  }
  const auto merged = test::fresh_dir("shard_merged");
  EXPECT_THROW(merge_datasets({shards[0]}, merged), Error);  // one shard missing
  merge_datasets(shards, merged);
  EXPECT_EQ(test::tree_digest(whole), test::tree_digest(merged));
}

TEST(Dataset, LabelsPartitionTheImageAndMatchTheMasks) {
  const auto dir = test::fresh_dir("labels");
  generate_dataset(small_config(2), dir, workers(2));
  const Dataset data(dir);
  ASSERT_GT(data.size(), 0u);
  int with_support = 0, with_collapse = 0;
  for (std::size_t i = 0; i < data.size(); ++i) {
    const Sample s = data.sample(i);
    ASSERT_EQ(s.label.size(), s.depth.size());
    ASSERT_EQ(s.label.type(), CV_8UC1);
    const cv::Mat instance = read_png(dir / s.record.instance);
    int counts[4] = {0, 0, 0, 0};
    for (int v = 0; v < s.label.rows; ++v)
      for (int u = 0; u < s.label.cols; ++u) {
        const int l = s.label.at<std::uint8_t>(v, u);
        ASSERT_LE(l, 3);
        ++counts[l];
        EXPECT_EQ(l == kExtract, s.extract_mask.at<std::uint8_t>(v, u) == 255);
        EXPECT_EQ(l == kSupport, s.support_mask.at<std::uint8_t>(v, u) == 255);
        // C is exactly the pixels of collapsed objects (that are neither E nor S).
        const int id = instance.at<std::uint8_t>(v, u) - 1;
        const bool in_c = std::count(s.record.collapsed.begin(), s.record.collapsed.end(), id) > 0;
        if (l != kExtract && l != kSupport) {
          EXPECT_EQ(l == kCollapse, in_c);
        }
      }
    EXPECT_EQ(counts[0] + counts[1] + counts[2] + counts[3], int(s.label.total()));
    EXPECT_GT(counts[kExtract], 0);  // E is a visible object
    with_support += s.record.support.has_value();
    with_collapse += counts[kCollapse] > 0;
    EXPECT_EQ(s.record.support.has_value(), counts[kSupport] > 0);
  }
  EXPECT_GT(with_support, 0);
  EXPECT_GT(with_collapse, 0);
}

TEST(Dataset, EverySceneHasEachVisibleCandidateOnce) {
  const auto dir = test::fresh_dir("candidates");
  generate_dataset(small_config(2), dir, workers(2));
  const Dataset data(dir);
  std::size_t total = 0;
  for (const SceneRecord& s : data.scenes()) {
    const std::size_t k = s.visible.size();
    EXPECT_EQ(static_cast<std::size_t>(s.samples + s.unstable), k * k);  // k E's x (k-1 S + none)
    total += s.samples;
  }
  EXPECT_EQ(total, data.size());
  // Every sample is simulated, reachable or not, and records what the tool model says of it.
  for (const SampleRecord& r : data.records()) {
    const sim::Access a =
        sim::tool_access(load_scene(dir / r.scene_file), r.extract, r.support, sim::ToolConfig{});
    EXPECT_EQ(r.reachable, a.reachable) << r.scene << " " << r.extract;
    EXPECT_EQ(r.unreachable, a.why());
  }
}

TEST(Dataset, ExportWritesEveryFile) {
  const auto dir = test::fresh_dir("export_src"), out = test::fresh_dir("export_out");
  generate_dataset(small_config(1), dir, workers(1));
  const Dataset data(dir);
  const std::size_t n = export_samples(data, out, 0, 3);
  EXPECT_EQ(n, std::min<std::size_t>(3, data.size()));
  for (const char* part : {"depth", "extract", "support", "label", "preview"})
    EXPECT_TRUE(fs::exists(out / ("sample_000000_" + std::string(part) + ".png"))) << part;
  EXPECT_EQ(read_png(out / "sample_000000_depth.png").type(), CV_16UC1);
  EXPECT_EQ(read_png(out / "sample_000000_preview.png").type(), CV_8UC3);
}

TEST(Dataset, CandidatePairsCountsAndOrder) {
  const auto p = candidate_pairs({2, 5, 7});
  ASSERT_EQ(p.size(), 9u);
  EXPECT_EQ(p[0].first, 2);
  EXPECT_FALSE(p[0].second.has_value());
  EXPECT_EQ(*p[1].second, 5);
  EXPECT_TRUE(candidate_pairs({}).empty());
  EXPECT_EQ(candidate_pairs({4}).size(), 1u);
}

TEST(Dataset, PickCandidatesTakesKDistinctWithOneWithoutSupport) {
  const auto all = candidate_pairs({1, 2, 3, 4});  // 16 candidates, 4 without support
  Rng r0(1);
  EXPECT_EQ(pick_candidates(all, 0, r0), all);
  EXPECT_EQ(pick_candidates(all, 16, r0), all);
  std::set<std::pair<int, int>> seen;
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    Rng a(seed), b(seed);
    const auto p = pick_candidates(all, 4, a);
    EXPECT_EQ(p, pick_candidates(all, 4, b));  // seeded
    ASSERT_EQ(p.size(), 4u);
    int bare = 0;
    std::size_t at = 0;
    std::set<std::pair<int, int>> mine;
    for (const auto& c : p) {
      bare += !c.second.has_value();
      const std::pair<int, int> key{c.first, c.second.value_or(-1)};
      mine.insert(key);
      seen.insert(key);
      while (at < all.size() && all[at] != c) ++at;  // a subsequence of the input
      EXPECT_LT(at, all.size());
    }
    EXPECT_EQ(mine.size(), 4u);  // distinct
    EXPECT_GE(bare, 1);
  }
  EXPECT_EQ(seen.size(), all.size());  // every candidate can be drawn
}

TEST(Dataset, BlockedSamplesAreLabelledAsFailuresWhenKept) {
  // A 3 x 1 instance map: object 0, object 1, object 2.
  cv::Mat inst(1, 3, CV_8UC1);
  inst.at<std::uint8_t>(0, 0) = 1, inst.at<std::uint8_t>(0, 1) = 2, inst.at<std::uint8_t>(0, 2) = 3;
  SampleRecord r;
  r.extract = 0;
  r.support = 1;
  r.collapsed = {2};
  cv::Mat ok = label_of(inst, r);
  EXPECT_EQ(ok.at<std::uint8_t>(0, 0), kExtract);
  EXPECT_EQ(ok.at<std::uint8_t>(0, 1), kSupport);
  EXPECT_EQ(ok.at<std::uint8_t>(0, 2), kCollapse);
  r.blocked = true;
  r.collapsed = {};
  cv::Mat bad = label_of(inst, r);  // the pull failed: E and S are the failure region
  EXPECT_EQ(bad.at<std::uint8_t>(0, 0), kCollapse);
  EXPECT_EQ(bad.at<std::uint8_t>(0, 1), kCollapse);
  EXPECT_EQ(bad.at<std::uint8_t>(0, 2), kBackground);
  // A dataset with blocked lines: left out by default, kept on request.
  const auto dir = test::fresh_dir("blocked_kept");
  GeneratorConfig c = small_config(4);
  generate_dataset(c, dir, workers(2));
  const Dataset plain(dir), all(dir, true);
  EXPECT_EQ(all.size(), plain.size() + plain.blocked());
  std::size_t blocked = 0;
  for (const auto& rec : all.records()) blocked += rec.blocked;
  EXPECT_EQ(blocked, plain.blocked());
}

TEST(Dataset, SamplesPerSceneLimitsTheCandidatesAndRecordsTheStyle) {
  const auto dir = test::fresh_dir("per_scene");
  GeneratorConfig c = small_config(3);
  c.samples_per_scene = 3;
  c.pile.style = "upright";
  generate_dataset(c, dir, workers(2));
  const Dataset data(dir);
  EXPECT_EQ(data.config().at("labels").at("samples_per_scene"), 3);
  EXPECT_EQ(data.config().at("pile").at("style"), "upright");
  std::map<int, int> bare;
  for (const SampleRecord& r : data.records()) bare[r.scene] += !r.support.has_value();
  for (const SceneRecord& s : data.scenes()) {
    const std::size_t k = s.visible.size();
    EXPECT_EQ(static_cast<std::size_t>(s.samples + s.unstable), std::min<std::size_t>(3, k * k));
    EXPECT_EQ(s.style, "upright");
    if (s.unstable == 0 && s.blocked == 0) {
      EXPECT_GE(bare[s.scene], 1);
    }
    EXPECT_EQ(load_scene(dir / s.folder / "scene.json").style, "upright");
  }
}

}  // namespace
}  // namespace shelfpick
