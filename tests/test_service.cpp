// `shelfpick serve` on loopback (issue 19): good, bad and concurrent requests against one
// in-process service, and the executable itself started, asked and stopped with SIGTERM. The
// service's plan must be the library's plan of the same input (same model, same settings).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zip.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "camera/camera.hpp"
#include "common/atomic_file.hpp"
#include "common/json_util.hpp"
#include "planner/plan_config.hpp"
#include "planner/planner.hpp"
#include "scene/object_set.hpp"
#include "service/service.hpp"
#include "sim/pile.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {

namespace fs = std::filesystem;

const std::string kModel = std::string(SHELFPICK_SOURCE_DIR) + "/models/default";

/// Three boxes side by side on the floor, apart, and a shallower one on the middle box (its front
/// 2 cm behind the lower front): four objects.
Observation four_boxes() {
  Scene s;
  s.objects = {{"box", {0.07, 0.1, 0.06}, {{-0.09, 0.15, 0.03}, Quat{}}},
               {"box", {0.07, 0.1, 0.06}, {{0.0, 0.15, 0.03}, Quat{}}},
               {"box", {0.07, 0.1, 0.06}, {{0.09, 0.15, 0.03}, Quat{}}},
               {"box", {0.07, 0.08, 0.05}, {{0.0, 0.16, 0.085}, Quat{}}}};
  return render(s, CameraConfig{});
}

std::string png(const cv::Mat& image) {
  std::vector<uchar> bytes;
  cv::imencode(".png", image, bytes);
  return {bytes.begin(), bytes.end()};
}

std::string camera_json(const CameraConfig& c) { return to_json(c).dump(); }

httplib::MultipartFormDataItems form(const std::string& depth, const std::string& camera) {
  return {{"depth", depth, "depth.png", "image/png"}, {"camera", camera, "", ""}};
}

