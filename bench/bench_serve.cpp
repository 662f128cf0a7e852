// Benchmark of `shelfpick serve`: an in-process service on loopback with the shipped model and
// the default planner (verification on, as `serve`; "no-verify" turns it off), 6-box `various`
// piles (seeds 6000..) rendered by the simulator's camera, sent as 16-bit PNG + camera JSON in
// multipart POST /plan. Prints warm latency p50/p95 of sequential requests, then N requests from 4
// concurrent clients (errors counted), and the process's resident memory after the warm-up, after
// the sequential and after the concurrent phase, and after N more requests as the page asks them.
// The sequential phases: without pictures, the page's (?pictures=page), all (?pictures=1), the
// replays (?replay=1), as the page asks (both), and 6 verified candidates x 4 hypotheses without
// and with the replays; the history keeps the service's default 20 plans throughout. Usage:
// shelfpick_bench_serve [model (default models/default)] [requests (200)] [workers (1)]
//                              [threads (0 = all)] [precision (auto)] [feasible-only] [no-verify]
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
#include "planner/plan_config.hpp"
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
  c.planner = planner::front_end_config();  // what `serve` plans with: verification on
  const model::PrecisionChoice precision =
      model::choose_precision(argc > 5 ? argv[5] : "auto", torch::Device(torch::kCPU));
  c.precision = precision.precision, c.precision_reason = precision.reason;
  for (int a = 6; a < argc; ++a) {
    if (std::string(argv[a]) == "feasible-only") c.planner.score_infeasible = false;
    if (std::string(argv[a]) == "no-verify") c.planner.verify.candidates = 0;
  }
  const auto t0 = std::chrono::steady_clock::now();
  service::use_few_malloc_arenas();  // as `shelfpick serve` does
  service::Service s(c);
  const int port = s.bind();
  std::thread server([&] { s.run(); });
  while (!s.ready()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  std::printf(
      "model %s, %d workers, %d threads, precision %s%s%s; start (load + warm-up) %.0f ms\n",
      model.c_str(), workers, torch::get_num_threads(), precision.reason.c_str(),
      c.planner.score_infeasible ? "" : ", feasible candidates only",
      c.planner.verify.enabled() ? ", verify 3 (the default)" : ", no verification",
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  const double rss_warm = rss_mb();
  // `plan_ms`: the planner's own time for the request (timing_ms.total of the reply), `verify_ms`
  // its verification's, `bytes` the reply's size, `replays` the replays in it.
  struct Reply {
    double ms = 0, plan_ms = 0, verify_ms = 0;
    std::size_t bytes = 0;
    int replays = 0;
  };
  auto post = [&](httplib::Client& cli, int i, Reply* r, const std::string& query = "",
                  const std::string& settings = "") {
    httplib::MultipartFormDataItems form = {
        {"depth", pngs[i % pngs.size()], "depth.png", "image/png"}, {"camera", camera, "", ""}};
    if (!settings.empty()) form.push_back({"settings", settings, "", ""});
    const auto a = std::chrono::steady_clock::now();
    auto res = cli.Post("/plan" + query, form);
    r->ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
    const bool ok = res && res->status == 200;
    if (ok) {
      const Json j = Json::parse(res->body);
      r->plan_ms = j["timing_ms"]["total"].get<double>();
      r->verify_ms = j["timing_ms"]["verify"].get<double>();
      r->bytes = res->body.size();
      r->replays = 0;
      for (const Json& cand : j["candidates"])
        if (cand.contains("replay")) r->replays += static_cast<int>(cand["replay"].size());
    }
    return ok;
  };
  int seq_errors = 0;
  // Sequential, 50 requests each (the same 8 piles in turn, so each phase plans the same
  // inputs): without pictures, with what the page asks (the pictures but the candidates grid,
  // and the regions and the cloud it draws from), with every picture (?pictures=1), with the
  // replays (?replay=1), and as the page asks by default (both). The reply's time beyond the
  // planner's own is the service's (decoding, JSON, pictures, history). "6 x 4": the replays
  // of 6 verified candidates on 4 hypotheses (settings verify candidates 6).
  const std::string six = R"({"verify": {"candidates": 6, "hypotheses": 4}})";
  std::vector<double> plain_ms, plain_verify;  // the first phase's, for the replay's cost
  for (const auto& [query, settings] : {std::pair<std::string, std::string>{"", ""},
                                        {"?pictures=page", ""},
                                        {"?pictures=1", ""},
                                        {"?replay=1", ""},
                                        {"?pictures=page&replay=1", ""},
                                        {"", six},
                                        {"?replay=1", six}}) {
    std::vector<double> seq, seq_plan, beyond, verify, bytes, replays, extra, extra_verify;
    httplib::Client cli("127.0.0.1", port);
    cli.set_read_timeout(120, 0);
    const bool six_phase = !settings.empty();
    if (six_phase && query.empty()) plain_ms.clear(), plain_verify.clear();
    for (int i = 0; i < 50; ++i) {
      Reply r;
      seq_errors += !post(cli, i, &r, query, settings);
      seq.push_back(r.ms);
      seq_plan.push_back(r.plan_ms);
      beyond.push_back(r.ms - r.plan_ms);
      verify.push_back(r.verify_ms);
      bytes.push_back(r.bytes / 1e3);
      replays.push_back(r.replays);
      if (query.empty()) {
        plain_ms.push_back(r.ms), plain_verify.push_back(r.verify_ms);
      } else if (query == "?replay=1") {  // paired with the same pile's request without
        extra.push_back(r.ms - plain_ms.at(i));
        extra_verify.push_back((r.ms - r.verify_ms) - (plain_ms.at(i) - plain_verify.at(i)));
      }
    }
    std::printf("sequential%s%s: 50 requests, p50 %.1f ms, p95 %.1f ms, max %.1f ms, errors %d\n",
                query.empty() ? "" : (" with " + query).c_str(),
                six_phase ? " (verify 6 candidates x 4 hypotheses)" : "", percentile(seq, 0.5),
                percentile(seq, 0.95), percentile(seq, 1.0), seq_errors);
    std::printf(
        "  of which the planner (timing_ms.total): p50 %.1f ms, p95 %.1f ms; beyond it p50 %.1f "
        "ms, p95 %.1f ms; verification p50 %.1f ms\n",
        percentile(seq_plan, 0.5), percentile(seq_plan, 0.95), percentile(beyond, 0.5),
        percentile(beyond, 0.95), percentile(verify, 0.5));
    std::printf("  reply p50 %.0f kB, max %.0f kB; replays per reply p50 %.0f, max %.0f\n",
                percentile(bytes, 0.5), percentile(bytes, 1.0), percentile(replays, 0.5),
                percentile(replays, 1.0));
    if (!extra.empty())
      std::printf(
          "  the replays' cost against the same piles without: p50 %+.1f ms, p95 %+.1f ms per "
          "reply; beyond the verification p50 %+.1f ms, p95 %+.1f ms\n",
          percentile(extra, 0.5), percentile(extra, 0.95), percentile(extra_verify, 0.5),
          percentile(extra_verify, 0.95));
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
      for (int i = next++; i < requests; i = next++) {
        Reply r;
        errors += !post(cli, i, &r);
        conc[i] = r.ms;
      }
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
      Reply r;
      page_errors += !post(cli, i, &r, "?pictures=page&replay=1");
    }
  }
  std::printf(
      "RSS: %.1f MB after warm-up, %.1f MB after 350 sequential, %.1f MB after %d "
      "concurrent, %.1f MB after %d more as the page asks (replays too; %d errors; history: the "
      "last %d "
      "plans kept)\n",
      rss_warm, rss_seq, rss_conc, requests, rss_mb(), requests, page_errors, c.history);
  s.stop();
  server.join();
  return errors > 0 || seq_errors > 0 || page_errors > 0;
}
