// Every bad input gets a clear one-line message naming it, a non-zero exit, no damage.
#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/core.hpp>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {
namespace fs = std::filesystem;

const std::string kVarious = std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json";

using test::cli;
using test::expect_error;

fs::path write(const fs::path& dir, const std::string& name, const std::string& text) {
  fs::create_directories(dir);
  write_file_atomic(dir / name, text);
  return dir / name;
}

TEST(BadInput, MissingObjectSet) {
  const auto out = test::fresh_dir("bad_missing");
  expect_error(cli("generate --objects /nope/set.json --out " + out.string()), "/nope/set.json");
  EXPECT_FALSE(fs::exists(out));
}

TEST(BadInput, MalformedObjectSet) {
  const auto dir = test::fresh_dir("bad_malformed");
  const auto f = write(dir, "set.json", "{\"name\": \"x\", \"boxes\": [");
  expect_error(cli("generate --objects " + f.string() + " --out " + (dir / "o").string()),
               "malformed JSON");
}

TEST(BadInput, BoxLargerThanShelf) {
  const auto dir = test::fresh_dir("bad_large");
  const auto f =
      write(dir, "set.json", R"({"name":"big","boxes":[{"name":"wide","size":[400,100,20]}]})");
  expect_error(cli("generate --objects " + f.string() + " --out " + (dir / "o").string()),
               "larger than the shelf");
  EXPECT_FALSE(fs::exists(dir / "o"));
}

TEST(BadInput, ZeroOrNegativeSize) {
  const auto dir = test::fresh_dir("bad_zero");
  const auto f = write(dir, "set.json", R"({"name":"z","boxes":[{"size":[100,-5,20]}]})");
  expect_error(cli("generate --objects " + f.string() + " --out " + (dir / "o").string()),
               "sizes must be in [1, 5000] mm");
  const auto g = write(dir, "set2.json", R"({"name":"z","boxes":[{"size":[100,0,20]}]})");
  expect_error(cli("scene --objects " + g.string() + " --out " + (dir / "s.json").string()),
               "sizes must be in [1, 5000] mm");
}

TEST(BadInput, CountsBelowTheirMinimumAreUsageErrors) {
  const auto dir = test::fresh_dir("bad_counts");
  for (const std::string& args :
       {"scene --objects " + kVarious + " --out x.json --num-objects 0",
        "generate --objects " + kVarious + " --out " + dir.string() + " --scenes 0",
        "generate --objects " + kVarious + " --out " + dir.string() + " --workers -1",
        "demo --seed -5 --out " + dir.string()}) {
    const test::CliResult r = cli(args);
    EXPECT_EQ(r.code, 2) << args;
    EXPECT_NE(r.out.find("must be an integer >="), std::string::npos) << r.out;
  }
  EXPECT_FALSE(fs::exists(dir));
}

TEST(BadInput, MoreObjectsThanFit) {
  const auto dir = test::fresh_dir("bad_many");
  expect_error(
      cli("generate --objects " + kVarious + " --num-objects 30 --out " + (dir / "o").string()),
      "do not fit");
}

TEST(BadInput, UnwritableOutputFolder) {
  const auto dir = test::fresh_dir("bad_unwritable");
  const auto file = write(dir, "a_file", "x");
  expect_error(
      cli("generate --objects " + kVarious + " --scenes 1 --out " + (file / "sub").string()),
      (file / "sub").string());
}

TEST(BadInput, ExistingFolderWithDifferentConfigIsLeftAlone) {
  const auto dir = test::fresh_dir("bad_config");
  const std::string out = (dir / "data").string();
  const std::string small =
      write(dir, "small.json", R"({"camera":{"width":64,"height":64},"pile":{"num_objects":2}})")
          .string();
  ASSERT_EQ(cli("generate --quiet --objects " + kVarious + " --scenes 1 --seed 1 --config " +
                small + " --out " + out)
                .code,
            0);
  const std::string before = test::tree_digest(out);
  expect_error(cli("generate --quiet --objects " + kVarious + " --scenes 1 --seed 2 --config " +
                   small + " --out " + out),
               "different config");
  EXPECT_EQ(before, test::tree_digest(out));
  // A non-empty folder that is not a dataset is refused too.
  write(dir / "other", "notes.txt", "mine");
  expect_error(cli("generate --objects " + kVarious + " --out " + (dir / "other").string()),
               "not empty");
  EXPECT_EQ(read_file(dir / "other" / "notes.txt"), "mine");
}

