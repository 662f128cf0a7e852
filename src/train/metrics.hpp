// The paper's metrics for the collapse region C, and the four-class confusion matrix.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include "common/json_util.hpp"

namespace shelfpick::train {

/// Pixel counts of one sample for class C.
struct CollapseCounts {
  std::int64_t tp = 0, fp = 0, fn = 0;
  /// Undefined (nullopt) when its denominator is 0: precision when nothing was predicted as C,
  /// recall when the ground truth has no C, IoU when both are empty.
  std::optional<double> precision() const;
  std::optional<double> recall() const;
  std::optional<double> iou() const;
};

/// Accumulates samples. Means are over the samples where the metric is defined; pooled values
/// use the summed pixel counts. Samples whose ground truth has no C are counted separately
/// (`empty_truth`), with how many of them got any predicted C (`empty_truth_false_alarms`).
class CollapseMetrics {
 public:
  /// `truth` and `predicted`: class ids (0 B, 1 E, 2 S, 3 C), `n` pixels each.
  void add(const std::uint8_t* truth, const std::uint8_t* predicted, std::int64_t n);

  std::int64_t samples() const { return samples_; }
  double mean_precision() const { return mean(precision_); }
  double mean_recall() const { return mean(recall_); }
  double mean_iou() const { return mean(iou_); }
  std::int64_t precision_samples() const { return precision_.n; }
  std::int64_t recall_samples() const { return recall_.n; }
  std::int64_t iou_samples() const { return iou_.n; }
  CollapseCounts pooled() const { return pooled_; }
  std::int64_t empty_truth() const { return empty_truth_; }
  std::int64_t empty_truth_false_alarms() const { return empty_truth_false_alarms_; }
  /// confusion()[t][p]: pixels of true class t predicted as p.
  const std::array<std::array<std::int64_t, 4>, 4>& confusion() const { return confusion_; }

  Json to_json() const;

 private:
  struct Mean {
    double sum = 0;
    std::int64_t n = 0;
    void add(std::optional<double> v) {
      if (v) sum += *v, ++n;
    }
  };
  static double mean(const Mean& m) { return m.n ? m.sum / m.n : 0.0; }
  std::int64_t samples_ = 0;
  Mean precision_, recall_, iou_;
  CollapseCounts pooled_;
  std::int64_t empty_truth_ = 0, empty_truth_false_alarms_ = 0;
  std::array<std::array<std::int64_t, 4>, 4> confusion_{};
};

}  // namespace shelfpick::train
