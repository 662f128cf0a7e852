// Hostile input (issue 21): files and values built to crash, hang or escape. Each gets a clear
// error naming the input, a non-zero exit, and nothing is read or written outside its folder.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <map>
#include <random>

#include "camera/camera.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/file_lock.hpp"
#include "common/json_util.hpp"
#include "dataset/config.hpp"
#include "dataset/shard.hpp"
#include "model/model_file.hpp"
#include "perception/input.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {
namespace fs = std::filesystem;

using test::cli;
using test::expect_error;

const std::string kVarious = std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json";

/// A 2-scene dataset of 64 x 64 images, generated once per process; each test copies it.
fs::path source_dataset() {
  static const fs::path dir = [] {
    const auto d = test::fresh_dir("hostile_source_" + std::to_string(::getpid()));
    const auto r = test::generate_small_dataset(d, test::work_dir("hostile_cfg"));
    EXPECT_EQ(r.code, 0) << r.out;
    return d;
  }();
  return dir;
}

fs::path copy_dataset(const std::string& name) {
  const auto d = test::fresh_dir(name + "_" + std::to_string(::getpid()));
  fs::copy(source_dataset(), d, fs::copy_options::recursive);
  return d;
}

/// Rewrites field `key` of line `line` (0-based) of a JSON Lines file.
void edit_line(const fs::path& file, std::size_t line, const std::string& key, const Json& value) {
  std::istringstream in(read_file(file));
  std::string text, out;
  for (std::size_t n = 0; std::getline(in, text); ++n) {
    if (n == line) {
      Json j = Json::parse(text);
      j[key] = value;
      text = j.dump();
    }
    out += text + "\n";
  }
  write_file_atomic(file, out);
}

/// Every reader of a dataset refuses it with a message that mentions `mentions`.
void expect_every_reader_refuses(const fs::path& d, const std::string& mentions) {
  const auto run = test::fresh_dir("hostile_run_" + std::to_string(::getpid()));
  const std::string models = std::string(SHELFPICK_SOURCE_DIR) + "/models/default";
  expect_error(cli("export --data " + d.string() + " --out " + (run / "export").string()),
               mentions);
  expect_error(cli("evaluate --model " + models + " --data " + d.string() + " --threads 1"),
               mentions);
  expect_error(cli("train --data " + d.string() + " --run " + run.string() +
                   " --input-size 32 --epochs 1 --threads 1 --quiet"),
               mentions);
  expect_error(cli("merge --out " + (run / "merged").string() + " " + d.string()), mentions);
  EXPECT_FALSE(fs::exists(run / "merged" / "manifest.jsonl"));
  EXPECT_FALSE(fs::exists(run / "checkpoint.pt"));
}

TEST(HostileDataset, PathsOutsideTheFolderAreRefusedByEveryReader) {
  {
    const auto d = copy_dataset("hostile_dotdot");
    edit_line(d / "manifest.jsonl", 0, "depth", "../../../../etc/passwd");
    expect_every_reader_refuses(d, "manifest.jsonl:1: 'depth' must not leave the dataset folder");
  }
  {
    const auto d = copy_dataset("hostile_absolute");
    edit_line(d / "manifest.jsonl", 1, "instance", "/etc/passwd");
    expect_every_reader_refuses(d, "manifest.jsonl:2: 'instance' must be a path relative");
  }
  {  // merge used to write outside --out with such a scene folder
    const auto d = copy_dataset("hostile_scene_folder");
    edit_line(d / "scenes.jsonl", 0, "folder", "../escape");
    expect_every_reader_refuses(d, "scenes.jsonl:1: 'folder' must not leave");
    EXPECT_FALSE(fs::exists(d.parent_path() / "escape"));
  }
  {  // a link inside the folder that points out of it
    const auto d = copy_dataset("hostile_link");
    fs::remove(d / "scenes/000000/depth.png");
    fs::create_symlink("/etc/passwd", d / "scenes/000000/depth.png");
    expect_every_reader_refuses(d, "resolves outside the dataset folder");
  }
}

