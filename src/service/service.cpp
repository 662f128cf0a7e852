#include "service/service.hpp"

#include "service/history.hpp"
#include "service/page.hpp"

#include <httplib.h>
#include <malloc.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <ctime>
#include <mutex>
#include <vector>

#include "camera/camera.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "perception/input.hpp"
#include "planner/plan_config.hpp"
#include "planner/report.hpp"

namespace shelfpick::service {

namespace {

void reply(httplib::Response& res, int status, const Json& body) {
  res.status = status;
  res.set_content(body.dump(2) + "\n", "application/json");
}

void reply_error(httplib::Response& res, int status, const std::string& message) {
  reply(res, status, Json{{"error", message}});
}

/// A text field of the multipart form ("" when absent).
std::string field(const httplib::Request& req, const std::string& key) {
  return req.has_file(key) ? req.get_file_value(key).content : std::string();
}

}  // namespace

void ServiceConfig::validate() const {
  if (workers < 1) throw Error("serve: --workers must be >= 1, got " + std::to_string(workers));
  if (queue < 0) throw Error("serve: --queue must be >= 0, got " + std::to_string(queue));
  if (port < 0 || port > 65535) throw Error("serve: --port must be in 0..65535");
  if (max_request_bytes < 1024) throw Error("serve: --max-request-mb is too small");
  if (history < 0 || history > 1000)
    throw Error("serve: --history must be in 0..1000, got " + std::to_string(history));
  planner.validate("serve");
}

namespace {
/// One line of a plan JSON: the action, or why there is none.
std::string plan_summary(const Json& j) {
  if (j.value("status", "") != "action" || !j.contains("action"))
    return "no safe action: " + j.value("no_action_reason", j.value("status", std::string()));
  const Json& a = j["action"];
  std::string s = "extract " + std::to_string(a["extract"].get<int>());
  s +=
      a["support"].is_null() ? ", no support" : ", hold " + std::to_string(a["support"].get<int>());
  return s;
}
}  // namespace

struct Service::Impl {
  ServiceConfig cfg;
  std::vector<std::unique_ptr<planner::Planner>> planners;
  std::mutex mutex;
  std::condition_variable freed;
  std::vector<int> idle;  ///< planners not in use
  std::atomic<int> in_flight{0};
  std::atomic<bool> ready{false};
  httplib::Server server;
  std::unique_ptr<PlanHistory> history;

