#include "dataset/writer.hpp"

#include "common/atomic_file.hpp"
#include "common/error.hpp"

namespace shelfpick {

namespace fs = std::filesystem;

namespace {

/// Name the first top-level section in which two configs differ.
std::string first_difference(const Json& a, const Json& b) {
  for (const auto& item : a.items())
    if (!b.contains(item.key()) || b.at(item.key()) != item.value()) return item.key();
  for (const auto& item : b.items())
    if (!a.contains(item.key())) return item.key();
  return "?";
}

}  // namespace

std::unique_ptr<FolderLock> open_dataset_folder(const fs::path& folder, const Json& config,
                                                const std::string& config_file,
                                                const std::string& what) {
  const fs::path config_path = folder / config_file;
  std::error_code ec;
  if (fs::exists(folder) && !fs::is_directory(folder))
    throw Error(folder.string() + ": exists and is not a folder");
  const bool existed = fs::exists(folder);
  auto empty_but_lock = [&] {
    for (const auto& e : fs::directory_iterator(folder))
      if (e.path().filename() != FolderLock::kFileName) return false;
    return true;
  };
  const std::string not_ours = folder.string() + ": folder is not empty and holds no " +
                               config_file + "; refusing to write into it";
  if (existed && !fs::exists(config_path) && !empty_but_lock()) throw Error(not_ours);
  fs::create_directories(folder, ec);
  if (ec) throw Error(folder.string() + ": cannot create output folder (" + ec.message() + ")");
  // One writer per folder: a second one is refused (and nothing is touched).
  auto lock = std::make_unique<FolderLock>(folder, what);
  if (fs::exists(config_path)) {
    const Json existing = read_json_file(config_path);
    if (existing != config)
      throw Error(folder.string() + ": holds a dataset made with a different config (section '" +
                  first_difference(existing, config) +
                  "' differs); use another --out folder or the same settings");
  } else {
    if (!empty_but_lock()) throw Error(not_ours);  // another writer came between check and lock
    write_file_atomic(config_path, config.dump(2) + "\n");
  }
  return lock;
}

std::vector<std::string> complete_lines(const fs::path& path, bool* had_partial) {
  std::vector<std::string> lines;
  *had_partial = false;
  if (!fs::exists(path)) return lines;
  const std::string text = read_file(path);
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = text.find('\n', start);
    if (end == std::string::npos) {
      *had_partial = true;
      break;
    }
    lines.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return lines;
}

std::string join_lines(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

Appender::Appender(const fs::path& path)
    : path_(path), out_(path, std::ios::app | std::ios::binary) {
  if (!out_) throw Error(path.string() + ": cannot open for appending");
}

void Appender::append(const std::string& text) {
  out_ << text;
  out_.flush();
  if (!out_) throw Error(path_.string() + ": write failed (disk full?)");
}

}  // namespace shelfpick
