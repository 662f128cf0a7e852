// Helpers shared by the dataset and CLI tests.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace shelfpick::test {

/// A fresh, empty temporary folder (removed first if it exists).
std::filesystem::path fresh_dir(const std::string& name);

/// fresh_dir(name + "_" + this process's id), created: a folder of this test process only
/// (ctest runs test processes in parallel).
std::filesystem::path work_dir(const std::string& name);

/// Every regular file under `root`, relative path -> contents.
std::string tree_digest(const std::filesystem::path& root);

/// Run the shelfpick CLI with `args`; returns the exit code and puts stdout+stderr in `output`.
int run_cli(const std::string& args, std::string* output);

struct CliResult {
  int code;
  std::string out;  ///< stdout and stderr
};
CliResult cli(const std::string& args);

/// `generate` of a small dataset into `out` with the CLI: 2 piles of 3 `various` boxes, seed 5,
/// 64 x 64 images (the config file is written into `work`). Returns the CLI's result.
CliResult generate_small_dataset(const std::filesystem::path& out,
                                 const std::filesystem::path& work);

/// Intersection over union of two 0/255 masks (0 when both are empty).
double iou(const cv::Mat& a, const cv::Mat& b);

/// The 0/255 mask that run lengths describe (row-major, alternating outside and inside,
/// starting outside: planner::mask_runs' form, decoded independently for the tests). Empty
/// when the runs do not cover exactly `width` x `height` pixels.
cv::Mat mask_from_runs(const std::vector<int>& runs, int width, int height);

/// A bad-input failure: non-zero exit, an "error" line that mentions `mentions`, no crash.
void expect_error(const CliResult& r, const std::string& mentions);

}  // namespace shelfpick::test