  void handle_plan(const httplib::Request& req, httplib::Response& res);
  Json info() const;
};

Json Service::Impl::info() const {
  return {{"service", "shelfpick"},
          {"model", cfg.model},
          {"device", cfg.device},
          {"precision", model::to_string(cfg.precision)},
          {"precision_reason", cfg.precision_reason},
          {"workers", cfg.workers},
          {"queue", cfg.queue},
          {"max_request_bytes", cfg.max_request_bytes},
          {"settings", planner::to_json(cfg.planner)}};
}

void Service::Impl::handle_plan(const httplib::Request& req, httplib::Response& res) {
  // Admission: at most workers + queue requests at once; the rest are told to come back.
  const int mine = ++in_flight;
  struct Leave {
    std::atomic<int>& n;
    ~Leave() { --n; }
  } leave{in_flight};
  if (mine > cfg.workers + cfg.queue) {
    reply_error(res, 503,
                "busy: " + std::to_string(cfg.workers) + " workers and a queue of " +
                    std::to_string(cfg.queue) + " are taken; retry later");
    return;
  }
  try {
    if (!req.is_multipart_form_data())
      throw Error("POST /plan takes multipart/form-data (depth, camera, ...)");
    if (!req.has_file("depth")) throw Error("depth: missing (the depth image file)");
    if (!req.has_file("camera")) throw Error("camera: missing (the camera JSON)");
    planner::PlannerConfig pc = cfg.planner;
    const std::string settings = field(req, "settings");
    if (!settings.empty()) {
      Json j;
      try {
        j = Json::parse(settings);
      } catch (const Json::parse_error& e) {
        throw Error(std::string("settings: not valid JSON: ") + e.what());
      }
      pc = planner::planner_config_from_json(j, "settings", cfg.planner);
    }
    if (cfg.max_verify_ms > 0 &&
        (pc.verify.deadline_ms <= 0 || pc.verify.deadline_ms > cfg.max_verify_ms))
      pc.verify.deadline_ms = cfg.max_verify_ms;
    const std::string mode = field(req, "mode");
    if (!mode.empty() && mode != "safest" && mode != "target")
      throw Error("mode: must be safest or target, got '" + mode + "'");
    if (!mode.empty()) pc.mode = mode == "target" ? planner::Mode::kTarget : planner::Mode::kSafest;
    const std::string target = field(req, "target");
    if (!target.empty()) {
      try {
        std::size_t end = 0;
        pc.target = std::stoi(target, &end);
        if (end != target.size()) throw std::invalid_argument(target);
      } catch (const std::exception&) {
        throw Error("target: must be a segment id (integer), got '" + target + "'");
      }
    }
    const std::string pixel = field(req, "target_pixel");
    if (!pixel.empty()) pc.target_pixel = perception::parse_pixel(pixel, "target_pixel");
    planner::PlanInput in;
    Json camera;
    try {
      camera = Json::parse(field(req, "camera"));
    } catch (const Json::parse_error& e) {
      throw Error(std::string("camera: not valid JSON: ") + e.what());
    }
    in.camera = perception::camera_from_json_value(camera, "camera", &in.pose_known);
    std::optional<perception::DepthRange> range;
    const std::string range_text = field(req, "depth_range");
    if (!range_text.empty()) {
      range = perception::parse_depth_range(range_text, "depth_range");
      pc.segmenter = perception::settings_for_8bit(pc.segmenter, *range);
    }
    in.depth = perception::decode_depth(req.get_file_value("depth").content, range,
                                        in.camera.intrinsics, "depth");
    if (req.has_file("mask"))
      in.instance = perception::decode_instance_mask(req.get_file_value("mask").content,
                                                     in.depth.size(), "mask");
    pc.validate("request");
    // As a form field, or in the query (POST /plan?pictures=1). "page": every picture but the
    // candidates grid, which the page draws itself from the regions (what the page asks).
    const std::string wanted =
        req.has_param("pictures") ? req.get_param_value("pictures") : field(req, "pictures");
    if (!wanted.empty() && wanted != "0" && wanted != "false" && wanted != "1" &&
        wanted != "true" && wanted != "page")
      throw Error("pictures: expected 1 (all), page (all but the candidates grid) or 0, got '" +
                  wanted + "'");
    const bool pictures = wanted == "1" || wanted == "true" || wanted == "page";
    pc.keep_probabilities = pictures;
    // POST /plan?replay=1 (or a form field): each verified candidate's simulation on each
    // hypothesis, sampled at 30 Hz, in the reply (the page's 3D view plays them).
    const std::string replay =
        req.has_param("replay") ? req.get_param_value("replay") : field(req, "replay");
    if (!replay.empty() && replay != "0" && replay != "1" && replay != "false" && replay != "true")
      throw Error("replay: expected 1 or 0, got '" + replay + "'");
    if (replay == "1" || replay == "true") pc.verify.extraction.record_hz = planner::kReplayHz;
    // A free worker (the queue is bounded above).
    int w = -1;
    {
      std::unique_lock<std::mutex> lock(mutex);
      freed.wait(lock, [&] { return !idle.empty(); });
      w = idle.back();
      idle.pop_back();
    }
    struct Return {
      Impl& s;
      int w;
      ~Return() {
        {
          std::lock_guard<std::mutex> lock(s.mutex);
          s.idle.push_back(w);
        }
        s.freed.notify_one();
      }
    } give_back{*this, w};
    const planner::Plan plan = planners[w]->plan(in, pc);
    Json j = planner::plan_to_json(plan, in, pc, {cfg.model, true});
    // The history's plan.json: the reply without its pictures (those go into the zip as PNG).
    const std::string plan_text = cfg.history > 0 ? j.dump(2) + "\n" : std::string();
    std::vector<std::pair<std::string, std::string>> pngs;  // name, PNG bytes
    if (pictures) {
      const planner::PlanPainter painter(plan, in, pc.threshold);
      Json pics = Json::object();
      for (const auto& [name, image] : painter.all(wanted != "page")) {
        pngs.emplace_back(name, encode_image(name, image));
        pics[name] = base64(pngs.back().second);
      }
      j["pictures"] = pics;
      // What the page draws any clicked candidate from: the masks, and the depth's grey view.
      Json regions = painter.regions();
      regions["depth_grey_png"] = base64(encode_image("depth_grey.png", painter.depth_grey()));
      j["regions"] = std::move(regions);
      j["cloud"] = painter.cloud();  // the page's 3D view: the points in the shelf frame
    }
    if (cfg.history > 0) {  // kept with its inputs: the page lists it, GET /history/N/plan.zip
      PlanRecord r;
      const auto now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
      char stamp[32];
      std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
      r.time = stamp;
      r.depth = req.get_file_value("depth").content;
      r.depth_name = r.depth.rfind("\xFF\xD8", 0) == 0  ? "depth.jpg"
                     : r.depth.rfind("\x89PNG", 0) == 0 ? "depth.png"
                                                        : "depth.tif";
      r.camera = field(req, "camera");
      r.mask = field(req, "mask");
      r.settings = planner::to_json(pc).dump(2) + "\n";
      r.plan = plan_text;
      r.summary = plan_summary(j);
      r.pictures = std::move(pngs);
      for (const auto& [key, option] :
           {std::pair{"depth_range", "--depth-range"}, std::pair{"mode", "--mode"},
            std::pair{"target", "--target"}, std::pair{"target_pixel", "--target-pixel"}})
        if (!field(req, key).empty()) r.options.emplace_back(option, field(req, key));
      if (pc.verify.extraction.record_hz > 0) {
        char hz[32];
        std::snprintf(hz, sizeof hz, "%g", pc.verify.extraction.record_hz);
        r.options.emplace_back("--replay", hz);
      }
      r.model = cfg.model;
      res.set_header("X-Shelfpick-History", std::to_string(history->add(std::move(r))));
    }
    reply(res, 200, j);
  } catch (const Error& e) {
    reply_error(res, 400, e.what());
  } catch (const std::exception& e) {
    spdlog::error("serve: POST /plan failed: {}", e.what());
    reply_error(res, 500, std::string("internal error: ") + e.what());
  }
}

Service::Service(ServiceConfig config) : impl_(std::make_unique<Impl>()) {
  config.validate();
  impl_->cfg = std::move(config);
  Impl& s = *impl_;
  const ServiceConfig& c = s.cfg;
  for (int w = 0; w < c.workers; ++w) {
    s.planners.push_back(planner::warm_planner(c.model, c.device, c.precision, c.planner));
    s.idle.push_back(w);
  }
  s.server.set_payload_max_length(c.max_request_bytes);
  const int threads = c.workers + c.queue + 2;  // room to accept, and to refuse with 503
  s.server.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  s.server.Get("/", [](const httplib::Request&, httplib::Response& res) {
    res.set_content(page_html(), "text/html; charset=utf-8");
  });
  // three.js for the page's 3D view, from the Debian package, read once (about 600 kB).
  for (const auto& [route, file] :
       {std::pair{"/three/three.min.js", "build/three.min.js"},
        std::pair{"/three/OrbitControls.js", "examples/js/controls/OrbitControls.js"}}) {
    const std::string path = c.three_dir + "/" + file;
    std::string text;
    try {
      text = read_file(path);
    } catch (const Error&) {
      spdlog::warn("serve: {} is missing (install libjs-three): the page has no 3D view", path);
    }
    s.server.Get(route, [text, path](const httplib::Request&, httplib::Response& res) {
      if (text.empty())
        reply_error(res, 404, "three.js: " + path + " is missing (install libjs-three)");
      else
        res.set_content(text, "text/javascript; charset=utf-8");
    });
  }
  s.history = std::make_unique<PlanHistory>(c.history);
  s.server.Get("/history", [&s](const httplib::Request&, httplib::Response& res) {
    reply(res, 200, Json{{"kept", s.cfg.history}, {"plans", s.history->list()}});
  });
  s.server.Get(
      R"(/history/(\d+)/plan\.zip)", [&s](const httplib::Request& req, httplib::Response& res) {
        const std::optional<PlanRecord> r = s.history->get(std::atoi(req.matches[1].str().c_str()));
        if (!r) {
          reply_error(res, 404,
                      "history: no plan " + req.matches[1].str() + " (the service keeps the last " +
                          std::to_string(s.cfg.history) + ")");
          return;
        }
        try {
          res.set_content(record_zip(*r), "application/zip");
          res.set_header("Content-Disposition",
                         "attachment; filename=\"plan-" + std::to_string(r->id) + ".zip\"");
        } catch (const Error& e) {
          reply_error(res, 500, e.what());
        }
      });
  s.server.Get("/health", [](const httplib::Request&, httplib::Response& res) {
    reply(res, 200, Json{{"status", "ok"}});
  });
  s.server.Get("/info", [&s](const httplib::Request&, httplib::Response& res) {
    reply(res, 200, s.info());
  });
  s.server.Post("/plan", [&s](const httplib::Request& req, httplib::Response& res) {
    s.handle_plan(req, res);
  });
  s.server.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // a handler's own reply
    const std::string what = res.status == 413 ? "request too large"
                             : res.status == 404
                                 ? "no such endpoint: " + req.method + " " + req.path +
                                       " (GET /, POST /plan, GET /history, GET /health, GET /info)"
                                 : "bad request";
    reply_error(res, res.status, what);
  });
}

