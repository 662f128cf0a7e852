// Writing files so that a reader never sees a half-written one.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace cv {
class Mat;
}

namespace shelfpick {

/// Write `bytes` to `path` via a temporary file in the same folder and a rename; a missing
/// folder (and its parents) is created first, as for every output of the tool.
/// Throws shelfpick::Error naming the path (or the folder that cannot be created) on failure.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes);

/// Several files that appear together or not at all: each add() writes a temporary file
/// (creating a missing folder; throwing Error naming the path if it cannot), commit() moves them
/// all into place, and the temporaries of a batch never committed are removed.
class FileBatch {
 public:
  FileBatch() = default;
  FileBatch(const FileBatch&) = delete;
  FileBatch& operator=(const FileBatch&) = delete;
  ~FileBatch();
  void add(const std::filesystem::path& path, std::string_view bytes);
  void add_png(const std::filesystem::path& path, const cv::Mat& image);
  /// PNG, or JPEG (quality 95, 8-bit only) where the path ends in .jpg or .jpeg.
  void add_image(const std::filesystem::path& path, const cv::Mat& image);
  void commit();

 private:
  std::vector<std::filesystem::path> paths_;
};

/// Create `dir` and its parents if missing; throws shelfpick::Error "<dir>: cannot create
/// folder (<reason>)" on failure.
void create_folder(const std::filesystem::path& dir);

/// Read a whole file; throws shelfpick::Error naming the path if it cannot be read.
std::string read_file(const std::filesystem::path& path);

/// Encode an image as PNG (8- or 16-bit) and write it atomically.
void write_png_atomic(const std::filesystem::path& path, const cv::Mat& image);
/// Read a PNG keeping its bit depth; throws if missing or not decodable.
cv::Mat read_png(const std::filesystem::path& path);
/// True where the path ends in .jpg or .jpeg (any case).
bool is_jpeg(const std::filesystem::path& path);
/// An image's file bytes: JPEG (quality 95; 8-bit only, else Error) for .jpg/.jpeg, else PNG.
std::string encode_image(const std::filesystem::path& path, const cv::Mat& image);
/// Decode image bytes (PNG, keeping the bit depth); `name` is the input named in the error.
cv::Mat decode_image(const std::string& bytes, const std::string& name);
}  // namespace shelfpick