TEST(BadInput, InvalidConfigValue) {
  const auto dir = test::fresh_dir("bad_value");
  const auto f = write(dir, "c.json", R"({"physics":{"timestep_s":-0.001}})");
  expect_error(cli("generate --objects " + kVarious + " --config " + f.string() + " --out " +
                   (dir / "o").string()),
               "timestep");
  const auto g = write(dir, "d.json", R"({"physics":{"timestpe_s":0.001}})");
  expect_error(cli("generate --objects " + kVarious + " --config " + g.string() + " --out " +
                   (dir / "o").string()),
               "timestpe_s");
}

// Each test makes its own scene folder, so tests can run in parallel processes (ctest -j).
class SimulateBadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::fresh_dir(std::string("bad_sim_") +
                           ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    ASSERT_EQ(cli("scene --objects " + kVarious + " --seed 3 --num-objects 3 --out " +
                  (dir_ / "scene.json").string())
                  .code,
              0);
  }
  fs::path dir_;
};

TEST_F(SimulateBadInput, IdsOutOfRange) {
  const std::string scene = (dir_ / "scene.json").string();
  expect_error(cli("simulate --scene " + scene + " --extract 3"), "--extract");
  expect_error(cli("simulate --scene " + scene + " --extract -1"), "--extract");
  expect_error(cli("simulate --scene " + scene + " --extract 0 --support 7"), "--support");
  expect_error(cli("simulate --scene " + scene + " --extract 1 --support 1"), "--support");
  const test::CliResult ok = cli("simulate --scene " + scene + " --extract 0 --support 1");
  EXPECT_EQ(ok.code, 0) << ok.out;
  EXPECT_NE(ok.out.find("verdict:"), std::string::npos);
}

TEST_F(SimulateBadInput, MissingOrMalformedScene) {
  expect_error(cli("simulate --scene /nope/scene.json --extract 0"), "/nope/scene.json");
  const auto bad =
      write(dir_, "bad.json",
            R"({"format":"shelfpick-scene","version":1,"objects":[{"size_m":[0.1,0.1]}]})");
  expect_error(cli("simulate --scene " + bad.string() + " --extract 0"), "size_m");
  const auto other = write(dir_, "other.json", R"({"hello":1})");
  expect_error(cli("simulate --scene " + other.string() + " --extract 0"), "not a shelfpick scene");
}

// Two 100 mm cubes: the first with its centre at height z1 (m), the second at x2, z2.
std::string two_cubes(double x2, double z2, double z1 = 0.05) {
  auto cube = [](int id, double x, double z) {
    return R"({"id":)" + std::to_string(id) + R"(,"size_m":[0.1,0.1,0.1],"position_m":[)" +
           std::to_string(x) + ",0.15," + std::to_string(z) + R"(],"quaternion_wxyz":[1,0,0,0]})";
  };
  return R"({"format":"shelfpick-scene","version":1,"objects":[)" + cube(0, 0, z1) + "," +
         cube(1, x2, z2) + "]}";
}

TEST_F(SimulateBadInput, ImpossibleScene) {
  // Stacked cubes: a possible scene (the top one falls when the bottom one is pulled out).
  const auto stacked = write(dir_, "stacked.json", two_cubes(0, 0.15));
  const test::CliResult ok = cli("simulate --scene " + stacked.string() + " --extract 0");
  EXPECT_EQ(ok.code, 0) << ok.out;
  EXPECT_NE(ok.out.find("verdict: collapse of 1"), std::string::npos) << ok.out;
  // The same cubes 50 mm into each other, one sunk 20 mm into the floor, one outside the shelf.
  const auto overlap = write(dir_, "overlap.json", two_cubes(0.05, 0.05));
  expect_error(cli("simulate --scene " + overlap.string() + " --extract 0"),
               "object 0 overlaps object 1");
  const auto sunk = write(dir_, "sunk.json", two_cubes(0, 0.13, 0.03));
  expect_error(cli("simulate --scene " + sunk.string() + " --extract 1"),
               "object 0 overlaps the shelf");
  const auto outside = write(dir_, "outside.json", two_cubes(0.5, 0.05));
  expect_error(cli("simulate --scene " + outside.string() + " --extract 0"),
               "lies outside the shelf interior");
}

