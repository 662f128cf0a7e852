// Where a dataset's files live: its folder, or one uncompressed tar file of that folder
// (`shelfpick pack`, or `tar -cf` of the folder). Every reader goes through a DatasetStore, so a
// packed shard is read in place — one file on a cluster filesystem instead of thousands.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace shelfpick {

class DatasetStore {
 public:
  /// `path` is a dataset folder, or a regular file holding a tar archive of one (any name;
  /// recognised by its header). Throws Error naming `path` when it is neither.
  explicit DatasetStore(const std::filesystem::path& path);

  const std::filesystem::path& path() const { return path_; }
  bool packed() const { return static_cast<bool>(tar_); }
  /// How messages name file `rel`: "DIR/rel" for a folder, "FILE.tar:rel" for an archive.
  std::string name(const std::string& rel) const;
  bool has_file(const std::string& rel) const;
  /// The bytes of file `rel` (a path relative to the dataset; not checked here: see check).
  std::string read(const std::string& rel) const;
  /// A manifest or scene-list path: relative, no "..", inside the dataset once resolved (no
  /// symbolic link out of a folder), naming an existing file (or, `is_folder`, folder).
  /// Throws Error "WHERE: 'FIELD' WHY ('REL')".
  void check(const std::string& rel, const std::string& where, const char* field,
             bool is_folder = false) const;
  /// The files directly inside folder `rel`, by name.
  std::vector<std::string> files_in(const std::string& rel) const;
  /// Copies file `rel` to `dest` (a hard link where the dataset is a folder on the same disk).
  void copy_to(const std::string& rel, const std::filesystem::path& dest) const;

 private:
  struct Tar;
  std::filesystem::path path_;
  std::filesystem::path root_;  ///< weakly_canonical(path_), for a folder
  std::shared_ptr<const Tar> tar_;
};

/// Writes dataset folder `folder` as one uncompressed POSIX (ustar) tar file `out`: dataset.json,
/// scenes.jsonl and manifest.jsonl first, then every other file in path order; deterministic
/// (mode 0644, owner 0, time 0), so the same dataset packs to the same bytes. Written to a
/// temporary name and renamed. Refuses symbolic links and paths too long for ustar. Returns the
/// number of files stored.
long long pack_dataset(const std::filesystem::path& folder, const std::filesystem::path& out);

}  // namespace shelfpick
