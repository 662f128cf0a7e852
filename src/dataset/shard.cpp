#include "dataset/shard.hpp"

#include <cerrno>
#include <cstdlib>

#include "common/error.hpp"

namespace shelfpick {
namespace {

int to_int(const std::string& text, const std::string& what, long lo, long hi) {
  errno = 0;
  char* end = nullptr;
  const long v = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || errno == ERANGE || v < lo || v > hi)
    throw Error(what + ": must be an integer in [" + std::to_string(lo) + ", " +
                std::to_string(hi) + "], got '" + text + "'");
  return static_cast<int>(v);
}

}  // namespace

ShardChoice choose_shard(const std::string& shard, std::optional<int> num_shards,
                         const std::function<const char*(const char*)>& env) {
  constexpr long kMax = 1000000;
  ShardChoice c;
  if (shard != "auto") {
    c.shard = to_int(shard, "--shard", 0, kMax);
    c.num_shards = num_shards.value_or(1);
    c.source = "--shard";
    return c;
  }
  const char* id = env("SLURM_ARRAY_TASK_ID");
  const char* count = env("SLURM_ARRAY_TASK_COUNT");
  if (!id || !count)
    throw Error(
        "--shard auto: SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT are not set (not a SLURM "
        "array job; pass --shard K --num-shards N)");
  const int task = to_int(id, "SLURM_ARRAY_TASK_ID", 0, kMax);
  const char* min_text = env("SLURM_ARRAY_TASK_MIN");
  const int first = min_text ? to_int(min_text, "SLURM_ARRAY_TASK_MIN", 0, kMax) : 0;
  const int n = to_int(count, "SLURM_ARRAY_TASK_COUNT", 1, kMax);
  if (num_shards && *num_shards != n)
    throw Error("--shard auto: --num-shards " + std::to_string(*num_shards) +
                " differs from SLURM_ARRAY_TASK_COUNT " + std::to_string(n));
  c.shard = task - first;
  c.num_shards = n;
  if (c.shard < 0 || c.shard >= n)
    throw Error("--shard auto: SLURM_ARRAY_TASK_ID " + std::to_string(task) +
                " minus SLURM_ARRAY_TASK_MIN " + std::to_string(first) + " is not in [0, " +
                std::to_string(n) + ") (use a contiguous array, e.g. --array=0-" +
                std::to_string(n - 1) + ")");
  c.source = "SLURM_ARRAY_TASK_ID " + std::to_string(task) + " of " + std::to_string(n);
  return c;
}

}  // namespace shelfpick