TEST(HostileDataset, MissingFilesAndIdsOutOfRangeAreRefusedByEveryReader) {
  {
    const auto d = copy_dataset("hostile_missing_depth");
    fs::remove(d / "scenes/000001/depth.png");
    expect_every_reader_refuses(d, "scenes/000001/depth.png");
  }
  // The scenes hold 3 objects (ids 0..2); -1 is the background, 254 the shelf's neighbour id,
  // 2^32 + 1 wraps to 1 in a 32-bit int.
  for (const Json& bad : {Json(-1), Json(254), Json(3)}) {
    const auto d = copy_dataset("hostile_extract");
    edit_line(d / "manifest.jsonl", 0, "extract", bad);
    expect_every_reader_refuses(d, "'extract' is object " + bad.dump());
  }
  {
    const auto d = copy_dataset("hostile_wrap");
    edit_line(d / "manifest.jsonl", 0, "extract", Json(std::int64_t(4294967297)));
    expect_every_reader_refuses(d, "'extract' must be an integer in");
  }
  {
    const auto d = copy_dataset("hostile_support");
    edit_line(d / "manifest.jsonl", 0, "support", Json(7));
    expect_every_reader_refuses(d, "'support' is object 7");
  }
  {
    const auto d = copy_dataset("hostile_scene_ref");
    edit_line(d / "manifest.jsonl", 0, "scene", Json(5));
    expect_every_reader_refuses(d, "scene 5 is not in scenes.jsonl");
  }
}

TEST(HostileGenerate, ASecondWriterIntoOneFolderIsRefused) {
  const auto d = copy_dataset("hostile_lock");
  const std::string before = test::tree_digest(d);
  {
    const FolderLock held(d, "this test");
    // The dataset is complete, so an unlocked run would return at once: the lock is what
    // refuses it, before anything is read or written.
    expect_error(cli("generate --objects " + kVarious +
                     " --scenes 4 --num-objects 3 --seed 5 "
                     "--quiet --out " +
                     d.string()),
                 "in use by a generate run in another process");
    EXPECT_THROW(FolderLock(d, "x"), Error);  // a second lock in this process too
  }
  EXPECT_EQ(before, test::tree_digest(d));
  {
    const FolderLock again(d, "this test");  // released when its holder ends
  }
  // Unlocked, the same command as the one that made it: nothing to do, at once, no change.
  const auto r = test::generate_small_dataset(d, test::work_dir("hostile_lock_cfg"));
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("nothing to do: the dataset is complete (2 of 2 scenes)"), std::string::npos)
      << r.out;
  EXPECT_EQ(before, test::tree_digest(d));
}

TEST(HostileValues, AbsurdNumbersNameTheFieldAndItsRange) {
  const auto dir = test::work_dir("hostile_values");
  struct Case {
    const char* json;
    const char* mentions;
  };
  // Each used to be accepted (exit 0) or to hang: a 1e12 m/s pull made MuJoCo reset its time to
  // 0, and a 1e308 m shelf or settle time never finished.
  const Case cases[] = {
      {R"({"extraction":{"pull_speed_m_s":1e12}})",
       "extraction: 'pull_speed_m_s' must be in [0.01, 2]"},
      {R"({"extraction":{"rest_hold_time_s":-1}})", "rest_hold_time_s' must be in [0, 60]"},
      {R"({"settle":{"hold_time_s":-0.5}})", "settle: 'hold_time_s'"},
      {R"({"settle":{"max_time_s":1e308}})", "max_time_s' must be in"},
      {R"({"shelf":{"height_m":1e308}})", "shelf: 'height_m' must be in [0.05, 5]"},
      {R"({"pile":{"yaw_range_deg":1e308}})", "yaw_range_deg"},
      {R"({"physics":{"iterations":4294967297}})", "'iterations' must be an integer in"},
      {R"({"pile":{"num_objects":-4294967295}})", "'num_objects' must be an integer in"},
      {R"({"camera":{"width":4294967360}})", "'width' must be an integer in [32, 4096]"},
      {R"({"camera":{"max_range_m":1e308}})", "max_range_m' must be in"},
      {R"({"labels":{"samples_per_scene":99999999999}})", "samples_per_scene"},
  };
  int n = 0;
  for (const Case& c : cases) {
    const fs::path f = dir / ("c" + std::to_string(n++) + ".json");
    write_file_atomic(f, c.json);
    expect_error(cli("generate --quiet --objects " + kVarious + " --scenes 1 --config " +
                     f.string() + " --out " + (dir / "out").string()),
                 c.mentions);
    EXPECT_FALSE(fs::exists(dir / "out" / "manifest.jsonl")) << c.json;
  }
  // The same ranges hold for values set by flags (checked after the files are read).
  GeneratorConfig g;
  g.objects = load_object_set(kVarious);
  g.extraction.pull_speed = 1e12;
  EXPECT_THROW(validate(g), Error);
  // Camera files (plan, render, generate).
  EXPECT_THROW(camera_from_json(Json::parse(R"({"height": 4294967552})"), "cam"), Error);
  EXPECT_THROW(camera_from_json(Json::parse(R"({"fx": 1e308})"), "cam"), Error);
  EXPECT_THROW(camera_from_json(Json::parse(R"({"position_m": [0, -1e308, 0.2]})"), "cam"), Error);
}

