// Interrupted runs (issue 21): a real process killed with SIGKILL or stopped with SIGINT in the
// middle of `generate` or `train`, then run again, ends in the same files as a run that was
// never interrupted.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <sstream>
#include <thread>
#include <vector>

#include "common/atomic_file.hpp"
#include "common/json_util.hpp"
#include "model/model_file.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {
namespace fs = std::filesystem;
using namespace std::chrono_literals;

const std::string kVarious = std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json";

/// Starts the shelfpick CLI with `args` (split at spaces) as a child process, output to
/// `log`. Returns its pid.
pid_t start(const std::string& args, const fs::path& log) {
  std::vector<std::string> words{SHELFPICK_BINARY};
  std::istringstream in(args);
  for (std::string w; in >> w;) words.push_back(w);
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) dup2(fd, 1), dup2(fd, 2);
    std::vector<char*> argv;
    for (auto& w : words) argv.push_back(w.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

/// Waits for the child; returns its exit code, or 128 + the signal that ended it.
int finish(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

/// Lines in a file (0 if missing).
int lines(const fs::path& f) {
  if (!fs::exists(f)) return 0;
  std::istringstream in(read_file(f));
  int n = 0;
  for (std::string l; std::getline(in, l);) n += !l.empty();
  return n;
}

/// Waits until `ready()` or the child ended or `limit` passed; true if ready while running.
template <class F>
bool wait_for(pid_t pid, F ready, std::chrono::seconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (ready()) return true;
    int status;
    if (waitpid(pid, &status, WNOHANG) == pid) return false;  // ended (reaped)
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

std::string generate_args(const fs::path& cfg, const fs::path& out) {
  return "generate --objects " + kVarious +
         " --scenes 10 --num-objects 3 --seed 8 --workers 2 "
         "--quiet --config " +
         cfg.string() + " --out " + out.string();
}

TEST(Interrupt, GenerateKilledOrStoppedThenRerunEqualsAnUninterruptedRun) {
  const auto dir = test::work_dir("interrupt_generate");
  write_file_atomic(dir / "c.json", R"({"camera": {"width": 64, "height": 64}})");
  const auto full = dir / "full";
  ASSERT_EQ(test::cli(generate_args(dir / "c.json", full)).code, 0);
  for (int sig : {SIGKILL, SIGINT}) {
    const auto part = dir / ("part" + std::to_string(sig));
    const pid_t pid = start(generate_args(dir / "c.json", part), dir / "log.txt");
    const bool mid_run = wait_for(
        pid, [&] { return lines(part / "scenes.jsonl") >= 2; }, std::chrono::seconds(120));
    if (mid_run) kill(pid, sig);
    const int code = mid_run ? finish(pid) : 0;
    if (mid_run && sig == SIGKILL) {
      EXPECT_EQ(code, 128 + SIGKILL);
    }
    // SIGINT: the scenes in progress are committed and the run exits 3 ("run it again").
    if (mid_run && sig == SIGINT) {
      EXPECT_EQ(code, 3) << read_file(dir / "log.txt");
    }
    const auto r = test::cli(generate_args(dir / "c.json", part));
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_EQ(test::tree_digest(full), test::tree_digest(part)) << "signal " << sig;
    std::printf("[ interrupt] generate, signal %d: %s\n", sig,
                mid_run ? "interrupted after >= 2 scenes" : "ended before the signal");
  }
}

/// The columns of metrics.csv that do not depend on the wall clock (all but "seconds").
std::string curve(const fs::path& csv) {
  std::istringstream in(read_file(csv));
  std::string out;
  for (std::string l; std::getline(in, l);) out += l.substr(0, l.rfind(',')) + "\n";
  return out;
}

TEST(Interrupt, TrainingKilledThenResumedEqualsAnUninterruptedRun) {
  const auto dir = test::work_dir("interrupt_train");
  write_file_atomic(dir / "c.json", R"({"camera": {"width": 64, "height": 64}})");
  ASSERT_EQ(test::cli("generate --objects " + kVarious +
                      " --scenes 3 --num-objects 3 --seed 9 --workers 2 --quiet --config " +
                      (dir / "c.json").string() + " --out " + (dir / "data").string())
                .code,
            0);
  const std::string train = "train --data " + (dir / "data").string() +
                            " --input-size 32 --epochs 4 --batch 2 --lr 1e-3 --threads 1 "
                            "--val-fraction 0.34 --precision fp32 --quiet --run ";
  ASSERT_EQ(test::cli(train + (dir / "full").string()).code, 0);
  const auto part = dir / "part";
  const pid_t pid = start(train + part.string(), dir / "log.txt");
  const bool mid_run = wait_for(
      pid, [&] { return lines(part / "metrics.csv") >= 2; }, std::chrono::seconds(120));
  if (mid_run) {
    kill(pid, SIGKILL);
    EXPECT_EQ(finish(pid), 128 + SIGKILL);
  }
  const auto r = test::cli(train + part.string() + " --resume");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(curve(dir / "full" / "metrics.csv"), curve(part / "metrics.csv"));
  model::CollapseNet a = model::load_model(dir / "full" / "last.model"),
                     b = model::load_model(part / "last.model");
  const auto pa = a->named_parameters(), pb = b->named_parameters();
  ASSERT_EQ(pa.size(), pb.size());
  for (std::size_t i = 0; i < pa.size(); ++i)
    EXPECT_TRUE(torch::equal(pa[i].value(), pb[i].value())) << pa[i].key();
  std::printf("[ interrupt] train: %s\n",
              mid_run ? "killed after >= 1 epoch" : "ended before the signal");
}

/// The report folder's files, with cells.json's timing field (mean_decision_ms, wall-clock)
/// dropped: everything else must be byte-identical between two runs with the same seeds.
std::string report_digest(const fs::path& dir) {
  Json cells = read_json_file(dir / "cells.json");
  for (auto& c : cells) c.erase("mean_decision_ms");
  const fs::path copy = dir.string() + "_digest";
  fs::remove_all(copy);
  fs::copy(dir, copy, fs::copy_options::recursive);
  write_file_atomic(copy / "cells.json", cells.dump(2));
  const std::string d = test::tree_digest(copy);
  fs::remove_all(copy);
  return d;
}

// `trial --report` killed (SIGKILL) or stopped (SIGINT) at several moments of its second cell —
// during the trials or while it writes the report — then run again: the report equals one from
// runs never interrupted, and the first cell's row survives. Every report file is written to a
// temporary name and renamed, so a kill leaves each file old or new, never half-written.
TEST(Interrupt, TrialReportKilledOrStoppedThenRerunEqualsAnUninterruptedRun) {
  const auto dir = test::work_dir("interrupt_trial");
  const std::string base = "trial --objects " + kVarious +
                           " --count 3 --trials 4 --workers 2 --examples 2 --precision fp32 "
                           "--quiet --report ";
  const std::string first = " --policy random", second = " --policy network";
  const auto full = dir / "full";
  ASSERT_EQ(test::cli(base + full.string() + first).code, 0);
  ASSERT_EQ(test::cli(base + full.string() + second).code, 0);
  const std::string expected = report_digest(full);
  int interrupted = 0;
  const std::pair<int, int> kills[] = {{SIGKILL, 300}, {SIGINT, 1200}, {SIGKILL, 2500}};
  for (const auto& [sig, ms] : kills) {
    const auto part = dir / ("part" + std::to_string(sig) + "_" + std::to_string(ms));
    ASSERT_EQ(test::cli(base + part.string() + first).code, 0);
    const std::string after_first = read_file(part / "report.md");
    const pid_t pid = start(base + part.string() + second, dir / "log.txt");
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == 0) {
      kill(pid, sig);
      const int code = finish(pid);
      EXPECT_EQ(code, 128 + sig) << read_file(dir / "log.txt");
      ++interrupted;
      // Old or new, never half-written: the report still parses as a whole report.
      const std::string md = read_file(part / "report.md");
      EXPECT_TRUE(md == after_first || md.find("network") != std::string::npos) << md;
      EXPECT_NO_THROW(read_json_file(part / "cells.json"));
    }
    const auto r = test::cli(base + part.string() + second);
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_EQ(report_digest(part), expected) << "signal " << sig << " after " << ms << " ms";
  }
  std::printf("[ interrupt] trial --report: %d of 3 runs interrupted\n", interrupted);
}

// A full disk while generating: a clean error (exit 1, "disk full"), never SIGABRT (an
// exception while worker threads still ran used to terminate the process), whichever write
// fails first (a scene's images in a worker, or the manifest in the main thread). Needs a small
// tmpfs, so root: skipped where mount is not allowed.
TEST(Interrupt, AFullDiskIsACleanErrorWhateverWriteFails) {
  const auto dir = test::work_dir("interrupt_disk");
  write_file_atomic(dir / "c.json", R"({"camera": {"width": 64, "height": 64}})");
  const fs::path mnt = dir / "small";
  fs::create_directories(mnt);
  int runs = 0;
  for (int kib = 100; kib <= 400; kib += 25) {
    const std::string size = std::to_string(kib) + "k";
    if (std::system(("mount -t tmpfs -o size=" + size + " tmpfs " + mnt.string() + " 2>/dev/null")
                        .c_str()) != 0)
      GTEST_SKIP() << "cannot mount a tmpfs here (not root?)";
    const auto r = test::cli("generate --objects " + kVarious +
                             " --scenes 60 --num-objects 3 --workers 2 --quiet --config " +
                             (dir / "c.json").string() + " --out " + (mnt / "d").string());
    EXPECT_EQ(r.code, 1) << size << ": " << r.out;
    EXPECT_NE(r.out.find("disk full"), std::string::npos) << size << ": " << r.out;
    EXPECT_EQ(r.out.find("terminate called"), std::string::npos) << size << ": " << r.out;
    ++runs;
    std::system(("umount " + mnt.string()).c_str());
  }
  std::printf("[ interrupt] full disk: %d runs (tmpfs of 100-400 KiB)\n", runs);
}

}  // namespace
}  // namespace shelfpick
