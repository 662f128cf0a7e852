// `shelfpick serve`: the planner as a warm HTTP/JSON service (cpp-httplib) for a robot that asks
// for one decision after another. The model is loaded and warmed once per worker; requests
// queue for a free worker up to a bound, beyond which they get 503.
//
//   POST /plan    multipart/form-data: depth (file: 16-bit PNG in mm, 8-bit PNG or JPEG with
//                 depth_range), camera (JSON text: intrinsics, optionally the pose), and
//                 optionally depth_range ("NEAR,FAR" mm), mask (file), mode (safest|target),
//                 target (segment id), target_pixel ("U,V"), settings (planner settings JSON,
//                 as plan --config, applied on top of the service's), pictures ("1": the plan's
//                 pictures as base64 PNG; also as the query, POST /plan?pictures=1).
//   GET /         the browser page (page.hpp): upload, plan, see the pictures and candidates,
//                 the estimated pile in 3D and each verified candidate's simulation replayed.
//   GET /three/three.min.js, /three/OrbitControls.js  three.js from Debian's libjs-three
//                 (three_dir), what the page's 3D view draws with; nothing comes from elsewhere.
//   GET /history  the last plans kept (history.hpp), newest first: id, time, summary, the
//                 `shelfpick plan` command line that plans one again from its zip;
//   GET /history/N/plan.zip  plan N with its inputs. A plan's reply names its N in the header
//                 X-Shelfpick-History.
//                 200: the plan JSON of docs/plan.schema.json (no safe action included);
//                 400: a bad request, {"error": "..."}; 413: larger than max_request_bytes;
//                 503: every worker busy and the queue full.
//   GET /health   {"status": "ok"}
//   GET /info     model, precision, workers, queue, the planner settings.
#pragma once

#include <atomic>
#include <memory>
#include <string>

#include "model/precision.hpp"
#include "planner/planner.hpp"

namespace shelfpick::service {

struct ServiceConfig {
  std::string host = "127.0.0.1";
  int port = 8080;  ///< 0: any free port (Service::port() says which)
  std::string model;
  std::string device = "cpu";
  model::Precision precision = model::Precision::fp32;
  std::string precision_reason;  ///< for /info
  int workers = 1;               ///< planners, each with its own copy of the network
  int queue = 8;                 ///< requests that may wait for a worker
  std::size_t max_request_bytes = 64u << 20;
  /// The last plans kept with their inputs (GET /history, /history/N/plan.zip; 0 = none).
  /// Memory: at most history x (a request, max_request_bytes, plus its pictures).
  int history = 20;
  planner::PlannerConfig planner;  ///< the defaults; a request's settings apply on top of them
  /// The longest a plan's verification may take (ms; serve --max-verify-ms): a request's
  /// verify deadline_ms is capped by it (0 or larger in a request: this), so that no request
  /// keeps a worker busy for long whatever it asks.
  double max_verify_ms = 2000;
  /// Where Debian's libjs-three is (build/three.min.js, examples/js/controls/OrbitControls.js):
  /// the page's 3D view. Missing files: the page says so and shows the rest.
  std::string three_dir = "/usr/share/javascript/three";
  void validate() const;
};

class Service {
 public:
  /// Loads and warms the model (one plan per worker on a rendered pile). Throws Error.
  explicit Service(ServiceConfig config);
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  /// Binds (throws Error if it cannot) and serves until stop(); returns then.
  void run();
  /// Binds now; run() then serves on it. Returns the port.
  int bind();
  /// Stops accepting, finishes the requests being served, makes run() return. Any thread.
  void stop();
  int port() const { return port_; }
  bool ready() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
};

/// Limits glibc to 2 malloc arenas for this process (mallopt M_ARENA_MAX). Each of the HTTP
/// threads that plans would otherwise grow an arena of its own: measured with
/// shelfpick_bench_serve, resident memory rose from 455 to 789 MB over 250 requests with the
/// default, and from 454 to 492 MB with 2 arenas. Call it before the service starts.
void use_few_malloc_arenas();

/// Base64 (RFC 4648, with padding).
std::string base64(const std::string& bytes);

}  // namespace shelfpick::service