struct Running {
  service::Service service;
  std::thread thread;
  explicit Running(service::ServiceConfig c) : service(std::move(c)) {
    service.bind();
    thread = std::thread([this] { service.run(); });
    for (int i = 0; i < 500 && !service.ready(); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ~Running() {
    service.stop();
    thread.join();
  }
};

/// The reply `body` is valid under docs/plan.schema.json (written to `name` for the check).
void expect_schema_valid(const std::string& body, const std::string& name) {
  const fs::path f = test::work_dir("service") / name;
  std::ofstream(f) << body;
  EXPECT_EQ(std::system(("/usr/bin/python3 -m jsonschema -i " + f.string() + " " +
                         SHELFPICK_SOURCE_DIR + "/docs/plan.schema.json")
                            .c_str()),
            0)
      << name;
}

TEST(Service, GoodBadAndConcurrentRequests) {
  service::ServiceConfig c;
  c.port = 0;
  c.model = kModel;
  c.workers = 1;
  c.queue = 1;
  c.max_request_bytes = 2u << 20;
  c.planner.max_risk = 0.9;  // not the default: a request's settings apply on top of it
  c.history = 2;
  Running r(c);
  ASSERT_TRUE(r.service.ready());
  httplib::Client cli("127.0.0.1", r.service.port());
  cli.set_read_timeout(120, 0);

  auto health = cli.Get("/health");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  auto info = cli.Get("/info");
  ASSERT_TRUE(info);
  EXPECT_EQ(info->status, 200);
  EXPECT_EQ(Json::parse(info->body)["workers"], 1);

  // A good request: the plan of the library itself, for the same input.
  const Observation o = four_boxes();
  const std::string depth = png(o.depth), camera = camera_json(CameraConfig{});
  auto res = cli.Post("/plan", form(depth, camera));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const Json j = Json::parse(res->body);
  EXPECT_EQ(j["format"], "shelfpick-plan");
  EXPECT_EQ(j["segments"].size(), 4u);  // four separate boxes
  planner::PlannerConfig pc;
  pc.keep_probabilities = false;
  const planner::Planner direct(planner::network_scorer(kModel), pc);
  planner::PlanInput in;
  in.depth = o.depth;
  const planner::Plan p = direct.plan(in);
  ASSERT_TRUE(p.chosen_candidate());
  ASSERT_EQ(j["status"], "action");
  EXPECT_EQ(j["action"]["extract"], p.chosen_candidate()->pair.extract);
  EXPECT_NEAR(j["action"]["risk"].get<double>(), p.chosen_candidate()->risk, 1e-6);
  expect_schema_valid(res->body, "plan.json");  // the schema of plan --out
  // Pictures on request, as base64 PNG.
  auto items = form(depth, camera);
  items.push_back({"pictures", "1", "", ""});
  items.push_back({"mode", "target", "", ""});
  items.push_back({"target", "0", "", ""});
  res = cli.Post("/plan", items);
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const Json jp = Json::parse(res->body);
  EXPECT_EQ(jp["target"], 0);
  EXPECT_EQ(jp["pictures"].count("chosen.png"), 1u);
  EXPECT_EQ(jp["pictures"]["chosen.png"].get<std::string>().rfind("iVBORw0KGgo", 0), 0u);
  // ... the same asked in the query (issue 41: what the page asks), and none without asking.
  res = cli.Post("/plan?pictures=1", form(depth, camera));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(Json::parse(res->body)["pictures"]["segmentation.png"].get<std::string>().rfind(
                "iVBORw0KGgo", 0),
            0u);
  EXPECT_EQ(Json::parse(res->body)["pictures"].count("candidates.png"), 1u);
  // "page": the same but the grid (the page draws its candidates from the regions).
  res = cli.Post("/plan?pictures=page", form(depth, camera));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const Json jpage = Json::parse(res->body);
  EXPECT_EQ(jpage["pictures"].count("chosen.png"), 1u);
  EXPECT_EQ(jpage["pictures"].count("candidates.png"), 0u);
  EXPECT_EQ(jpage["regions"]["candidates"].size(), jpage["candidates"].size());
  // ?replay=1: each verified candidate's simulation on each usable hypothesis, sampled at
  // 30 Hz, each frame holding every box of that hypothesis; schema-valid; nothing without it.
  auto with_verify = form(depth, camera);  // this service's planner does not verify by default
  with_verify.push_back({"settings", R"({"verify": {"candidates": 2, "hypotheses": 2}})", "", ""});
  res = cli.Post("/plan?replay=1", with_verify);
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  {
    const Json jr = Json::parse(res->body);
    ASSERT_TRUE(jr.contains("picture") && jr.contains("verification")) << res->body;
    int replays = 0;
    for (const Json& c : jr["candidates"]) {
      if (!c.contains("sim_risk")) {
        EXPECT_FALSE(c.contains("replay"));
        continue;
      }
      if (!c.contains("replay")) continue;  // (no hypothesis simulated: unreachable, blocked)
      // One per hypothesis simulated.
      EXPECT_LE(c["replay"].size(), jr["verification"]["hypotheses_usable"].get<std::size_t>());
      for (const Json& r : c["replay"]) {
        EXPECT_EQ(r["hz"], 30);
        const Json& objects = jr["picture"]["hypotheses"][r["hypothesis"].get<int>()]["objects"];
        ASSERT_GE(r["frames"].size(), 2u);
        for (const Json& f : r["frames"]) EXPECT_EQ(f.size(), objects.size());
        ++replays;
      }
    }
    EXPECT_GT(replays, 0);
    std::printf("?replay=1: %d replays, %zu bytes of reply\n", replays, res->body.size());
    expect_schema_valid(res->body, "plan_replay.json");
  }
  res = cli.Post("/plan?replay=2", form(depth, camera));
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(Json::parse(res->body)["error"], "replay: expected 1 or 0, got '2'");
  res = cli.Post("/plan?pictures=yes", form(depth, camera));
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(Json::parse(res->body)["error"],
            "pictures: expected 1 (all), page (all but the candidates grid) or 0, got 'yes'");
  res = cli.Post("/plan", form(depth, camera));
  ASSERT_TRUE(res);
  EXPECT_EQ(Json::parse(res->body).count("pictures"), 0u);
  EXPECT_EQ(Json::parse(res->body).count("regions"), 0u);
  // The page at / (issue 41): whole, HTML, asking only its own service, loading nothing from
  // anywhere else (it must work offline: no http(s) URL in it at all).
  auto page = cli.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_EQ(page->get_header_value("Content-Type").rfind("text/html", 0), 0u);
  EXPECT_NE(page->body.find("<form id=\"plan-form\">"), std::string::npos);
  EXPECT_NE(page->body.find("fetch(\"/plan?pictures=page\" + ("), std::string::npos);
  EXPECT_NE(page->body.find("</html>"), std::string::npos);
  EXPECT_EQ(page->body.find("http://"), std::string::npos);
  EXPECT_EQ(page->body.find("https://"), std::string::npos);
  // ... but for three.js, which the service itself serves from Debian's libjs-three.
  auto three = cli.Get("/three/three.min.js");
  ASSERT_TRUE(three);
  EXPECT_EQ(three->status, 200);
  EXPECT_EQ(three->get_header_value("Content-Type").rfind("text/javascript", 0), 0u);
  EXPECT_NE(three->body.find("REVISION"), std::string::npos);
  // A request's settings change what they name and keep the service's other settings.
  items = form(depth, camera);
  items.push_back({"settings", "{\"threshold\": 0.3}", "", ""});
  res = cli.Post("/plan", items);
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_DOUBLE_EQ(Json::parse(res->body)["threshold"].get<double>(), 0.3);
  EXPECT_DOUBLE_EQ(Json::parse(res->body)["max_risk"].get<double>(), 0.9);

  // Bad requests: 4xx with a message naming the input, and the service keeps serving.
  auto bad = [&](const httplib::MultipartFormDataItems& f, int status, const std::string& says) {
    auto b = cli.Post("/plan", f);
    ASSERT_TRUE(b);
    EXPECT_EQ(b->status, status) << says << ": " << b->body;
    EXPECT_NE(b->body.find(says), std::string::npos) << b->body;
  };
  bad({{"camera", camera, "", ""}}, 400, "depth: missing");
  bad({{"depth", depth, "d.png", ""}}, 400, "camera: missing");
  bad(form("not a png", camera), 400, "depth");
  bad(form(depth, "{\"width\": 640"), 400, "camera: not valid JSON");
  CameraConfig wrong;
  wrong.intrinsics = {640, 480, 500, 500, 319.5, 239.5};
  bad(form(depth, camera_json(wrong)), 400, "depth");
  auto typo = form(depth, camera);
  typo.push_back({"settings", "{\"thresold\": 0.3}", "", ""});
  bad(typo, 400, "thresold");
  auto mode = form(depth, camera);
  mode.push_back({"mode", "fastest", "", ""});
  bad(mode, 400, "mode");
  bad(form(std::string(3u << 20, 'x'), camera), 413, "too large");
  auto text = cli.Post("/plan", "{}", "application/json");
  ASSERT_TRUE(text);
  EXPECT_EQ(text->status, 400);
  auto nowhere = cli.Get("/nowhere");
  ASSERT_TRUE(nowhere);
  EXPECT_EQ(nowhere->status, 404);

  // Concurrent clients: every answer is a plan or "busy" (one worker, one queued), never an
  // error; at least one plan each round.
  std::atomic<int> ok{0}, busy{0}, other{0};
  std::vector<std::thread> clients;
  for (int t = 0; t < 4; ++t)
    clients.emplace_back([&] {
      httplib::Client c2("127.0.0.1", r.service.port());
      c2.set_read_timeout(120, 0);
      for (int i = 0; i < 3; ++i) {
        auto a = c2.Post("/plan", form(depth, camera));
        if (a && a->status == 200)
          ++ok;
        else if (a && a->status == 503)
          ++busy;
        else
          ++other;
      }
    });
  for (auto& t : clients) t.join();
  EXPECT_EQ(other, 0);
  EXPECT_GE(ok, 3);
  EXPECT_EQ(ok + busy, 12);
  health = cli.Get("/health");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  // The history keeps the last 2 plans of the many made, newest first; others are gone.
  auto history = cli.Get("/history");
  ASSERT_TRUE(history);
  const Json h = Json::parse(history->body);
  EXPECT_EQ(h["kept"], 2);
  ASSERT_EQ(h["plans"].size(), 2u);
  EXPECT_GT(h["plans"][0]["id"].get<int>(), h["plans"][1]["id"].get<int>());
  auto gone = cli.Get("/history/1/plan.zip");
  ASSERT_TRUE(gone);
  EXPECT_EQ(gone->status, 404);
  EXPECT_NE(gone->body.find("history: no plan 1"), std::string::npos) << gone->body;
}

// Without libjs-three where --three-dir points, the service still serves (the page, plans);
// the 3D view's files answer 404 with the path that is missing.
TEST(Service, WithoutThreeJsTheViewsFilesAre404NamingThePath) {
  service::ServiceConfig c;
  c.port = 0;
  c.model = kModel;
  c.three_dir = "/nonexistent/three";
  Running r(c);
  ASSERT_TRUE(r.service.ready());
  httplib::Client cli("127.0.0.1", r.service.port());
  auto three = cli.Get("/three/OrbitControls.js");
  ASSERT_TRUE(three);
  EXPECT_EQ(three->status, 404);
  EXPECT_EQ(Json::parse(three->body)["error"],
            "three.js: /nonexistent/three/examples/js/controls/OrbitControls.js is missing "
            "(install libjs-three)");
  auto page = cli.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
}

/// Debian's headless Chromium driven over the DevTools protocol on a pipe
/// (--remote-debugging-pipe: the browser reads commands on fd 3 and answers on fd 4, each
/// message JSON ended by a NUL), so the test needs no WebSocket client. Killed on destruction.
class Chromium {
 public:
  explicit Chromium(const fs::path& profile) {
    int in[2], out[2];
    if (pipe(in) != 0 || pipe(out) != 0) return;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(in[0], 3), dup2(out[1], 4);
      const int null = open("/dev/null", O_WRONLY);
      dup2(null, 1), dup2(null, 2);
      const std::string dir = "--user-data-dir=" + profile.string();
      execlp("chromium", "chromium", "--headless=new", "--no-sandbox", "--disable-gpu",
             "--no-first-run", "--disable-dev-shm-usage", "--window-size=1280,1600",
             "--enable-unsafe-swiftshader",  // WebGL in software (the page's 3D view)
             "--remote-debugging-pipe", dir.c_str(), "about:blank", static_cast<char*>(nullptr));
      _exit(127);
    }
    close(in[0]), close(out[1]);
    to_ = in[1], from_ = out[0];
  }
  ~Chromium() {
    if (to_ >= 0) close(to_);
    if (from_ >= 0) close(from_);
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  Chromium(const Chromium&) = delete;
  Chromium& operator=(const Chromium&) = delete;
  bool started() const { return pid_ > 0 && to_ >= 0; }

  /// Sends a command (in `session` where given) and returns its answer's "result"; throws on
  /// an error answer, a closed pipe or `timeout_s` without the answer.
  Json call(const std::string& method, const Json& params = Json::object(),
            const std::string& session = "", double timeout_s = 60) {
    Json msg = {{"id", ++id_}, {"method", method}, {"params", params}};
    if (!session.empty()) msg["sessionId"] = session;
    const std::string text = msg.dump() + std::string(1, '\0');
    if (write(to_, text.data(), text.size()) != static_cast<ssize_t>(text.size()))
      throw std::runtime_error("chromium: cannot write " + method);
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    for (;;) {
      const std::size_t end = buffer_.find('\0');
      if (end != std::string::npos) {
        const Json j = Json::parse(buffer_.substr(0, end));
        buffer_.erase(0, end + 1);
        if (j.contains("method")) events_.push_back(j);  // an event (Network.enable's)
        if (j.value("id", -1) != id_) continue;          // an event, or another answer
        if (j.contains("error")) throw std::runtime_error(method + ": " + j["error"].dump());
        return j["result"];
      }
      const int ms = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                          until - std::chrono::steady_clock::now())
                                          .count());
      if (ms <= 0) throw std::runtime_error("chromium: no answer to " + method);
      pollfd p{from_, POLLIN, 0};
      if (poll(&p, 1, ms) <= 0) continue;
      char chunk[65536];
      const ssize_t n = read(from_, chunk, sizeof chunk);
      if (n <= 0) throw std::runtime_error("chromium: the pipe closed (" + method + ")");
      buffer_.append(chunk, static_cast<std::size_t>(n));
    }
  }
  /// A page's JavaScript expression, awaited; its value (JSON-serialisable).
  /// The events the browser sent so far (those that came before the answers awaited).
  const std::vector<Json>& events() const { return events_; }
  Json evaluate(const std::string& session, const std::string& expression) {
    const Json r =
        call("Runtime.evaluate",
             {{"expression", expression}, {"awaitPromise", true}, {"returnByValue", true}}, session,
             120);
    if (r.contains("exceptionDetails")) throw std::runtime_error(r["exceptionDetails"].dump());
    return r["result"].value("value", Json());
  }

