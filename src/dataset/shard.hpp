// `generate --shard K|auto`: which shard of a dataset this job makes, also from a cluster
// scheduler's environment (SLURM job arrays).
#pragma once

#include <functional>
#include <optional>
#include <string>

namespace shelfpick {

struct ShardChoice {
  int shard = 0, num_shards = 1;
  std::string source;  ///< "--shard" or "SLURM_ARRAY_TASK_ID ..." (for the log)
};

/// `shard` is the --shard text: an integer K, or "auto" (SLURM: K = SLURM_ARRAY_TASK_ID -
/// SLURM_ARRAY_TASK_MIN, N = SLURM_ARRAY_TASK_COUNT unless --num-shards is given, and then
/// they must agree). `env` looks a variable up (std::getenv in the CLI; a map in tests). Throws
/// Error naming the flag or the variable when a value is missing, not an integer or out of
/// range.
ShardChoice choose_shard(const std::string& shard, std::optional<int> num_shards,
                         const std::function<const char*(const char*)>& env);

}  // namespace shelfpick
