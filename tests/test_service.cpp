// `shelfpick serve` on loopback (issue 19): good, bad and concurrent requests against one
// in-process service, and the executable itself started, asked and stopped with SIGTERM. The
// service's plan must be the library's plan of the same input (same model, same settings).
#include <gtest/gtest.h>
#include <httplib.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "camera/camera.hpp"
#include "common/json_util.hpp"
#include "planner/planner.hpp"
#include "service/service.hpp"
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

TEST(Service, GoodBadAndConcurrentRequests) {
  service::ServiceConfig c;
  c.port = 0;
  c.model = kModel;
  c.workers = 1;
  c.queue = 1;
  c.max_request_bytes = 2u << 20;
  c.planner.max_risk = 0.9;  // not the default: a request's settings apply on top of it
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
  {  // the schema of plan --out
    const fs::path f = test::work_dir("service") / "plan.json";
    std::ofstream(f) << res->body;
    EXPECT_EQ(std::system(("/usr/bin/python3 -m jsonschema -i " + f.string() + " " +
                           SHELFPICK_SOURCE_DIR + "/docs/plan.schema.json")
                              .c_str()),
              0);
  }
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
  res = cli.Post("/plan", form(depth, camera));
  ASSERT_TRUE(res);
  EXPECT_EQ(Json::parse(res->body).count("pictures"), 0u);
  // The page at / (issue 41): whole, HTML, asking only its own service, loading nothing from
  // anywhere else (it must work offline: no http(s) URL in it at all).
  auto page = cli.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_EQ(page->get_header_value("Content-Type").rfind("text/html", 0), 0u);
  EXPECT_NE(page->body.find("<form id=\"plan-form\">"), std::string::npos);
  EXPECT_NE(page->body.find("fetch(\"/plan?pictures=1\""), std::string::npos);
  EXPECT_NE(page->body.find("</html>"), std::string::npos);
  EXPECT_EQ(page->body.find("http://"), std::string::npos);
  EXPECT_EQ(page->body.find("https://"), std::string::npos);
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