// The documented ranges (docs/physics.md, "Ranges") are the ones the code enforces.
TEST(HostileValues, TheDocsListEveryRangeTheCodeChecks) {
  std::istringstream doc(read_file(fs::path(SHELFPICK_SOURCE_DIR) / "docs/physics.md"));
  std::map<std::string, std::pair<double, double>> listed;
  std::string line;
  while (std::getline(doc, line)) {
    char key[128];
    double lo, hi;
    if (std::sscanf(line.c_str(), "| `%127[a-z_0-9.]` | %lf | %lf |", key, &lo, &hi) == 3)
      listed[key] = {lo, hi};
  }
  const auto ranges = settings_ranges();
  EXPECT_EQ(listed.size(), ranges.size());
  for (const auto& r : ranges) {
    ASSERT_TRUE(listed.count(r.key)) << r.key << " is not in docs/physics.md";
    EXPECT_DOUBLE_EQ(listed[r.key].first, r.lo) << r.key;
    EXPECT_DOUBLE_EQ(listed[r.key].second, r.hi) << r.key;
  }
  // And each default lies inside its range (the checker accepts a default config).
  GeneratorConfig g;
  g.objects = load_object_set(kVarious);
  EXPECT_NO_THROW(validate(g));
}

TEST(HostileValues, JsonReaderRangesAndIntegersWithoutWrap) {
  const Json j = Json::parse(R"({"a": 4294967297, "b": 18446744073709551615, "c": 1e308,
                               "d": 0.5, "e": -3})");
  const JsonReader r(j, "f.json");
  EXPECT_THROW(r.int_in("a", 0, 1000), Error);
  EXPECT_THROW(r.integer("b"), Error);  // does not fit a signed 64-bit integer
  EXPECT_THROW(r.number_in("c", 0, 10), Error);
  EXPECT_DOUBLE_EQ(r.number_in("d", 0, 1), 0.5);
  EXPECT_EQ(r.int_in("e", -5, 5), -3);
  EXPECT_EQ(r.int_in("missing", 7, 0, 10), 7);
  try {
    r.number_in("c", 0, 10, "m");
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "f.json: 'c' must be in [0, 10] m, got 1e+308");
  }
}

/// Writes `text` as a file and expects load_depth to refuse it (not crash), naming the file.
void expect_cloud_refused(const fs::path& dir, const std::string& name, const std::string& text,
                          const std::string& mentions) {
  const fs::path f = dir / name;
  write_file_atomic(f, text);
  try {
    perception::load_depth(f, std::nullopt, CameraConfig{}.intrinsics);
    ADD_FAILURE() << name << " was read";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(f.string()), std::string::npos) << m;
    EXPECT_NE(m.find(mentions), std::string::npos) << name << ": " << m;
  }
}

