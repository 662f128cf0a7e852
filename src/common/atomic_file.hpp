// Writing files so that a reader never sees a half-written one.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace shelfpick {

/// Write `bytes` to `path` via a temporary file in the same folder and a rename.
/// Throws shelfpick::Error naming the path on failure.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes);

/// Create `dir` and its parents if missing; throws shelfpick::Error "<dir>: cannot create
/// folder (<reason>)" on failure.
void create_folder(const std::filesystem::path& dir);

/// Read a whole file; throws shelfpick::Error naming the path if it cannot be read.
std::string read_file(const std::filesystem::path& path);

/// Encode an image as PNG (8- or 16-bit) and write it atomically.
}  // namespace shelfpick

namespace cv {
class Mat;
}

namespace shelfpick {
void write_png_atomic(const std::filesystem::path& path, const cv::Mat& image);
/// Read a PNG keeping its bit depth; throws if missing or not decodable.
cv::Mat read_png(const std::filesystem::path& path);
}  // namespace shelfpick
