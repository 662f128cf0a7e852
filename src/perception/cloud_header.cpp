#include "perception/cloud_header.hpp"

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <sstream>
#include <vector>

#include "common/error.hpp"

namespace shelfpick {
namespace {

constexpr std::size_t kMaxHeaderBytes = 64 * 1024;

/// Reads the text header: lines up to and including the one for which `last` is true.
/// Returns the lines and sets `body` to the byte offset after the header.
std::vector<std::string> header_lines(std::istream& in, const std::string& what,
                                      bool (*last)(const std::string&), std::size_t& body) {
  std::vector<std::string> lines;
  std::string line;
  std::size_t read = 0;
  while (std::getline(in, line)) {
    read += line.size() + 1;
    if (read > kMaxHeaderBytes) break;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    for (char c : line)
      if (static_cast<unsigned char>(c) < 9 || (c > 13 && c < 32))
        throw Error(what + ": header holds binary bytes (not a point cloud, or corrupt)");
    lines.push_back(line);
    if (last(line)) {
      body = read;
      return lines;
    }
  }
  throw Error(what + ": no complete header (empty, truncated or not a point cloud)");
}

std::vector<std::string> words(const std::string& line) {
  std::istringstream s(line);
  std::vector<std::string> w;
  std::string x;
  while (s >> x) w.push_back(x);
  return w;
}

/// A non-negative integer that fits `max`, or Error.
std::size_t count(const std::string& text, std::size_t max, const std::string& what,
                  const std::string& field) {
  if (text.empty() || text.size() > 19 ||
      !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }))
    throw Error(what + ": header field " + field + " must be a non-negative integer, got '" + text +
                "'");
  const unsigned long long v = std::stoull(text);
  if (v > max)
    throw Error(what + ": header field " + field + " is " + text + ", more than the " +
                std::to_string(max) + " supported");
  return static_cast<std::size_t>(v);
}

bool xyz_present(const std::vector<std::string>& names) {
  auto has = [&](const char* n) { return std::find(names.begin(), names.end(), n) != names.end(); };
  return has("x") && has("y") && has("z");
}

CloudHeader check_pcd(std::istream& in, std::uintmax_t file_size, const std::string& what) {
  std::size_t body = 0;
  const auto lines = header_lines(
      in, what, [](const std::string& l) { return l.rfind("DATA", 0) == 0; }, body);
  std::vector<std::string> fields, sizes, counts, types;
  CloudHeader h;
  bool have_points = false, have_width = false, have_height = false;
  for (const auto& l : lines) {
    const auto w = words(l);
    if (w.empty() || w[0][0] == '#') continue;
    const std::vector<std::string> rest(w.begin() + 1, w.end());
    static const char* const known[] = {"VERSION", "FIELDS", "SIZE",      "TYPE",   "COUNT",
                                        "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
    if (std::none_of(std::begin(known), std::end(known), [&](const char* k) { return w[0] == k; }))
      throw Error(what + ": PCD header line '" + l.substr(0, 40) + "' has no PCD keyword");
    if (w[0] == "TYPE") types = rest;
    if (w[0] == "FIELDS")
      fields = rest;
    else if (w[0] == "SIZE")
      sizes = rest;
    else if (w[0] == "COUNT")
      counts = rest;
    else if (w[0] == "WIDTH" && w.size() == 2)
      h.width = count(w[1], kMaxCloudPoints, what, "WIDTH"), have_width = true;
    else if (w[0] == "HEIGHT" && w.size() == 2)
      h.height = count(w[1], kMaxCloudPoints, what, "HEIGHT"), have_height = true;
    else if (w[0] == "POINTS" && w.size() == 2)
      h.points = count(w[1], kMaxCloudPoints, what, "POINTS"), have_points = true;
    else if (w[0] == "DATA" && w.size() == 2)
      h.encoding = w[1];
  }
  if (!have_width || !have_height) throw Error(what + ": PCD header lacks WIDTH or HEIGHT");
  if (h.width * h.height > kMaxCloudPoints)
    throw Error(what + ": PCD header's WIDTH x HEIGHT is more than the " +
                std::to_string(kMaxCloudPoints) + " points supported");
  if (!have_points) h.points = h.width * h.height;
  if (h.points != h.width * h.height)
    throw Error(what + ": PCD header says POINTS " + std::to_string(h.points) + " but WIDTH x " +
                "HEIGHT is " + std::to_string(h.width * h.height));
  if (h.points == 0) throw Error(what + ": point cloud has no points");
  if (!xyz_present(fields)) throw Error(what + ": PCD has no x, y and z fields");
  if (sizes.size() != fields.size() || types.size() != fields.size() ||
      (!counts.empty() && counts.size() != fields.size()))
    throw Error(what + ": PCD header's FIELDS, SIZE, TYPE and COUNT differ in length");
  for (std::size_t i = 0; i < types.size(); ++i) {
    const std::string& t = types[i];
    const std::string& z = sizes[i];
    const bool ok = (t == "F" && (z == "4" || z == "8")) ||
                    ((t == "I" || t == "U") && (z == "1" || z == "2" || z == "4" || z == "8"));
    if (!ok)
      throw Error(what + ": PCD field '" + fields[i] + "' has TYPE " + t + " and SIZE " + z +
                  " (F takes 4 or 8, I and U 1, 2, 4 or 8)");
  }
  std::size_t point_bytes = 0;
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    const std::size_t s = count(sizes[i], 8, what, "SIZE");
    const std::size_t c = counts.empty() ? 1 : count(counts[i], 1 << 20, what, "COUNT");
    if (s == 0 || c == 0) throw Error(what + ": PCD header has a field of size or count 0");
    point_bytes += s * c;
  }
  const std::uintmax_t left = file_size > body ? file_size - body : 0;
  if (h.encoding == "binary") {
    if (left < static_cast<std::uintmax_t>(h.points) * point_bytes)
      throw Error(what + ": truncated: the header claims " + std::to_string(h.points) +
                  " points of " + std::to_string(point_bytes) + " bytes but the file holds " +
                  std::to_string(left) + " bytes of data");
  } else if (h.encoding == "binary_compressed") {
    if (left < 8) throw Error(what + ": truncated compressed PCD (no size words)");
    std::uint32_t sizes_words[2] = {0, 0};
    in.seekg(static_cast<std::streamoff>(body));
    in.read(reinterpret_cast<char*>(sizes_words), sizeof sizes_words);
    if (!in || sizes_words[0] > left - 8)
      throw Error(what + ": truncated compressed PCD (data shorter than its stated size)");
    if (sizes_words[1] != h.points * point_bytes)
      throw Error(what + ": compressed PCD's uncompressed size " + std::to_string(sizes_words[1]) +
                  " does not match its header (" + std::to_string(h.points * point_bytes) +
                  " bytes)");
  } else if (h.encoding == "ascii") {
    if (left < 2 * static_cast<std::uintmax_t>(h.points))  // a digit and a newline at least
      throw Error(what + ": truncated: the header claims " + std::to_string(h.points) +
                  " points but only " + std::to_string(left) + " bytes follow it");
  } else {
    throw Error(what + ": PCD DATA must be ascii, binary or binary_compressed, got '" + h.encoding +
                "'");
  }
  return h;
}

