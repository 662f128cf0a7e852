// An exclusive, advisory lock on a folder (flock on FOLDER/.lock), held while an object lives.
#pragma once

#include <filesystem>
#include <string>

namespace shelfpick {

class FolderLock {
 public:
  /// Takes the lock or throws Error naming the folder: another process holds it (`what` says
  /// what that process does, e.g. "a generate run") or the lock file cannot be made. The
  /// operating system releases the lock when the process ends, however it ends (kill -9 too).
  FolderLock(const std::filesystem::path& folder, const std::string& what);
  ~FolderLock();
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

  /// The lock file's name inside the folder.
  static constexpr const char* kFileName = ".lock";

 private:
  int fd_ = -1;
};

}  // namespace shelfpick
