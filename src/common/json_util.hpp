// Helpers to read JSON config files with messages that name the file and field.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/geometry.hpp"

namespace shelfpick {

using Json = nlohmann::json;

/// Parse a JSON file; throws Error("<path>: ...") when missing or malformed.
Json read_json_file(const std::filesystem::path& path);

/// Parse JSON text; `what` names the source in error messages.
Json parse_json(const std::string& text, const std::string& what);

/// A vector as a JSON array [x, y, z], and back; `what` names the value in errors.
Json vec3_json(const Vec3& v);
Vec3 vec3_from_json(const Json& j, const std::string& what);

/// Reads fields of a JSON object, remembering the context ("file: field") for errors.
/// Unknown keys are reported by `finish()` so that typos in configs are not silently ignored.
class JsonReader {
 public:
  JsonReader(const Json& object, std::string context);

  bool has(const std::string& key) const;
  double number(const std::string& key) const;
  double number(const std::string& key, double fallback) const;
  /// Number that must be > 0 (or >= 0 when `allow_zero`).
  double positive(const std::string& key, double fallback, bool allow_zero = false) const;
  /// A number in [lo, hi] (finite); otherwise Error naming the field, the range and `unit`.
  double number_in(const std::string& key, double lo, double hi,
                   const std::string& unit = "") const;
  double number_in(const std::string& key, double fallback, double lo, double hi,
                   const std::string& unit = "") const;
  /// `v` itself if it lies in [lo, hi], otherwise the same Error as number_in.
  double check_range(double v, const std::string& key, double lo, double hi,
                     const std::string& unit = "") const;
  /// An integer in [lo, hi] (which must fit an int): no wrap-around.
  int int_in(const std::string& key, long long lo, long long hi) const;
  int int_in(const std::string& key, int fallback, long long lo, long long hi) const;
  long long integer(const std::string& key) const;
  long long integer(const std::string& key, long long fallback) const;
  std::string string(const std::string& key) const;
  std::string string(const std::string& key, const std::string& fallback) const;
  bool boolean(const std::string& key, bool fallback) const;
  const Json& array(const std::string& key) const;
  const Json& object(const std::string& key) const;
  /// Sub-reader for a nested object (empty object when absent).
  JsonReader child(const std::string& key) const;
  /// The raw value (throws if missing).
  const Json& raw(const std::string& key) const { return get(key); }
  /// Unsigned 64-bit integer (seeds).
  std::uint64_t unsigned_integer(const std::string& key) const;
  std::string where(const std::string& key) const;
  /// Throw if the object has keys that were never asked for.
  void finish() const;

 private:
  const Json& get(const std::string& key) const;
  const Json& object_;
  std::string context_;
  mutable std::vector<std::string> seen_;
};

}  // namespace shelfpick
