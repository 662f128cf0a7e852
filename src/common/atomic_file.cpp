#include "common/atomic_file.hpp"

#include <cctype>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <system_error>
#include <vector>

#include "common/error.hpp"

namespace shelfpick {
namespace fs = std::filesystem;

namespace {

fs::path temporary_of(const fs::path& path) { return path.string() + ".tmp"; }

void write_temporary(const fs::path& path, std::string_view bytes) {
  if (path.has_parent_path() && !fs::exists(path.parent_path())) create_folder(path.parent_path());
  const fs::path tmp = temporary_of(path);
  std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
  if (!out) throw Error(path.string() + ": cannot open for writing");
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.flush();
  if (!out) {
    out.close();
    std::error_code ec;
    fs::remove(tmp, ec);
    throw Error(path.string() + ": write failed (disk full?)");
  }
}

void move_into_place(const fs::path& path) {
  std::error_code ec;
  fs::rename(temporary_of(path), path, ec);
  if (ec) {
    fs::remove(temporary_of(path), ec);
    throw Error(path.string() + ": cannot move temporary file into place");
  }
}

std::string encode_png(const fs::path& path, const cv::Mat& image) {
  std::vector<uchar> buf;
  if (image.empty() || !cv::imencode(".png", image, buf))
    throw Error(path.string() + ": cannot encode image as PNG");
  return std::string(reinterpret_cast<const char*>(buf.data()), buf.size());
}

}  // namespace

bool is_jpeg(const fs::path& path) {
  std::string e = path.extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e == ".jpg" || e == ".jpeg";
}

std::string encode_image(const fs::path& path, const cv::Mat& image) {
  if (!is_jpeg(path)) return encode_png(path, image);
  if (image.depth() != CV_8U)
    throw Error(path.string() + ": a JPEG holds 8-bit images only (write a .png for 16-bit)");
  std::vector<uchar> buf;
  if (image.empty() || !cv::imencode(".jpg", image, buf, {cv::IMWRITE_JPEG_QUALITY, 95}))
    throw Error(path.string() + ": cannot encode image as JPEG");
  return std::string(reinterpret_cast<const char*>(buf.data()), buf.size());
}

void write_file_atomic(const fs::path& path, std::string_view bytes) {
  write_temporary(path, bytes);
  move_into_place(path);
}

FileBatch::~FileBatch() {
  std::error_code ec;
  for (const fs::path& p : paths_) fs::remove(temporary_of(p), ec);
}

void FileBatch::add(const fs::path& path, std::string_view bytes) {
  write_temporary(path, bytes);
  paths_.push_back(path);
}

void FileBatch::add_png(const fs::path& path, const cv::Mat& image) {
  add(path, encode_png(path, image));
}

void FileBatch::add_image(const fs::path& path, const cv::Mat& image) {
  add(path, encode_image(path, image));
}

void FileBatch::commit() {
  std::vector<fs::path> paths;
  paths.swap(paths_);
  for (std::size_t i = 0; i < paths.size(); ++i) {
    try {
      move_into_place(paths[i]);
    } catch (...) {
      paths_.assign(paths.begin() + static_cast<std::ptrdiff_t>(i) + 1, paths.end());
      throw;
    }
  }
}

void create_folder(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error(dir.string() + ": cannot create folder (" + ec.message() + ")");
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path.string() + ": cannot open (missing or unreadable)");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_png_atomic(const fs::path& path, const cv::Mat& image) {
  write_file_atomic(path, encode_png(path, image));
}

cv::Mat read_png(const fs::path& path) { return decode_image(read_file(path), path.string()); }

cv::Mat decode_image(const std::string& bytes, const std::string& name) {
  if (bytes.empty()) throw Error(name + ": empty file (not an image)");
  std::vector<uchar> buf(bytes.begin(), bytes.end());
  cv::Mat img;
  try {
    img = cv::imdecode(buf, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception&) {  // OpenCV's decoders throw on some corrupt files
    img.release();
  }
  if (img.empty()) throw Error(name + ": not a readable image (corrupt PNG?)");
  return img;
}

}  // namespace shelfpick