 private:
  pid_t pid_ = -1;
  int to_ = -1, from_ = -1, id_ = 0;
  std::string buffer_;
  std::vector<Json> events_;
};

/// What the page shows once a plan or an error is in (polled until the button is free again).
const char* const kPageState = R"JS((async () => {
  const $ = (id) => document.getElementById(id);
  for (let i = 0; i < 1200 && $("submit").disabled; i++) await new Promise(r => setTimeout(r, 100));
  return {summary: $("summary").textContent, error: $("error").textContent,
          rows: document.querySelectorAll("#candidates tbody tr").length,
          chosen: document.querySelectorAll("#candidates tr.chosen").length,
          pictures: [...document.querySelectorAll("#pictures img")].map(i => i.alt),
          thumbs: document.querySelectorAll("#candidate-grid canvas").length,
          command: $("command").textContent, busy: $("submit").disabled};
})())JS";

/// Clicks the table row of candidate `rank` and reads back what the page drew: the candidate
/// view's rank, its caption, the rows marked selected, and the pixels of the canvas in the
/// predicted C region's tint (red: R - G > 100 with G = B; E's green and S's blue fail it), per
/// image pixel (the canvas is drawn at twice the image's size).
std::string click_script(int rank) {
  std::string js = R"JS((async () => {
  const $ = (id) => document.getElementById(id);
  document.querySelector('#candidates tbody tr[data-rank="@RANK@"]').click();
  const canvas = $("candidate-canvas");
  for (let i = 0; i < 200 && canvas.dataset.rank !== "@RANK@"; i++) await new Promise(r => setTimeout(r, 50));
  const d = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
  let red = 0;
  for (let i = 0; i < d.length; i += 4)
    if (d[i] - d[i + 1] > 100 && Math.abs(d[i + 1] - d[i + 2]) <= 1) ++red;
  return {rank: Number(canvas.dataset.rank || 0), red: red / 4,
          caption: $("candidate-caption").textContent,
          selected: [...document.querySelectorAll("#candidates tr.selected")].map(r => Number(r.dataset.rank))};
})())JS";
  for (std::size_t at; (at = js.find("@RANK@")) != std::string::npos;)
    js.replace(at, 6, std::to_string(rank));
  return js;
}

