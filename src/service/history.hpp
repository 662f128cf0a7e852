// The service's memory of its last plans (issue 41): each with the inputs that made it, so that
// the page can list them, offer each as a zip (depth, camera, settings, plan JSON, pictures and
// the `shelfpick plan` command line that plans it again) and show that command line.
#pragma once

#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common/json_util.hpp"

namespace shelfpick::service {

/// One plan and what made it (every file as the bytes the zip holds).
struct PlanRecord {
  int id = 0;
  std::string time;        ///< UTC, ISO 8601
  std::string depth_name;  ///< "depth.png" or "depth.jpg"
  std::string depth;       ///< the uploaded depth image
  std::string camera;      ///< camera.json as sent
  std::string mask;        ///< mask.png as sent ("" = none)
  std::string settings;    ///< settings.json: the planner settings the plan used
  std::string plan;        ///< plan.json
  std::string summary;     ///< one line: the action or why there is none
  std::vector<std::pair<std::string, std::string>> pictures;  ///< name, PNG bytes
  /// `plan` options besides the files (--depth-range, --mode, --target, --target-pixel).
  std::vector<std::pair<std::string, std::string>> options;
  std::string model;  ///< the service's model file
};

/// `shelfpick plan` planning the record's files again as its zip names them.
std::string record_command(const PlanRecord& record);

/// The record as a zip archive (libzip, in memory): the depth image, camera.json,
/// settings.json, mask.png where sent, plan.json, pictures/NAME.png, command.txt.
std::string record_zip(const PlanRecord& record);

/// The last `capacity` records (0 = none kept), newest first; safe from any thread.
class PlanHistory {
 public:
  explicit PlanHistory(int capacity) : capacity_(capacity) {}
  /// Stores the record under the next id (returned; 0 when nothing is kept).
  int add(PlanRecord record);
  std::optional<PlanRecord> get(int id) const;
  /// [{id, time, summary, command, zip}], newest first.
  Json list() const;

 private:
  int capacity_ = 0;
  int next_id_ = 1;
  mutable std::mutex mutex_;
  std::deque<PlanRecord> records_;
};

}  // namespace shelfpick::service
