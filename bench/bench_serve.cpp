// Benchmark of `shelfpick serve` (issue 19's targets): an in-process service on loopback with
// the shipped model, 6-box `various` piles (seeds 6000..) rendered by the simulator's camera,
// sent as 16-bit PNG + camera JSON in multipart POST /plan. Prints warm latency p50/p95 of
// sequential requests, then N requests from 4 concurrent clients (errors counted), and the
// process's resident memory after the warm-up, after the sequential and after the concurrent
// phase, and after N more requests as the page asks them (issue 41). The sequential phase runs
// three times: without pictures, with the page's (?pictures=page) and with all (?pictures=1);
// the history keeps the service's default 20 plans throughout.
// Usage: shelfpick_bench_serve [model (default models/default)] [requests (200)] [workers (1)]
//                              [threads (0 = all)] [precision (auto)] [feasible-only]
#include <httplib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <thread>

#include "camera/camera.hpp"
#include "model/input.hpp"
#include "scene/object_set.hpp"
#include "service/service.hpp"
#include "sim/pile.hpp"

using namespace shelfpick;

namespace {

double rss_mb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return 0;
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[std::min(v.size() - 1, static_cast<std::size_t>(q * v.size()))];
}

}  // namespace

int main(int argc, char** argv) {
  const std::string model = argc > 1 && argv[1][0] ? argv[1] : SHELFPICK_DEFAULT_MODEL;
  const int requests = argc > 2 ? std::atoi(argv[2]) : 200;
  const int workers = argc > 3 ? std::atoi(argv[3]) : 1;
  model::set_threads(argc > 4 ? std::atoi(argv[4]) : 0);
  const ObjectSet set =
      load_object_set(std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/various.json");
  PileConfig p;
  p.num_objects = 6;
  std::vector<std::string> pngs;
  for (int i = 0; i < 8; ++i) {
    const Scene s = sim::make_pile(set, Shelf{}, Material{}, p, PhysicsSettings{},
                                   sim::PileSettleConfig{}, 6000 + i)
                        .scene;
    std::vector<uchar> bytes;
    cv::imencode(".png", render(s, CameraConfig{}).depth, bytes);
    pngs.emplace_back(bytes.begin(), bytes.end());
  }
  const std::string camera = to_json(CameraConfig{}).dump();
  service::ServiceConfig c;
  c.port = 0;
  c.model = model;
  c.workers = workers;
  c.queue = 8;
  const model::PrecisionChoice precision =
      model::choose_precision(argc > 5 ? argv[5] : "auto", torch::Device(torch::kCPU));
  c.precision = precision.precision, c.precision_reason = precision.reason;
  if (argc > 6 && std::string(argv[6]) == "feasible-only") c.planner.score_infeasible = false;
  const auto t0 = std::chrono::steady_clock::now();
  service::use_few_malloc_arenas();  // as `shelfpick serve` does
  service::Service s(c);
  const int port = s.bind();
  std::thread server([&] { s.run(); });
  while (!s.ready()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  std::printf(
      "model %s, %d workers, %d threads, precision %s%s; start (load + warm-up) %.0f ms\n",
      model.c_str(), workers, torch::get_num_threads(), precision.reason.c_str(),
      c.planner.score_infeasible ? "" : ", feasible candidates only",
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  const double rss_warm = rss_mb();
  // `plan_ms`: the planner's own time for the request (timing_ms.total of the reply).
  auto post = [&](httplib::Client& cli, int i, double* ms, double* plan_ms = nullptr,
                  const std::string& pictures = "") {
    const httplib::MultipartFormDataItems form = {
        {"depth", pngs[i % pngs.size()], "depth.png", "image/png"}, {"camera", camera, "", ""}};
    const auto a = std::chrono::steady_clock::now();
    auto res = cli.Post(pictures.empty() ? "/plan" : "/plan?pictures=" + pictures, form);
    *ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
    const bool ok = res && res->status == 200;
    if (ok && plan_ms) *plan_ms = Json::parse(res->body)["timing_ms"]["total"].get<double>();
    return ok;
  };
  int seq_errors = 0;
  // Sequential, without pictures, with what the page asks (issue 41: the pictures but the
  // candidates grid, and the regions it draws the candidates from) and with every picture
  // (?pictures=1): the reply's time beyond the planner's own is the service's (decoding, JSON,
  // pictures, history).
  for (const std::string pictures : {"", "page", "1"}) {
    std::vector<double> seq, seq_plan, beyond;
    httplib::Client cli("127.0.0.1", port);
    cli.set_read_timeout(120, 0);
    for (int i = 0; i < 50; ++i) {
      double ms = 0, plan_ms = 0;
      seq_errors += !post(cli, i, &ms, &plan_ms, pictures);
      seq.push_back(ms);
      seq_plan.push_back(plan_ms);
      beyond.push_back(ms - plan_ms);
    }
    std::printf("sequential%s: 50 requests, p50 %.1f ms, p95 %.1f ms, max %.1f ms, errors %d\n",
                pictures.empty() ? "" : (" with ?pictures=" + pictures).c_str(),
                percentile(seq, 0.5), percentile(seq, 0.95), percentile(seq, 1.0), seq_errors);
    std::printf(
        "  of which the planner (timing_ms.total): p50 %.1f ms, p95 %.1f ms; beyond it p50 %.1f "
        "ms, p95 %.1f ms\n",
        percentile(seq_plan, 0.5), percentile(seq_plan, 0.95), percentile(beyond, 0.5),
        percentile(beyond, 0.95));
  }
  const double rss_seq = rss_mb();
  std::atomic<int> next{0}, errors{0};
  std::vector<double> conc(requests);
  std::vector<std::thread> clients;
  const auto tc = std::chrono::steady_clock::now();
  for (int t = 0; t < 4; ++t)
    clients.emplace_back([&] {
      httplib::Client cli("127.0.0.1", port);
      cli.set_read_timeout(120, 0);
      for (int i = next++; i < requests; i = next++) errors += !post(cli, i, &conc[i]);
    });
  for (auto& t : clients) t.join();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - tc).count();
  std::printf(
      "concurrent: %d requests from 4 clients, %d errors, p50 %.1f ms, p95 %.1f ms, "
      "%.1f plans/s\n",
      requests, errors.load(), percentile(conc, 0.5), percentile(conc, 0.95), requests / wall);
  const double rss_conc = rss_mb();
  // Memory with the page's requests (issue 41): as many again, sequential, as the page asks.
  int page_errors = 0;
  {
    httplib::Client cli("127.0.0.1", port);
    cli.set_read_timeout(120, 0);
    for (int i = 0; i < requests; ++i) {
      double ms = 0;
      page_errors += !post(cli, i, &ms, nullptr, "page");
    }
  }
  std::printf(
      "RSS: %.1f MB after warm-up, %.1f MB after 150 sequential, %.1f MB after %d "
      "concurrent, %.1f MB after %d more as the page asks (%d errors; history: the last %d "
      "plans kept)\n",
      rss_warm, rss_seq, rss_conc, requests, rss_mb(), requests, page_errors, c.history);
  s.stop();
  server.join();
  return errors > 0 || seq_errors > 0 || page_errors > 0;
}