/// Fills the page's form as a user would (the depth file through a DataTransfer, which is what a
/// file chooser gives the input) and presses Plan.
std::string submit_script(const std::string& depth_png, const std::string& camera,
                          const std::string& range) {
  return "(() => { const $ = (id) => document.getElementById(id);"
         "const bytes = Uint8Array.from(atob('" +
         service::base64(depth_png) +
         "'), c => c.charCodeAt(0));"
         "const dt = new DataTransfer(); dt.items.add(new File([bytes], 'photo.png', "
         "{type: 'image/png'})); $('depth').files = dt.files;"
         "$('camera').value = " +
         Json(camera).dump() + "; $('depth-range').value = " + Json(range).dump() +
         "; $('plan-form').requestSubmit(); return true; })()";
}

/// RFC 4648 base64 to bytes (what the DevTools protocol sends a screenshot as).
std::string unbase64(const std::string& text) {
  std::string out;
  unsigned buf = 0;
  int bits = 0;
  for (const char ch : text) {
    const char* const alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    const char* at = std::strchr(alphabet, ch);
    if (ch == '=' || !at || !ch) break;
    buf = (buf << 6) | static_cast<unsigned>(at - alphabet);
    bits += 6;
    if (bits >= 8) out += static_cast<char>((buf >> (bits -= 8)) & 0xff);
  }
  return out;
}