Service::~Service() { stop(); }

int Service::bind() {
  Impl& s = *impl_;
  if (s.cfg.port == 0) {
    port_ = s.server.bind_to_any_port(s.cfg.host);
  } else {
    port_ = s.server.bind_to_port(s.cfg.host, s.cfg.port) ? s.cfg.port : -1;
  }
  if (port_ < 0)
    throw Error("serve: cannot listen on " + s.cfg.host + ":" + std::to_string(s.cfg.port));
  return port_;
}

void Service::run() {
  if (port_ <= 0) bind();
  impl_->ready = true;
  impl_->server.listen_after_bind();
  impl_->ready = false;
}

void Service::stop() {
  if (impl_) impl_->server.stop();
}

bool Service::ready() const { return impl_->ready && impl_->server.is_running(); }

void use_few_malloc_arenas() { mallopt(M_ARENA_MAX, 2); }

std::string base64(const std::string& bytes) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned n = (static_cast<unsigned char>(bytes[i]) << 16) |
                       (static_cast<unsigned char>(bytes[i + 1]) << 8) |
                       static_cast<unsigned char>(bytes[i + 2]);
    out += kAlphabet[(n >> 18) & 63], out += kAlphabet[(n >> 12) & 63];
    out += kAlphabet[(n >> 6) & 63], out += kAlphabet[n & 63];
  }
  if (i < bytes.size()) {
    unsigned n = static_cast<unsigned char>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) n |= static_cast<unsigned char>(bytes[i + 1]) << 8;
    out += kAlphabet[(n >> 18) & 63], out += kAlphabet[(n >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(n >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

}  // namespace shelfpick::service
