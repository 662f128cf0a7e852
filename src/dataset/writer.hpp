// What every dataset writer shares (`generate`, `segdata`): the output folder with its config
// file and lock, JSON Lines files resumed after a cut, and items computed by a pool of threads
// but committed strictly in order, so that the files do not depend on the worker count.
#pragma once

#include <atomic>
#include <condition_variable>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/file_lock.hpp"
#include "common/json_util.hpp"

namespace shelfpick {

/// Opens `folder` for writing the dataset described by `config` (stored as `config_file`):
/// creates it, takes its lock (`what` names the writer in the message a second writer gets),
/// and checks that a folder already holding a dataset holds one made with the same config.
/// Throws Error naming the folder when it is a file, is not empty and holds no config, or holds
/// another config (naming the first top-level section that differs).
std::unique_ptr<FolderLock> open_dataset_folder(const std::filesystem::path& folder,
                                                const Json& config, const std::string& config_file,
                                                const std::string& what);

/// The complete lines of a JSON Lines file (none if it does not exist); `had_partial` is set
/// when a trailing line without its newline (a cut write) was dropped.
std::vector<std::string> complete_lines(const std::filesystem::path& path, bool* had_partial);
std::string join_lines(const std::vector<std::string>& lines);

/// Appends to a file, flushing each time; a failed write throws Error naming the file.
class Appender {
 public:
  explicit Appender(const std::filesystem::path& path);
  void append(const std::string& text);

 private:
  std::filesystem::path path_;
  std::ofstream out_;
};

/// Calls work(k) for k = 0..count-1 on `workers` threads and commit(k, result) on the calling
/// thread in the order of k. Stops claiming new items once `stop` is set (those in progress
/// are committed). The first exception of a work or commit call stops everything and is
/// rethrown after the threads are joined.
template <class Result>
void run_in_order(std::size_t count, int workers, const std::function<Result(std::size_t)>& work,
                  const std::function<void(std::size_t, Result&)>& commit,
                  const std::atomic<bool>* stop = nullptr) {
  std::mutex mu;
  std::condition_variable cv;
  std::map<std::size_t, Result> ready;
  std::size_t next_claim = 0;
  workers = std::max(1, std::min<int>(workers, static_cast<int>(count)));
  int running = count == 0 ? 0 : workers;
  std::exception_ptr failure;
  bool abort = false;
  auto stopping = [&] { return abort || (stop && stop->load()); };
  auto run = [&] {
    for (;;) {
      std::size_t k;
      {
        std::lock_guard<std::mutex> lock(mu);
        if (stopping() || next_claim >= count) break;
        k = next_claim++;
      }
      try {
        Result r = work(k);
        std::lock_guard<std::mutex> lock(mu);
        ready.emplace(k, std::move(r));
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (!failure) failure = std::current_exception();
        abort = true;
      }
      cv.notify_all();
    }
    std::lock_guard<std::mutex> lock(mu);
    --running;
    cv.notify_all();
  };
  std::vector<std::thread> pool;
  for (int i = 0; i < workers && count > 0; ++i) pool.emplace_back(run);
  for (std::size_t next = 0;; ++next) {
    Result r;
    {
      std::unique_lock<std::mutex> lock(mu);
      cv.wait(lock, [&] { return ready.count(next) || running == 0 || abort; });
      if (abort || !ready.count(next)) break;
      r = std::move(ready.at(next));
      ready.erase(next);
    }
    try {  // a full disk: stop the workers and join them before the error leaves
      commit(next, r);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mu);
      if (!failure) failure = std::current_exception();
      abort = true;
      break;
    }
  }
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace shelfpick
