#include "common/json_util.hpp"

#include <cmath>
#include <limits>

#include <algorithm>

#include "common/atomic_file.hpp"
#include "common/error.hpp"

namespace shelfpick {

Json read_json_file(const std::filesystem::path& path) {
  return parse_json(read_file(path), path.string());
}

Json parse_json(const std::string& text, const std::string& what) {
  try {
    return Json::parse(text);
  } catch (const Json::exception& e) {  // parse errors, and out_of_range.406 (a number beyond
                                        // double's range)
    std::string msg = e.what();
    // nlohmann's message: "[json.exception.parse_error.101] parse error at line 1, ..."
    const auto pos = msg.find("] ");
    if (pos != std::string::npos) msg = msg.substr(pos + 2);
    throw Error(what + ": malformed JSON (" + msg + ")");
  }
}

Json vec3_json(const Vec3& v) { return {v.x, v.y, v.z}; }

Vec3 vec3_from_json(const Json& j, const std::string& what) {
  if (!j.is_array() || j.size() != 3 || !j[0].is_number() || !j[1].is_number() || !j[2].is_number())
    throw Error(what + " must be an array of 3 numbers");
  const Vec3 v{j[0].get<double>(), j[1].get<double>(), j[2].get<double>()};
  if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
    throw Error(what + " must hold finite numbers");
  return v;
}

namespace {
const Json& empty_object() {
  static const Json empty = Json::object();
  return empty;
}
}  // namespace

JsonReader::JsonReader(const Json& object, std::string context)
    : object_(object), context_(std::move(context)) {
  if (!object_.is_object()) throw Error(context_ + ": expected a JSON object");
}

std::string JsonReader::where(const std::string& key) const { return context_ + ": '" + key + "'"; }

bool JsonReader::has(const std::string& key) const { return object_.contains(key); }

const Json& JsonReader::get(const std::string& key) const {
  seen_.push_back(key);
  if (!object_.contains(key)) throw Error(where(key) + " is missing");
  return object_.at(key);
}

double JsonReader::number(const std::string& key) const {
  const Json& v = get(key);
  if (!v.is_number()) throw Error(where(key) + " must be a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) throw Error(where(key) + " must be a finite number");
  return d;
}

double JsonReader::number(const std::string& key, double fallback) const {
  return has(key) ? number(key) : (seen_.push_back(key), fallback);
}

double JsonReader::positive(const std::string& key, double fallback, bool allow_zero) const {
  const double v = number(key, fallback);
  if (!(allow_zero ? v >= 0 : v > 0))
    throw Error(where(key) + " must be " + (allow_zero ? ">= 0" : "> 0") + ", got " +
                number_text(v));
  return v;
}

long long JsonReader::integer(const std::string& key) const {
  const Json& v = get(key);
  if (!v.is_number_integer()) throw Error(where(key) + " must be an integer");
  if (v.is_number_unsigned() &&
      v.get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<long long>::max()))
    throw Error(where(key) + " is out of range (" + v.dump() + ")");
  return v.get<long long>();
}

namespace {
std::string range_text(double lo, double hi, const std::string& unit) {
  return "[" + number_text(lo) + ", " + number_text(hi) + "]" + (unit.empty() ? "" : " " + unit);
}
}  // namespace

double JsonReader::number_in(const std::string& key, double lo, double hi,
                             const std::string& unit) const {
  return check_range(number(key), key, lo, hi, unit);
}

double JsonReader::number_in(const std::string& key, double fallback, double lo, double hi,
                             const std::string& unit) const {
  return has(key) ? number_in(key, lo, hi, unit) : (seen_.push_back(key), fallback);
}

double JsonReader::check_range(double v, const std::string& key, double lo, double hi,
                               const std::string& unit) const {
  if (!(v >= lo && v <= hi))
    throw Error(where(key) + " must be in " + range_text(lo, hi, unit) + ", got " + number_text(v));
  return v;
}

int JsonReader::int_in(const std::string& key, long long lo, long long hi) const {
  const long long v = integer(key);
  if (v < lo || v > hi)
    throw Error(where(key) + " must be an integer in [" + std::to_string(lo) + ", " +
                std::to_string(hi) + "], got " + std::to_string(v));
  return static_cast<int>(v);
}

int JsonReader::int_in(const std::string& key, int fallback, long long lo, long long hi) const {
  return has(key) ? int_in(key, lo, hi) : (seen_.push_back(key), fallback);
}

long long JsonReader::integer(const std::string& key, long long fallback) const {
  return has(key) ? integer(key) : (seen_.push_back(key), fallback);
}

std::uint64_t JsonReader::unsigned_integer(const std::string& key) const {
  const Json& v = get(key);
  if (!v.is_number_unsigned()) throw Error(where(key) + " must be a non-negative integer");
  return v.get<std::uint64_t>();
}

std::string JsonReader::string(const std::string& key) const {
  const Json& v = get(key);
  if (!v.is_string()) throw Error(where(key) + " must be a string");
  return v.get<std::string>();
}

std::string JsonReader::string(const std::string& key, const std::string& fallback) const {
  return has(key) ? string(key) : (seen_.push_back(key), fallback);
}

bool JsonReader::boolean(const std::string& key, bool fallback) const {
  if (!has(key)) return seen_.push_back(key), fallback;
  const Json& v = get(key);
  if (!v.is_boolean()) throw Error(where(key) + " must be true or false");
  return v.get<bool>();
}

const Json& JsonReader::array(const std::string& key) const {
  const Json& v = get(key);
  if (!v.is_array()) throw Error(where(key) + " must be an array");
  return v;
}

const Json& JsonReader::object(const std::string& key) const {
  const Json& v = get(key);
  if (!v.is_object()) throw Error(where(key) + " must be an object");
  return v;
}

JsonReader JsonReader::child(const std::string& key) const {
  if (!has(key)) return seen_.push_back(key), JsonReader(empty_object(), context_ + "." + key);
  return JsonReader(object(key), context_ + "." + key);
}

void JsonReader::finish() const {
  for (const auto& item : object_.items()) {
    if (std::find(seen_.begin(), seen_.end(), item.key()) == seen_.end())
      throw Error(context_ + ": unknown field '" + item.key() + "'");
  }
}

}  // namespace shelfpick
