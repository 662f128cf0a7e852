// Joining the shards of a dataset generated with --shard K --num-shards N.
#pragma once

#include <filesystem>
#include <vector>

namespace shelfpick {

/// Merge complete shard folders into `out` (new or empty). Scene files are hard-linked
/// (copied across file systems). The result is identical to an unsharded run.
/// Returns the number of samples.
long long merge_datasets(const std::vector<std::filesystem::path>& shards,
                         const std::filesystem::path& out);

}  // namespace shelfpick
