// What the benchmarks share: medians and 95th percentiles of their samples.
#pragma once

#include <algorithm>
#include <vector>

namespace shelfpick::bench {

inline double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

inline double p95(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, v.size() * 95 / 100)];
}

}  // namespace shelfpick::bench