/// The files of a zip archive (libzip, from memory): name -> bytes.
std::map<std::string, std::string> unzip(const std::string& bytes) {
  std::map<std::string, std::string> out;
  zip_error_t error;
  zip_error_init(&error);
  zip_source_t* src = zip_source_buffer_create(bytes.data(), bytes.size(), 0, &error);
  if (!src) return out;
  zip_t* z = zip_open_from_source(src, ZIP_RDONLY, &error);
  if (!z) {
    zip_source_free(src);
    return out;
  }
  for (zip_int64_t i = 0; i < zip_get_num_entries(z, 0); ++i) {
    zip_stat_t st;
    zip_file_t* f = zip_stat_index(z, i, 0, &st) == 0 ? zip_fopen_index(z, i, 0) : nullptr;
    if (!f) continue;
    std::string data(static_cast<std::size_t>(st.size), '\0');
    if (zip_fread(f, data.data(), st.size) == static_cast<zip_int64_t>(st.size))
      out[st.name] = std::move(data);
    zip_fclose(f);
  }
  zip_discard(z);
  return out;
}

/// A new tab of `browser` on `url` (the service's page), loaded; with `watch_network` the
/// browser reports the tab's requests (Chromium::events, Network.requestWillBeSent). Returns the
/// tab's DevTools session.
std::string open_page(Chromium& browser, const std::string& url, bool watch_network = false) {
  const Json target = browser.call("Target.createTarget", {{"url", "about:blank"}});
  const std::string session = browser.call(
      "Target.attachToTarget", {{"targetId", target["targetId"]}, {"flatten", true}})["sessionId"];
  if (watch_network) browser.call("Network.enable", Json::object(), session);
  browser.call("Page.navigate", {{"url", url}}, session);
  browser.evaluate(session,
                   "(async () => { while (document.readyState !== 'complete' || "
                   "!document.getElementById('plan-form')) await new Promise(r => "
                   "setTimeout(r, 50)); return true; })()");
  return session;
}

/// Writes a kept plan's zip `files` into `dir` and returns the shell command that runs its
/// command.txt there with this build's binary (it writes dir/plan.json); "" when command.txt is
/// not a `shelfpick plan` command line.
std::string replan_command(const std::map<std::string, std::string>& files, const fs::path& dir) {
  for (const auto& [name, bytes] : files) {
    fs::create_directories((dir / name).parent_path());
    std::ofstream(dir / name, std::ios::binary) << bytes;
  }
  const auto it = files.find("command.txt");
  if (it == files.end() || it->second.rfind("shelfpick plan ", 0) != 0) return "";
  std::string command = "cd " + dir.string() + " && " + SHELFPICK_BINARY + it->second.substr(9);
  command.erase(command.find_last_not_of("\n") + 1);
  return command + " > run.log 2>&1";
}

