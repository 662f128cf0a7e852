#include "test_util.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "common/atomic_file.hpp"
#include "common/file_lock.hpp"

namespace shelfpick::test {
namespace fs = std::filesystem;

fs::path fresh_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("shelfpick_test_" + name);
  fs::remove_all(p);
  return p;
}

fs::path work_dir(const std::string& name) {
  const fs::path d = fresh_dir(name + "_" + std::to_string(getpid()));
  fs::create_directories(d);
  return d;
}

double iou(const cv::Mat& a, const cv::Mat& b) {
  const int inter = cv::countNonZero(a & b), uni = cv::countNonZero(a | b);
  return uni ? double(inter) / uni : 0.0;
}

cv::Mat mask_from_runs(const std::vector<int>& runs, int width, int height) {
  cv::Mat m = cv::Mat::zeros(height, width, CV_8UC1);
  long at = 0;
  for (std::size_t k = 0; k < runs.size(); ++k) {
    if (runs[k] < 0 || at + runs[k] > m.total()) return {};
    if (k % 2 == 1) std::fill_n(m.data + at, runs[k], std::uint8_t{255});
    at += runs[k];
  }
  return at == static_cast<long>(m.total()) ? m : cv::Mat();
}

std::string tree_digest(const fs::path& root) {
  std::vector<fs::path> files;
  // The lock file (common/file_lock.hpp) is empty and exists where a generate run wrote.
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file() && e.path().filename() != FolderLock::kFileName)
      files.push_back(fs::relative(e.path(), root));
  std::sort(files.begin(), files.end());
  std::string out;
  for (const auto& f : files) out += f.string() + "\n" + read_file(root / f) + "\n";
  return out;
}

int run_cli(const std::string& args, std::string* output) {
  const std::string cmd = std::string(SHELFPICK_BINARY) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return -1;
  char buf[4096];
  output->clear();
  std::size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) output->append(buf, n);
  const int status = pclose(p);
  // Under the sanitizer build (scripts/test_sanitizers.sh) a report in the CLI is a failure of
  // the test that ran it, whatever exit code that test expects.
  EXPECT_EQ(output->find("Sanitizer"), std::string::npos) << args << ":\n" << *output;
  EXPECT_EQ(output->find("runtime error:"), std::string::npos) << args << ":\n" << *output;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

CliResult cli(const std::string& args) {
  CliResult r;
  r.code = run_cli(args, &r.out);
  return r;
}

CliResult generate_small_dataset(const fs::path& out, const fs::path& work) {
  fs::create_directories(work);
  write_file_atomic(work / "small.json", R"({"camera": {"width": 64, "height": 64}})");
  return cli("generate --objects " + std::string(SHELFPICK_SOURCE_DIR) +
             "/configs/objects/various.json --scenes 2 --num-objects 3 --seed 5 --workers 2 "
             "--quiet --config " +
             (work / "small.json").string() + " --out " + out.string());
}

void expect_error(const CliResult& r, const std::string& mentions) {
  EXPECT_NE(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("error"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(mentions), std::string::npos)
      << "expected '" << mentions << "' in: " << r.out;
  EXPECT_EQ(r.out.find("terminate called"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("internal error"), std::string::npos) << r.out;
}

}  // namespace shelfpick::test