CloudHeader check_ply(std::istream& in, std::uintmax_t file_size, const std::string& what) {
  std::size_t body = 0;
  const auto lines = header_lines(
      in, what, [](const std::string& l) { return l == "end_header"; }, body);
  if (lines.empty() || lines[0] != "ply") throw Error(what + ": not a PLY file (no 'ply' line)");
  CloudHeader h;
  bool in_vertex = false, vertex_seen = false, vertex_first = true;
  std::vector<std::string> names;
  std::size_t vertex_bytes = 0;
  auto type_size = [&](const std::string& t) -> std::size_t {
    if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
    if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
    if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" ||
        t == "float32")
      return 4;
    if (t == "double" || t == "float64") return 8;
    throw Error(what + ": PLY property type '" + t + "' is not a PLY type");
  };
  for (const auto& l : lines) {
    const auto w = words(l);
    if (w.empty()) continue;
    if (w[0] == "format" && w.size() >= 2) {
      h.encoding = w[1];
    } else if (w[0] == "element" && w.size() == 3) {
      in_vertex = w[1] == "vertex";
      if (in_vertex) {
        if (vertex_seen) throw Error(what + ": PLY header has two vertex elements");
        vertex_seen = true;
        h.points = count(w[2], kMaxCloudPoints, what, "element vertex");
      } else {
        count(w[2], std::size_t(1) << 32, what, "element " + w[1]);
        if (!vertex_seen) vertex_first = false;
      }
    } else if (w[0] == "property" && in_vertex) {
      if (w.size() >= 2 && w[1] == "list")
        throw Error(what + ": PLY vertex element has a list property (not a point cloud)");
      if (w.size() != 3) throw Error(what + ": PLY property line '" + l + "' is malformed");
      vertex_bytes += type_size(w[1]);
      names.push_back(w[2]);
    }
  }
  if (h.encoding != "ascii" && h.encoding != "binary_little_endian" &&
      h.encoding != "binary_big_endian")
    throw Error(what + ": PLY format must be ascii, binary_little_endian or binary_big_endian");
  if (!vertex_seen || h.points == 0) throw Error(what + ": point cloud has no points");
  if (!xyz_present(names)) throw Error(what + ": PLY vertices have no x, y and z properties");
  h.width = h.points, h.height = 1;
  const std::uintmax_t left = file_size > body ? file_size - body : 0;
  const std::uintmax_t need = h.encoding == "ascii"
                                  ? 2 * static_cast<std::uintmax_t>(h.points)
                                  : static_cast<std::uintmax_t>(h.points) * vertex_bytes;
  if (vertex_first && left < need)
    throw Error(what + ": truncated: the header claims " + std::to_string(h.points) +
                " vertices but only " + std::to_string(left) + " bytes follow it");
  return h;
}

}  // namespace

CloudHeader check_cloud_header(const std::filesystem::path& path, const std::string& extension) {
  const std::string what = path.string();
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw Error(what + ": cannot read (" + ec.message() + ")");
  if (size == 0) throw Error(what + ": empty file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(what + ": cannot open");
  return extension == ".pcd" ? check_pcd(in, size, what) : check_ply(in, size, what);
}

}  // namespace shelfpick