// Issue 41: the page in a real browser. `serve` on loopback, Debian's headless Chromium loads
// its page, a user's upload of the test photo (tests/data/structured_light_8bit.png, 8-bit
// over 400-1000 mm, with its camera) plans it: the chosen action is named and marked in the
// candidate table, one row per candidate of the plan the service returns for the same input,
// and the pictures are shown. The same page then gets a bad upload (a depth range with NEAR >
// FAR) and shows the service's one-line message. A screenshot is saved for docs/service.md.
TEST(ServicePage, TheBrowserPlansATestPhotoAndShowsABadUploadsMessage) {
  service::ServiceConfig c;
  c.port = 0;
  c.model = kModel;
  c.planner = planner::front_end_config();
  Running r(c);
  ASSERT_TRUE(r.service.ready());
  const fs::path dir = test::work_dir("service_page");
  Chromium browser(dir / "profile");
  ASSERT_TRUE(browser.started()) << "chromium could not be started (scripts/install-deps.sh)";
  const std::string url = "http://127.0.0.1:" + std::to_string(r.service.port()) + "/";
  const std::string data = std::string(SHELFPICK_SOURCE_DIR) + "/tests/data/";
  const std::string depth = read_file(data + "structured_light_8bit.png");
  const std::string camera = read_file(data + "structured_light_camera.json");
  // The service's own answer for the same input: what the page must show.
  httplib::Client cli("127.0.0.1", r.service.port());
  cli.set_read_timeout(120, 0);
  auto items = form(depth, camera);
  items.push_back({"depth_range", "400,1000", "", ""});
  const auto direct = cli.Post("/plan?pictures=1", items);
  ASSERT_TRUE(direct);
  ASSERT_EQ(direct->status, 200) << direct->body;
  const Json plan = Json::parse(direct->body);
  ASSERT_EQ(plan["status"], "action");
  try {
    const std::string session = open_page(browser, url);
    browser.evaluate(session, submit_script(depth, camera, "400,1000"));
    const Json shown = browser.evaluate(session, kPageState);
    EXPECT_FALSE(shown["busy"].get<bool>());
    EXPECT_EQ(shown["error"], "");
    const int e = plan["action"]["extract"];
    const std::string held =
        plan["action"]["support"].is_null()
            ? "no support"
            : "hold segment " + std::to_string(plan["action"]["support"].get<int>());
    const std::string summary = shown["summary"];
    EXPECT_EQ(summary.rfind("Extract segment " + std::to_string(e) + ", " + held, 0), 0u)
        << summary;
    EXPECT_EQ(shown["rows"], plan["candidates"].size());
    EXPECT_EQ(shown["chosen"], 1);
    EXPECT_EQ(shown["thumbs"], plan["candidates"].size());  // every candidate drawn small
    const std::vector<std::string> pictures = shown["pictures"];
    EXPECT_NE(std::find(pictures.begin(), pictures.end(), "chosen.png"), pictures.end());
    EXPECT_NE(std::find(pictures.begin(), pictures.end(), "segmentation.png"), pictures.end());
    EXPECT_NE(shown["command"].get<std::string>().find("--depth-range 400,1000"),
              std::string::npos);
    // A clicked candidate: the first besides the chosen one whose predicted C region (p_C above
    // the threshold, outside its E and S) is not empty. The page draws that region, as many
    // pixels as the service's regions name for it (the markers' antialiased edges aside).
    const Json& regions = plan["regions"];
    const int w = regions["width"], h = regions["height"];
    int pick = 0, expected = 0;
    for (std::size_t i = 0; i < plan["candidates"].size() && pick == 0; ++i) {
      const Json& c = plan["candidates"][i];
      const Json& runs = regions["candidates"][i]["collapse_runs"];
      if ((c["extract"] == plan["action"]["extract"] &&
           c["support"] == plan["action"]["support"]) ||
          runs.is_null())
        continue;
      cv::Mat region = test::mask_from_runs(runs, w, h);
      ASSERT_FALSE(region.empty()) << "candidate " << i + 1 << ": runs do not cover the image";
      for (const Json& seg : regions["segments"])
        if (seg["id"] == c["extract"] || seg["id"] == c["support"])
          region.setTo(0, test::mask_from_runs(seg["runs"], w, h));
      if ((expected = cv::countNonZero(region)) > 0) pick = c["rank"];
    }
    ASSERT_GT(pick, 0) << "no candidate besides the chosen one predicts a collapse region";
    const Json view = browser.evaluate(session, click_script(pick));
    EXPECT_EQ(view["rank"], pick);
    EXPECT_EQ(view["selected"], Json({pick}));
    EXPECT_EQ(view["caption"].get<std::string>().rfind("candidate #" + std::to_string(pick), 0), 0u)
        << view["caption"];
    EXPECT_NEAR(view["red"].get<double>(), expected, 0.02 * expected + 25) << "candidate " << pick;
    std::printf("clicked candidate %d: %.0f px of predicted C drawn, %d in the regions\n", pick,
                view["red"].get<double>(), expected);
    browser.evaluate(session,
                     "(() => { document.getElementById('candidate-view').scrollIntoView(); "
                     "return true; })()");
    const Json clicked = browser.call("Page.captureScreenshot", {{"format", "png"}}, session);
    std::ofstream(dir / "candidate.png", std::ios::binary) << unbase64(clicked["data"]);
    browser.evaluate(session, "(() => { window.scrollTo(0, 0); return true; })()");
    // The plan is kept: the page shows its command line, and that command run on the files
    // of its zip plans the same action.
    const Json kept = Json::parse(cli.Get("/history")->body)["plans"][0];
    EXPECT_EQ(shown["command"], kept["command"]);
    auto zip = cli.Get(kept["zip"].get<std::string>());
    ASSERT_TRUE(zip);
    ASSERT_EQ(zip->status, 200);
    EXPECT_EQ(zip->get_header_value("Content-Type"), "application/zip");
    const std::map<std::string, std::string> files = unzip(zip->body);
    for (const char* name : {"depth.png", "camera.json", "settings.json", "plan.json",
                             "command.txt", "pictures/chosen.png"})
      EXPECT_EQ(files.count(name), 1u) << name;
    const fs::path again = dir / "again";
    const std::string command = replan_command(files, again);
    ASSERT_FALSE(command.empty()) << files.at("command.txt");
    ASSERT_EQ(std::system(command.c_str()), 0) << command;
    const Json replanned = read_json_file(again / "plan.json");
    EXPECT_EQ(replanned["action"]["extract"], plan["action"]["extract"]);
    EXPECT_EQ(replanned["action"]["support"], plan["action"]["support"]);
    const Json shot = browser.call("Page.captureScreenshot", {{"format", "png"}}, session);
    std::ofstream(dir / "page.png", std::ios::binary) << unbase64(shot["data"]);
    // A bad upload: the service's message, on the page, and no half-drawn result changed.
    browser.evaluate(session, submit_script(depth, camera, "1000,400"));
    const Json bad = browser.evaluate(session, kPageState);
    EXPECT_EQ(bad["error"], "depth_range: need 0 < NEAR < FAR < 65535 mm, got '1000,400'");
    EXPECT_EQ(bad["summary"], shown["summary"]);  // the last good plan stays as it was
    browser.call("Browser.close");
  } catch (const std::exception& ex) {
    FAIL() << ex.what();
  }
}

