// Bad input to `train` and `evaluate`: a clear message naming it, a non-zero exit, no damage.
#include <gtest/gtest.h>

#include <unistd.h>

#include <opencv2/core.hpp>

#include "common/atomic_file.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {
namespace fs = std::filesystem;

using test::cli;
using test::expect_error;

/// A 2-scene dataset of 64 x 64 images, generated once; each test copies it.
fs::path source_dataset() {
  static const fs::path dir = [] {
    // Per process: ctest runs tests in parallel, each in its own process.
    const std::string pid = std::to_string(::getpid());
    const auto d = test::fresh_dir("badml_source_" + pid);
    const auto r = test::generate_small_dataset(d, test::fresh_dir("badml_cfg_" + pid));
    EXPECT_EQ(r.code, 0) << r.out;
    return d;
  }();
  return dir;
}

fs::path copy_dataset(const std::string& name) {
  const auto d = test::fresh_dir(name);
  fs::copy(source_dataset(), d, fs::copy_options::recursive);
  return d;
}

const std::string kFast = " --preset lite --input-size 32 --epochs 1 --batch 2 --threads 1 --quiet";

TEST(BadInputModel, MissingOrEmptyDatasetFolder) {
  const auto run = test::fresh_dir("badml_run1");
  expect_error(cli("train --data /nonexistent/ds --run " + run.string() + kFast),
               "/nonexistent/ds");
  const auto empty = test::fresh_dir("badml_empty");
  fs::create_directories(empty);
  expect_error(cli("train --data " + empty.string() + " --run " + run.string() + kFast),
               "dataset.json");
}

TEST(BadInputModel, MissingCorruptOrWrongImages) {
  const auto run = test::fresh_dir("badml_run2");
  {
    const auto d = copy_dataset("badml_missing_png");
    fs::remove(d / "scenes/000001/depth.png");
    expect_error(cli("train --data " + d.string() + " --run " + run.string() + kFast),
                 "scenes/000001/depth.png");
  }
  {
    const auto d = copy_dataset("badml_corrupt_png");
    write_file_atomic(d / "scenes/000000/instance.png", "not a png");
    expect_error(cli("train --data " + d.string() + " --run " + run.string() + kFast),
                 "scenes/000000/instance.png");
  }
  {
    const auto d = copy_dataset("badml_8bit_depth");
    write_png_atomic(d / "scenes/000000/depth.png", cv::Mat(64, 64, CV_8UC1, cv::Scalar(9)));
    expect_error(cli("train --data " + d.string() + " --run " + run.string() + kFast), "16-bit");
  }
  {
    const auto d = copy_dataset("badml_size");
    write_png_atomic(d / "scenes/000000/instance.png", cv::Mat(32, 48, CV_8UC1, cv::Scalar(0)));
    expect_error(cli("evaluate --model x --data " + d.string()), "x");
    expect_error(cli("train --data " + d.string() + " --run " + run.string() + kFast), "size");
  }
  EXPECT_FALSE(fs::exists(run / "checkpoint.pt"));
}

TEST(BadInputModel, ImpossibleHyperParameters) {
  const auto d = source_dataset();
  const auto run = test::fresh_dir("badml_run3");
  const std::string base = "train --data " + d.string() + " --run " + run.string() + " --quiet";
  expect_error(cli(base + " --lr -0.001"), "--lr");
  expect_error(cli(base + " --batch 0"), "--batch");
  expect_error(cli(base + " --input-size 100"), "multiple of 32");
  expect_error(cli(base + " --input-size -64"), "multiple of 32");  // once ignored
  expect_error(cli(base + " --width -1"), "width");                 // once ignored
  expect_error(cli(base + " --epochs 0"), "--epochs");
  expect_error(cli(base + " --noise dropout=2"), "--noise");
  expect_error(cli(base + " --device tpu"), "--device");
  EXPECT_FALSE(fs::exists(run / "checkpoint.pt"));
}

TEST(BadInputModel, NonWritableRunFolder) {
  const auto dir = test::fresh_dir("badml_file");
  fs::create_directories(dir);
  write_file_atomic(dir / "a_file", "x");
  expect_error(cli("train --data " + source_dataset().string() + " --run " +
                   (dir / "a_file" / "run").string() + kFast),
               (dir / "a_file" / "run").string());
}

TEST(BadInputModel, WrongModelFilesAndCorruptCheckpoint) {
  const auto d = source_dataset();
  const auto run = test::fresh_dir("badml_run4");
  ASSERT_EQ(cli("train --data " + d.string() + " --run " + run.string() + kFast).code, 0);
  // Not a model.
  expect_error(cli("evaluate --model " + (run / "metrics.csv").string() + " --data " + d.string()),
               "metrics.csv");
  expect_error(cli("evaluate --model " + (run / "nope.model").string() + " --data " + d.string()),
               "nope.model");
  // Resuming with another architecture.
  const std::string before = read_file(run / "checkpoint.pt");
  expect_error(cli("train --data " + d.string() + " --run " + run.string() +
                   " --preset lite --input-size 64 --epochs 2 --batch 2 --threads 1 --quiet "
                   "--resume"),
               "different settings");
  EXPECT_EQ(read_file(run / "checkpoint.pt"), before);
  // A second run into the same folder without --resume.
  expect_error(cli("train --data " + d.string() + " --run " + run.string() + kFast), "--resume");
  // A corrupt checkpoint is reported, and left as it is.
  write_file_atomic(run / "checkpoint.pt", "garbage");
  expect_error(cli("train --data " + d.string() + " --run " + run.string() + kFast + " --resume"),
               "corrupt");
  EXPECT_EQ(read_file(run / "checkpoint.pt"), "garbage");
  // The model still evaluates.
  const auto ok =
      cli("evaluate --model " + (run / "best.model").string() + " --data " + d.string());
  EXPECT_EQ(ok.code, 0) << ok.out;
  EXPECT_NE(ok.out.find("IoU"), std::string::npos) << ok.out;
}

}  // namespace
}  // namespace shelfpick