TEST(HostileClouds, HeadersAreCheckedAgainstTheFileBeforePclReadsIt) {
  const auto dir = test::work_dir("hostile_clouds");
  std::mt19937 rng(21);
  std::string garbage(4096, '\0');
  for (char& c : garbage) c = static_cast<char>(rng());
  // Each of these crashed (SIGSEGV in PCDReader::read) or allocated gigabytes (ASan).
  expect_cloud_refused(dir, "garbage.pcd", garbage, "");
  expect_cloud_refused(dir, "empty.pcd", "", "empty file");
  const std::string head = "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH ";
  expect_cloud_refused(dir, "huge.pcd",
                       head +
                           "4000000000\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4000000000\n"
                           "DATA binary\n",
                       "more than the");
  expect_cloud_refused(dir, "negative.pcd",
                       head + "-5\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS -5\nDATA ascii\n",
                       "must be a non-negative integer");
  expect_cloud_refused(dir, "zero.pcd",
                       head + "0\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n",
                       "no points");
  expect_cloud_refused(dir, "short.pcd",
                       head +
                           "1000\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1000\nDATA binary\n" +
                           std::string(100, '\0'),
                       "truncated");
  expect_cloud_refused(dir, "huge.ply",
                       "ply\nformat binary_little_endian 1.0\nelement vertex 3000000000\n"
                       "property float x\nproperty float y\nproperty float z\nend_header\n",
                       "more than the");
  expect_cloud_refused(dir, "zero.ply",
                       "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                       "property float y\nproperty float z\nend_header\n",
                       "no points");
  expect_cloud_refused(dir, "short.ply",
                       "ply\nformat binary_little_endian 1.0\nelement vertex 100\n"
                       "property float x\nproperty float y\nproperty float z\nend_header\n" +
                           std::string(12, '\0'),
                       "truncated");
  // Found by the fuzzer (tests/test_fuzz.cpp): one mangled keyword, and PCL's reader crashed.
  expect_cloud_refused(dir, "keyword.pcd",
                       "VEM]SION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                       "WIDTH 1\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\n"
                       "0 0 0.5\n",
                       "has no PCD keyword");
  // The CLI: an error line and exit 1, not exit 139.
  expect_error(cli("plan --depth " + (dir / "garbage.pcd").string()), "garbage.pcd");
  expect_error(cli("plan --depth " + (dir / "empty.pcd").string()), "empty file");
}

TEST(HostileModel, AFlippedBitInAWeightIsACorruptFile) {
  const auto dir = test::work_dir("hostile_model");
  model::ModelConfig c = model::preset_config("lite");
  c.preset = "custom";
  c.input_height = c.input_width = 32;
  model::CollapseNet net(c);
  {
    torch::NoGradGuard no_grad;
    for (auto& p : net->parameters()) p.uniform_(-1, 1);  // no run of equal bytes to confuse
  }
  model::save_model(net, dir / "m.model");
  std::string bytes = read_file(dir / "m.model");
  // Find the bytes of one weight tensor in the archive (stored uncompressed) and flip a bit.
  const torch::Tensor w = net->parameters().back().contiguous();
  const std::string needle(static_cast<const char*>(w.data_ptr()), 16);
  const std::size_t at = bytes.find(needle);
  ASSERT_NE(at, std::string::npos);
  bytes[at + 5] ^= 0x10;
  write_file_atomic(dir / "flipped.model", bytes);
  EXPECT_NO_THROW(model::load_model(dir / "m.model"));
  try {
    model::load_model(dir / "flipped.model");
    ADD_FAILURE() << "a model with a flipped bit loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("flipped.model: checksum mismatch"), std::string::npos)
        << e.what();
  }
}

TEST(ShardChoice, AutoReadsASlurmArrayAndChecksIt) {
  std::map<std::string, std::string> env;
  auto lookup = [&](const char* name) -> const char* {
    const auto it = env.find(name);
    return it == env.end() ? nullptr : it->second.c_str();
  };
  const ShardChoice plain = choose_shard("3", 8, lookup);
  EXPECT_EQ(plain.shard, 3);
  EXPECT_EQ(plain.num_shards, 8);
  EXPECT_THROW(choose_shard("auto", std::nullopt, lookup), Error);  // not in an array job
  env = {{"SLURM_ARRAY_TASK_ID", "12"},
         {"SLURM_ARRAY_TASK_COUNT", "4"},
         {"SLURM_ARRAY_TASK_MIN", "10"}};  // sbatch --array=10-13
  const ShardChoice a = choose_shard("auto", std::nullopt, lookup);
  EXPECT_EQ(a.shard, 2);
  EXPECT_EQ(a.num_shards, 4);
  EXPECT_THROW(choose_shard("auto", 5, lookup), Error);  // --num-shards disagrees
  EXPECT_EQ(choose_shard("auto", 4, lookup).shard, 2);
  env["SLURM_ARRAY_TASK_ID"] = "20";  // a stepped array (--array=10-40:10): not contiguous
  EXPECT_THROW(choose_shard("auto", std::nullopt, lookup), Error);
  env["SLURM_ARRAY_TASK_ID"] = "4294967309";
  EXPECT_THROW(choose_shard("auto", std::nullopt, lookup), Error);
  EXPECT_THROW(choose_shard("-1", std::nullopt, lookup), Error);
  EXPECT_THROW(choose_shard("two", std::nullopt, lookup), Error);
}

}  // namespace
}  // namespace shelfpick