// The page's 3D view in a real browser (headless Chromium, WebGL in software): a user plans a
// settled 6-box pile of the `various` set (seed 2, the simulator's camera: all 4 hypotheses
// come to rest) with the default planner, which verifies, and asks for the replays. The view draws
// as many boxes as the estimate in the plan has; a click on a seen box names its segment and paints
// that segment's points; a verified candidate's replay played to its end leaves every box where the
// plan's last frame of that simulation puts it (within 1 mm) and the boxes that collapsed red. The
// plan kept in the history holds the same replays, and its command line plans them again.
// Every request the page made went to the service itself. A screenshot goes to
// docs/service.md.
TEST(ServicePage, TheEstimateIn3DAndAReplayPlayedToItsEnd) {
  service::ServiceConfig c;
  c.port = 0;
  c.model = kModel;
  c.planner = planner::front_end_config();
  Running r(c);
  ASSERT_TRUE(r.service.ready());
  PileConfig pile;
  pile.num_objects = 6;
  const ObjectSet set =
      load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json");
  const Scene scene =
      sim::make_pile(set, Shelf{}, Material{}, pile, PhysicsSettings{}, sim::PileSettleConfig{}, 2)
          .scene;
  const std::string depth = png(render(scene, CameraConfig{}).depth);
  const std::string camera = camera_json(CameraConfig{});
  const fs::path dir = test::work_dir("service_page_3d");
  Chromium browser(dir / "profile");
  ASSERT_TRUE(browser.started()) << "chromium could not be started (scripts/install-deps.sh)";
  const std::string origin = "http://127.0.0.1:" + std::to_string(r.service.port());
  httplib::Client cli("127.0.0.1", r.service.port());
  cli.set_read_timeout(120, 0);
  try {
    const std::string session = open_page(browser, origin + "/", true);
    browser.evaluate(session, submit_script(depth, camera, ""));
    const Json shown = browser.evaluate(session, kPageState);
    ASSERT_EQ(shown["error"], "") << shown.dump();
    const Json view = browser.evaluate(session, R"JS((async () => {
  for (let i = 0; i < 200 && !view3d.ready && !view3d.error; i++) await new Promise(r => setTimeout(r, 50));
  return {ready: view3d.ready, error: view3d.error, ms: view3d.shownMs, drawn: view3d.drawn(),
          replays: document.querySelectorAll("#view3d-replay option").length - 1,
          caption: document.getElementById("view3d-caption").textContent};
})())JS");
    ASSERT_TRUE(view["ready"].get<bool>()) << view.dump();
    // The plan as kept (the reply without its pictures): what the view must show.
    const Json kept = Json::parse(cli.Get("/history")->body)["plans"][0];
    auto zip = cli.Get(kept["zip"].get<std::string>());
    ASSERT_TRUE(zip);
    ASSERT_EQ(zip->status, 200);
    const std::map<std::string, std::string> files = unzip(zip->body);
    ASSERT_EQ(files.count("plan.json"), 1u);
    const Json plan = Json::parse(files.at("plan.json"));
    ASSERT_TRUE(plan.contains("picture")) << "the default planner verifies";
    EXPECT_EQ(view["drawn"], plan["picture"]["boxes"].size()) << view.dump();
    EXPECT_GE(plan["picture"]["boxes"].size(), 6u);
    int replays = 0;
    std::string longest;  // "RANK:INDEX" of the replay with the most collapsed boxes
    std::size_t most = 0;
    for (const Json& cand : plan["candidates"])
      for (std::size_t i = 0; cand.contains("replay") && i < cand["replay"].size(); ++i, ++replays)
        if (longest.empty() || cand["replay"][i]["collapsed"].size() > most) {
          most = cand["replay"][i]["collapsed"].size();
          longest = std::to_string(cand["rank"].get<int>()) + ":" + std::to_string(i);
        }
    EXPECT_EQ(view["replays"], replays);
    ASSERT_GT(replays, 0) << "no candidate was verified";
    std::printf(
        "3D view: %d boxes drawn %.0f ms after the reply; %d hypotheses usable, %d replays, %zu "
        "bytes kept\n",
        view["drawn"].get<int>(), view["ms"].get<double>(),
        plan["verification"]["hypotheses_usable"].get<int>(), replays,
        files.at("plan.json").size());
    // A click on each seen box's drawn centre: the box in front there is picked, its segment
    // named and its points painted (as many as the cloud holds of that segment).
    const Json boxes = plan["picture"]["boxes"];
    browser.evaluate(session,
                     "(() => { document.getElementById('view3d').scrollIntoView(); "
                     "window.scrollBy(0, -60); return true; })()");
    int named = 0;
    for (std::size_t i = 0; i < boxes.size(); ++i) {
      if (boxes[i]["hidden"].get<bool>()) continue;
      const Json at = browser.evaluate(session, "view3d.screenOf(" + std::to_string(i) + ")");
      for (const char* type : {"mousePressed", "mouseReleased"})
        browser.call(
            "Input.dispatchMouseEvent",
            {{"type", type}, {"x", at[0]}, {"y", at[1]}, {"button", "left"}, {"clickCount", 1}},
            session);
      const Json picked = browser.evaluate(session, R"JS((() => {
  const seg = view3d.picked === null ? null : view3d.boxes[view3d.picked].segment;
  const c = view3d.plan.cloud.segment;
  return {picked: view3d.picked, segment: seg, text: document.getElementById("view3d-pick").textContent,
          points: c.filter(k => k === seg).length, yellow: view3d.yellow()};
})())JS");
      ASSERT_FALSE(picked["picked"].is_null()) << "box " << i << ": nothing picked at its centre";
      if (picked["picked"] == i) ++named;
      const int seg = picked["segment"];
      EXPECT_NE(picked["text"].get<std::string>().find("segment " + std::to_string(seg)),
                std::string::npos)
          << picked.dump();
      EXPECT_EQ(picked["yellow"], picked["points"]) << picked.dump();
      EXPECT_GT(picked["points"].get<int>(), 0);
    }
    EXPECT_GE(named, 3) << "most boxes are in front at their own centre";
    // The replay with the most collapsed boxes, played to its end.
    const int rank = std::stoi(longest.substr(0, longest.find(':')));
    const std::size_t index = std::stoul(longest.substr(longest.find(':') + 1));
    const Json& replay = plan["candidates"][rank - 1]["replay"][index];
    const Json end = browser.evaluate(session, "(async () => { view3d.showReplay('" + longest +
                                                   "'); view3d.play();"
                                                   "for (let i = 0; i < 400 && view3d.frame < "
                                                   "view3d.frames.length - 1; i++) await new "
                                                   "Promise(r => setTimeout(r, 25));"
                                                   "return {frame: view3d.frame, poses: "
                                                   "view3d.poses(), red: view3d.red()}; })()");
    const Json& last = replay["frames"].back();
    EXPECT_EQ(end["frame"], replay["frames"].size() - 1);
    ASSERT_EQ(end["poses"].size(), last.size());
    for (std::size_t i = 0; i < last.size(); ++i) {
      for (int a = 0; a < 3; ++a)
        EXPECT_NEAR(end["poses"][i][a].get<double>(), last[i][a].get<double>(), 1e-3)
            << "box " << i << " axis " << a;
      double dot = 0;  // the same rotation: |q . q'| = 1
      for (int a = 3; a < 7; ++a)
        dot += end["poses"][i][a].get<double>() * last[i][a].get<double>();
      EXPECT_NEAR(std::abs(dot), 1.0, 1e-3) << "box " << i;
    }
    std::vector<int> red = end["red"], collapsed = replay["collapsed"];
    std::sort(red.begin(), red.end());
    std::sort(collapsed.begin(), collapsed.end());
    EXPECT_EQ(red, collapsed);
    std::printf("replay %s (%s): %zu frames, %zu collapsed\n", longest.c_str(),
                replay["verdict"].get<std::string>().c_str(), replay["frames"].size(),
                collapsed.size());
    // From above and to the right of the camera, as a user turns the view (the screenshot).
    browser.evaluate(session, "(() => { view3d.lookFrom([0.28, -0.32, 0.42]); return true; })()");
    const Json clip = browser.evaluate(session, R"JS((() => {
  const a = document.getElementById("view3d-bar").getBoundingClientRect();
  const b = document.getElementById("view3d-legend").getBoundingClientRect();
  return {x: 0, y: a.top + window.scrollY - 50, width: 780, height: b.bottom - a.top + 60, scale: 1};
})())JS");
    const Json shot =
        browser.call("Page.captureScreenshot", {{"format", "png"}, {"clip", clip}}, session);
    std::ofstream(dir / "view3d.png", std::ios::binary) << unbase64(shot["data"]);
    // Every request went to the service (three.js too), none elsewhere.
    int requests = 0, three = 0;
    for (const Json& e : browser.events()) {
      if (e.value("method", "") != "Network.requestWillBeSent") continue;
      const std::string url = e["params"]["request"]["url"];
      ++requests;
      if (url.find("/three/") != std::string::npos) ++three;
      EXPECT_TRUE(url.rfind(origin + "/", 0) == 0 || url.rfind("data:", 0) == 0) << url;
    }
    EXPECT_EQ(three, 2);
    EXPECT_GE(requests, 4);  // the page, two scripts, /history, /plan
    // The kept command line asks for the replays, and plans them again.
    EXPECT_NE(files.at("command.txt").find(" --replay 30"), std::string::npos)
        << files.at("command.txt");
    const fs::path again = dir / "again";
    const std::string command = replan_command(files, again);
    ASSERT_FALSE(command.empty()) << files.at("command.txt");
    ASSERT_EQ(std::system(command.c_str()), 0) << command;
    const Json replanned = read_json_file(again / "plan.json");
    EXPECT_EQ(replanned["candidates"][rank - 1]["replay"][index]["frames"].size(),
              replay["frames"].size());
    browser.call("Browser.close");
  } catch (const std::exception& ex) {
    FAIL() << ex.what();
  }
}

// The executable: `serve --port 0` prints where it listens, answers, and exits 0 on SIGTERM.
TEST(ServiceCli, ServesAndStopsOnSigterm) {
  const fs::path out = test::work_dir("service_cli") / "serve.out";
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::FILE* f = std::freopen(out.c_str(), "w", stdout);
    if (!f) _exit(9);
    execl(SHELFPICK_BINARY, SHELFPICK_BINARY, "serve", "--port", "0", "--threads", "1",
          static_cast<char*>(nullptr));
    _exit(8);
  }
  int port = 0;
  for (int i = 0; i < 1200 && port == 0; ++i) {  // up to 2 minutes for the model and warm-up
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    std::ifstream in(out);
    std::string line;
    while (std::getline(in, line))
      if (std::sscanf(line.c_str(), "serving on http://127.0.0.1:%d", &port) == 1) break;
  }
  ASSERT_GT(port, 0) << "no 'serving on' line";
  httplib::Client cli("127.0.0.1", port);
  auto health = cli.Get("/health");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

}  // namespace
}  // namespace shelfpick
