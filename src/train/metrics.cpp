#include "train/metrics.hpp"

#include "common/error.hpp"

namespace shelfpick::train {

namespace {
constexpr std::uint8_t kC = 3;
std::optional<double> ratio(std::int64_t num, std::int64_t den) {
  if (den == 0) return std::nullopt;
  return static_cast<double>(num) / static_cast<double>(den);
}
Json optional_json(std::optional<double> v) { return v ? Json(*v) : Json(nullptr); }
}  // namespace

std::optional<double> CollapseCounts::precision() const { return ratio(tp, tp + fp); }
std::optional<double> CollapseCounts::recall() const { return ratio(tp, tp + fn); }
std::optional<double> CollapseCounts::iou() const { return ratio(tp, tp + fp + fn); }

void CollapseMetrics::add(const std::uint8_t* truth, const std::uint8_t* predicted,
                          std::int64_t n) {
  CollapseCounts c;
  for (std::int64_t i = 0; i < n; ++i) {
    const std::uint8_t t = truth[i], p = predicted[i];
    if (t > 3 || p > 3) throw Error("metrics: class id out of range");
    ++confusion_[t][p];
    c.tp += (t == kC) & (p == kC);
    c.fp += (t != kC) & (p == kC);
    c.fn += (t == kC) & (p != kC);
  }
  ++samples_;
  precision_.add(c.precision());
  recall_.add(c.recall());
  iou_.add(c.iou());
  pooled_.tp += c.tp, pooled_.fp += c.fp, pooled_.fn += c.fn;
  if (c.tp + c.fn == 0) {
    ++empty_truth_;
    if (c.fp > 0) ++empty_truth_false_alarms_;
  }
}

Json CollapseMetrics::to_json() const {
  Json confusion = Json::array();
  for (const auto& row : confusion_) confusion.push_back(row);
  return {{"samples", samples_},
          {"mean",
           {{"precision", mean_precision()},
            {"recall", mean_recall()},
            {"iou", mean_iou()},
            {"precision_samples", precision_.n},
            {"recall_samples", recall_.n},
            {"iou_samples", iou_.n}}},
          {"pooled",
           {{"precision", optional_json(pooled_.precision())},
            {"recall", optional_json(pooled_.recall())},
            {"iou", optional_json(pooled_.iou())}}},
          {"empty_truth_samples", empty_truth_},
          {"empty_truth_false_alarms", empty_truth_false_alarms_},
          {"confusion", confusion},
          {"classes", {"B", "E", "S", "C"}}};
}

}  // namespace shelfpick::train
