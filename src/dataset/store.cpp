#include "dataset/store.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <system_error>

#include "common/atomic_file.hpp"
#include "common/error.hpp"

namespace shelfpick {
namespace fs = std::filesystem;

namespace {
constexpr std::size_t kBlock = 512;
constexpr long long kMaxMembers = 100'000'000;  // far beyond any dataset; bounds a hostile file

/// A file descriptor closed when the holder goes.
struct Fd {
  int fd = -1;
  explicit Fd(int f) : fd(f) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

/// Reads exactly `n` bytes at `offset`; false at end of file or on a read error.
bool read_at(int fd, char* buf, std::size_t n, long long offset) {
  std::size_t done = 0;
  while (done < n) {
    const ssize_t k = ::pread(fd, buf + done, n - done, static_cast<off_t>(offset + done));
    if (k <= 0) return false;
    done += static_cast<std::size_t>(k);
  }
  return true;
}

/// A NUL- or space-terminated octal field of a tar header; -1 if it is not one.
long long octal(const char* f, std::size_t len) {
  std::size_t i = 0;
  while (i < len && f[i] == ' ') ++i;
  long long v = 0;
  std::size_t digits = 0;
  for (; i < len && f[i] >= '0' && f[i] <= '7'; ++i, ++digits) {
    if (v > (1LL << 50)) return -1;
    v = v * 8 + (f[i] - '0');
  }
  if (digits == 0) return -1;
  for (; i < len; ++i)
    if (f[i] != ' ' && f[i] != '\0') return -1;
  return v;
}

std::string field(const char* f, std::size_t len) { return std::string(f, strnlen(f, len)); }

/// A member name as a dataset path ("./a/b" and "a/b/" -> "a/b"); empty for the root entry.
/// Throws when it is absolute or leaves the archive with "..".
std::string member_name(const fs::path& tar, std::string name) {
  while (name.rfind("./", 0) == 0) name.erase(0, 2);
  while (!name.empty() && name.back() == '/') name.pop_back();
  if (name == ".") name.clear();
  const fs::path p(name);
  if (p.is_absolute() || p.has_root_name())
    throw Error(tar.string() + ": member '" + name + "' is an absolute path");
  for (const auto& part : p)
    if (part == "..") throw Error(tar.string() + ": member '" + name + "' leaves the archive");
  return name;
}

/// The lexical part of DatasetStore::check, shared by folders and archives.
void check_lexically(const std::string& rel, const std::function<void(const std::string&)>& bad) {
  const fs::path p(rel);
  if (rel.empty()) bad("is empty");
  if (p.is_absolute() || p.has_root_name() || p.has_root_directory())
    bad("must be a path relative to the dataset folder");
  for (const auto& part : p.lexically_normal())
    if (part == "..") bad("must not leave the dataset folder");
}
}  // namespace

struct DatasetStore::Tar {
  struct Member {
    long long offset, size;
  };
  Fd fd;
  std::map<std::string, Member> files;
  std::set<std::string> folders;
  explicit Tar(int f) : fd(f) {}
};

DatasetStore::DatasetStore(const fs::path& path) : path_(path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    root_ = fs::weakly_canonical(path, ec);
    if (ec) throw Error(path.string() + ": cannot resolve the dataset folder");
    return;
  }
  if (!fs::exists(path, ec)) throw Error(path.string() + ": dataset folder does not exist");
  if (!fs::is_regular_file(path, ec))
    throw Error(path.string() + ": neither a dataset folder nor a packed dataset (.tar)");
  const long long file_size = static_cast<long long>(fs::file_size(path, ec));
  auto tar = std::make_shared<Tar>(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (tar->fd.fd < 0) throw Error(path.string() + ": cannot open for reading");
  std::array<char, kBlock> h{};
  long long at = 0;
  for (long long members = 0;; ++members) {
    if (at + static_cast<long long>(kBlock) > file_size) {
      if (members == 0)
        throw Error(path.string() + ": neither a dataset folder nor a packed dataset (.tar)");
      break;  // no end-of-archive blocks: accepted, as GNU tar does
    }
    if (members > kMaxMembers) throw Error(path.string() + ": more than 1e8 tar members");
    if (!read_at(tar->fd.fd, h.data(), kBlock, at)) throw Error(path.string() + ": read failed");
    if (std::all_of(h.begin(), h.end(), [](char c) { return c == 0; })) break;  // end
    const std::string where = path.string() + ": tar header at byte " + std::to_string(at);
    if (std::memcmp(h.data() + 257, "ustar", 5) != 0)
      throw Error(members == 0
                      ? path.string() + ": neither a dataset folder nor a packed dataset (.tar)"
                      : where + " has no ustar magic (corrupt archive)");
    long long sum = 0;
    for (std::size_t i = 0; i < kBlock; ++i)
      sum += (i >= 148 && i < 156) ? ' ' : static_cast<unsigned char>(h[i]);
    if (octal(h.data() + 148, 8) != sum) throw Error(where + ": checksum mismatch (corrupt)");
    const long long size = octal(h.data() + 124, 12);
    if (size < 0) throw Error(where + ": size field is not an octal number");
    const long long data = at + static_cast<long long>(kBlock);
    if (size > file_size - data)
      throw Error(where + ": member of " + std::to_string(size) + " bytes runs past the end (" +
                  std::to_string(file_size) + " bytes; truncated?)");
    std::string name = field(h.data() + 345, 155);
    name = (name.empty() ? "" : name + "/") + field(h.data(), 100);
    name = member_name(path, name);
    const char type = h[156];
    if (type == '0' || type == '\0') {
      if (name.empty()) throw Error(where + ": a file member without a name");
      if (!tar->files.emplace(name, Tar::Member{data, size}).second)
        throw Error(path.string() + ": member '" + name + "' is stored twice");
      for (fs::path p = fs::path(name).parent_path(); !p.empty(); p = p.parent_path())
        tar->folders.insert(p.generic_string());
    } else if (type == '5') {
      if (!name.empty()) tar->folders.insert(name);
    } else {
      throw Error(where + ": member '" + name + "' has tar type '" + std::string(1, type) +
                  "'; a packed dataset holds only files and folders (use shelfpick pack)");
    }
    at = data + (size + static_cast<long long>(kBlock) - 1) / kBlock * kBlock;
  }
  tar_ = std::move(tar);
}

std::string DatasetStore::name(const std::string& rel) const {
  return tar_ ? path_.string() + ":" + rel : (path_ / rel).string();
}

bool DatasetStore::has_file(const std::string& rel) const {
  if (tar_) return tar_->files.count(fs::path(rel).lexically_normal().generic_string()) > 0;
  std::error_code ec;
  return fs::is_regular_file(path_ / rel, ec);
}

std::string DatasetStore::read(const std::string& rel) const {
  if (!tar_) return read_file(path_ / rel);
  const auto it = tar_->files.find(fs::path(rel).lexically_normal().generic_string());
  if (it == tar_->files.end()) throw Error(name(rel) + ": not in the archive");
  std::string bytes(static_cast<std::size_t>(it->second.size), '\0');
  if (!read_at(tar_->fd.fd, bytes.data(), bytes.size(), it->second.offset))
    throw Error(name(rel) + ": read failed");
  return bytes;
}

void DatasetStore::check(const std::string& rel, const std::string& where, const char* field,
                         bool is_folder) const {
  auto bad = [&](const std::string& why) {
    throw Error(where + ": '" + field + "' " + why + " ('" + rel + "')");
  };
  check_lexically(rel, bad);
  if (tar_) {
    const std::string n = fs::path(rel).lexically_normal().generic_string();
    if (is_folder ? !tar_->folders.count(n) : !tar_->files.count(n))
      bad(is_folder ? "names no folder" : "names no file");
    return;
  }
  std::error_code ec;
  const fs::path real = fs::weakly_canonical(path_ / rel, ec);
  const auto rel_to_root = real.lexically_relative(root_);
  if (ec || rel_to_root.empty() || *rel_to_root.begin() == "..")
    bad("resolves outside the dataset folder");
  if (is_folder ? !fs::is_directory(real) : !fs::is_regular_file(real))
    bad(is_folder ? "names no folder" : "names no file");
}

std::vector<std::string> DatasetStore::files_in(const std::string& rel) const {
  std::vector<std::string> out;
  const std::string dir = fs::path(rel).lexically_normal().generic_string();
  if (tar_) {
    const std::string prefix = dir + "/";  // the members under it are one range of the map
    for (auto it = tar_->files.lower_bound(prefix);
         it != tar_->files.end() && it->first.compare(0, prefix.size(), prefix) == 0; ++it)
      if (it->first.find('/', prefix.size()) == std::string::npos)
        out.push_back(it->first.substr(prefix.size()));
  } else {
    for (const auto& e : fs::directory_iterator(path_ / rel))
      if (e.is_regular_file()) out.push_back(e.path().filename().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

void DatasetStore::copy_to(const std::string& rel, const fs::path& dest) const {
  if (tar_) return write_file_atomic(dest, read(rel));
  std::error_code ec;
  fs::create_hard_link(path_ / rel, dest, ec);
  if (ec) {
    ec.clear();
    fs::copy_file(path_ / rel, dest, fs::copy_options::overwrite_existing, ec);
  }
  if (ec) throw Error(dest.string() + ": cannot write (" + ec.message() + ")");
}

namespace {
void put_octal(char* f, std::size_t len, long long v) {
  std::snprintf(f, len, "%0*llo", static_cast<int>(len - 1), v);
}

/// A ustar header for a regular file `name` of `size` bytes (deterministic metadata).
std::array<char, kBlock> header(const std::string& name, long long size, const std::string& where) {
  std::array<char, kBlock> h{};
  std::string prefix, base = name;
  if (name.size() > 100) {  // split at a '/' into prefix (<= 155) and name (<= 100)
    const auto cut = name.rfind('/', 155);
    if (cut == std::string::npos || name.size() - cut - 1 > 100 || cut == 0)
      throw Error(where + ": path too long for a tar member ('" + name + "')");
    prefix = name.substr(0, cut);
    base = name.substr(cut + 1);
  }
  std::memcpy(h.data(), base.data(), base.size());
  put_octal(h.data() + 100, 8, 0644);
  put_octal(h.data() + 108, 8, 0);
  put_octal(h.data() + 116, 8, 0);
  put_octal(h.data() + 124, 12, size);
  put_octal(h.data() + 136, 12, 0);
  h[156] = '0';
  std::memcpy(h.data() + 257, "ustar", 6);  // POSIX magic "ustar\0", version "00"
  std::memcpy(h.data() + 263, "00", 2);
  std::memcpy(h.data() + 345, prefix.data(), prefix.size());
  std::memset(h.data() + 148, ' ', 8);
  long long sum = 0;
  for (char c : h) sum += static_cast<unsigned char>(c);
  std::snprintf(h.data() + 148, 8, "%06llo", sum);  // six digits, NUL, space
  h[155] = ' ';
  return h;
}
}  // namespace

long long pack_dataset(const fs::path& folder, const fs::path& out) {
  if (!fs::is_directory(folder)) throw Error(folder.string() + ": dataset folder does not exist");
  std::vector<std::string> files;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(folder, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    const std::string rel = it->path().lexically_relative(folder).generic_string();
    if (it->is_symlink())
      throw Error(it->path().string() + ": a symbolic link (a packed dataset holds files only)");
    if (!it->is_regular_file()) continue;
    if (rel == ".lock" || it->path().extension() == ".tmp") continue;
    files.push_back(rel);
  }
  if (ec) throw Error(folder.string() + ": cannot list the folder (" + ec.message() + ")");
  const std::array<std::string, 3> first = {"dataset.json", "scenes.jsonl", "manifest.jsonl"};
  auto rank = [&](const std::string& f) {
    return static_cast<int>(std::find(first.begin(), first.end(), f) - first.begin());
  };
  std::sort(files.begin(), files.end(), [&](const std::string& a, const std::string& b) {
    return rank(a) != rank(b) ? rank(a) < rank(b) : a < b;
  });
  const fs::path tmp = out.string() + ".tmp";
  struct Remove {  // the temporary goes unless renamed into place
    fs::path p;
    ~Remove() {
      std::error_code e;
      if (!p.empty()) fs::remove(p, e);
    }
  } guard{tmp};
  if (out.has_parent_path()) create_folder(out.parent_path());
  std::ofstream o(tmp, std::ios::binary | std::ios::trunc);
  if (!o) throw Error(out.string() + ": cannot open for writing");
  const std::array<char, kBlock> zeros{};
  std::vector<char> buf(1 << 20);
  for (const std::string& rel : files) {
    const fs::path src = folder / rel;
    std::ifstream in(src, std::ios::binary);
    const long long size = static_cast<long long>(fs::file_size(src, ec));
    if (!in || ec) throw Error(src.string() + ": cannot read");
    if (size >= (1LL << 33)) throw Error(src.string() + ": over 8 GiB, too big for a ustar member");
    const auto h = header(rel, size, folder.string());
    o.write(h.data(), kBlock);
    long long left = size;
    while (left > 0) {
      const auto n = static_cast<std::streamsize>(std::min<long long>(left, buf.size()));
      if (!in.read(buf.data(), n))
        throw Error(src.string() + ": read failed (changed while packing?)");
      o.write(buf.data(), n);
      left -= n;
    }
    o.write(zeros.data(), static_cast<std::streamsize>((kBlock - size % kBlock) % kBlock));
  }
  o.write(zeros.data(), kBlock);
  o.write(zeros.data(), kBlock);
  o.flush();
  if (!o) throw Error(out.string() + ": write failed (disk full?)");
  o.close();
  fs::rename(tmp, out, ec);
  if (ec) throw Error(out.string() + ": cannot move temporary file into place");
  guard.p.clear();
  return static_cast<long long>(files.size());
}

}  // namespace shelfpick