// Every section of --config is applied by every command that simulates; one it cannot apply
// is an error. simulate takes material, physics and extraction (the scene fixes the rest).
TEST_F(SimulateBadInput, ConfigSectionsApplyOrAreRefused) {
  const auto stacked = write(dir_, "stacked.json", two_cubes(0, 0.15));
  const auto pile = write(dir_, "pile.json", R"({"pile":{"num_objects":4}})");
  expect_error(
      cli("simulate --scene " + stacked.string() + " --extract 1 --config " + pile.string()),
      "section 'pile' does not apply to simulate");
  const auto extraction = write(dir_, "extraction.json", R"({"extraction":{}})");
  expect_error(cli("scene --objects " + kVarious + " --out " + (dir_ / "s.json").string() +
                   " --config " + extraction.string()),
               "section 'extraction' does not apply to scene");
  // Material is applied: pulling the lower cube, the upper one rides out with it at the
  // default friction (mu = 0.9 holds it on the lower cube's top); at mu = 0.01 friction can
  // accelerate it at 0.1 m/s^2 against the lower cube's 4 m/s^2, so the lower cube slides out
  // from under it and it drops 100 mm to the floor, inside the shelf.
  const auto slippery = write(dir_, "slippery.json", R"({"material":{"static_friction":0.01}})");
  const test::CliResult a = cli("simulate --json --scene " + stacked.string() + " --extract 0");
  const test::CliResult b = cli("simulate --json --scene " + stacked.string() +
                                " --extract 0 --config " + slippery.string());
  ASSERT_EQ(a.code, 0) << a.out;
  ASSERT_EQ(b.code, 0) << b.out;
  const Json ja = Json::parse(a.out), jb = Json::parse(b.out);
  EXPECT_TRUE(ja["motions"][0]["left_shelf"].get<bool>()) << a.out;
  EXPECT_FALSE(jb["motions"][0]["left_shelf"].get<bool>()) << b.out;
  EXPECT_GT(jb["motions"][0]["translation_mm"].get<double>(), 95) << b.out;
  // An invalid value is refused by simulate too (it was only checked by generate).
  const auto bad = write(dir_, "bad.json", R"({"extraction":{"cup_sag_m":-1}})");
  expect_error(
      cli("simulate --scene " + stacked.string() + " --extract 0 --config " + bad.string()),
      "cup_sag_m");
}

// A command writing several files writes all or none: an unwritable last output leaves no
// first output (and no temporary file) behind.
TEST_F(SimulateBadInput, RenderWritesAllOutputsOrNone) {
  const std::string scene = (dir_ / "scene.json").string();
  const fs::path depth = dir_ / "depth.png";
  const std::string unwritable = scene + "/instance.png";  // under a file: even root fails
  expect_error(
      cli("render --scene " + scene + " --depth " + depth.string() + " --instance " + unwritable),
      unwritable);
  EXPECT_FALSE(fs::exists(depth));
  EXPECT_FALSE(fs::exists(depth.string() + ".tmp"));
  const test::CliResult ok = cli("render --scene " + scene + " --depth " + depth.string() +
                                 " --instance " + (dir_ / "instance.png").string());
  EXPECT_EQ(ok.code, 0) << ok.out;
  EXPECT_TRUE(fs::exists(depth) && fs::exists(dir_ / "instance.png"));
}

TEST(FileBatch, UncommittedFilesNeverAppear) {
  const fs::path dir = test::fresh_dir("file_batch");
  fs::create_directories(dir);
  const fs::path blocker = test::fresh_dir("file_batch_blocker");  // a regular file
  write_file_atomic(blocker, "x");
  {
    FileBatch files;
    files.add(dir / "a.txt", "a");
    EXPECT_THROW(files.add(blocker / "b.txt", "b"), Error);  // under a file: even root fails
  }                                                          // destroyed without commit
  EXPECT_TRUE(fs::is_empty(dir));
  FileBatch files;
  files.add(dir / "a.txt", "a");
  files.add(dir / "b.txt", "b");
  EXPECT_FALSE(fs::exists(dir / "a.txt"));
  files.commit();
  EXPECT_EQ(read_file(dir / "a.txt"), "a");
  EXPECT_EQ(read_file(dir / "b.txt"), "b");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 2);
}

// Outputs go into missing folders as into existing ones (`plan --out`, `render --depth`, as
// `trial --json` and `demo --out`); a folder that cannot be made is an error naming it.
TEST(OutputFiles, MissingFoldersAreCreated) {
  const fs::path dir = test::fresh_dir("output_folders");
  write_file_atomic(dir / "a" / "b" / "c.txt", "c");
  EXPECT_EQ(read_file(dir / "a" / "b" / "c.txt"), "c");
  write_png_atomic(dir / "png" / "d.png", cv::Mat(4, 5, CV_16UC1, cv::Scalar(700)));
  EXPECT_EQ(read_png(dir / "png" / "d.png").cols, 5);
  const fs::path file = dir / "a" / "b" / "c.txt";
  try {
    write_file_atomic(file / "sub" / "e.txt", "e");
    ADD_FAILURE() << "no error for a folder under a regular file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find((file / "sub").string()), std::string::npos) << e.what();
  }
}

TEST(BadInput, ExportOfMissingDataset) {
  expect_error(cli("export --data /nope/data --out /tmp/x"), "/nope/data");
}

}  // namespace
}  // namespace shelfpick
