// Checks a PCD or PLY file's header against the file before PCL reads it: PCL trusts the
// header (a huge or negative point count allocates gigabytes, a truncated body reads past the
// end, an empty or random file crashes its reader).
#pragma once

#include <cstddef>
#include <filesystem>
#include <string>

namespace shelfpick {

/// What the header claims.
struct CloudHeader {
  std::size_t points = 0;
  std::size_t width = 0, height = 0;  ///< PCD: organised size (height 1: unorganised)
  std::string encoding;               ///< ascii, binary, binary_compressed (PCD); PLY's format
};

/// At most this many points (an organised 4096 x 4096 cloud).
constexpr std::size_t kMaxCloudPoints = std::size_t(4096) * 4096;

/// Parses the header of `path` (".pcd" or ".ply" by `extension`) and checks that it is
/// well-formed, has float or double x, y and z, between 1 and kMaxCloudPoints points, and that
/// the file is long enough for them. Throws Error naming the file and what is wrong.
CloudHeader check_cloud_header(const std::filesystem::path& path, const std::string& extension);

}  // namespace shelfpick
