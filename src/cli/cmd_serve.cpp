// `shelfpick serve`: the planner as a warm HTTP/JSON service (src/service/service.hpp has the
// endpoints). Stops cleanly on SIGTERM or SIGINT: no new connections, the requests being
// served are answered, exit 0.
#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <memory>
#include <optional>
#include <thread>

#include "cli/commands.hpp"
#include "common/error.hpp"
#include "model/input.hpp"
#include "planner/plan_config.hpp"
#include "service/service.hpp"

namespace shelfpick::cli {

Command add_serve(CLI::App& root) {
  struct Args {
    std::string model = SHELFPICK_DEFAULT_MODEL, host = "127.0.0.1", config, device = "cpu";
    std::string precision = "auto";
    int port = 8080, workers = 1, queue = 8, threads = 0, history = 20;
    double max_request_mb = 64;
    std::optional<double> suction_mm;
    double max_verify_ms = 2000;
    std::string three_dir = service::ServiceConfig{}.three_dir;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand(
      "serve",
      "the planner as a warm HTTP/JSON service and a page (GET /, POST /plan, GET /history, GET "
      "/health, GET /info)");
  app->add_option("--model", a->model, "model file or folder (default: models/default)");
  app->add_option("--host", a->host, "address to listen on (127.0.0.1)");
  app->add_option("--port", a->port, "port (8080; 0 = any free port, printed)");
  app->add_option("--workers", a->workers, "planners working at once, each its own network (1)");
  app->add_option("--queue", a->queue, "requests that may wait for a worker; more get 503 (8)");
  app->add_option("--max-request-mb", a->max_request_mb, "largest request body, MB (64)");
  app->add_option("--config", a->config, "planner settings JSON (as plan --config): the defaults");
  app->add_option("--history", a->history,
                  "last plans kept with their inputs for the page and GET /history (20; 0 = none)");
  app->add_option("--suction-mm", a->suction_mm, "suction cup diameter in mm (15, as plan)");
  app->add_option("--max-verify-ms", a->max_verify_ms,
                  "the longest a plan's verification may take, ms; caps a request's verify "
                  "deadline_ms (2000; 0 = no cap)");
  app->add_option("--three-dir", a->three_dir,
                  "Debian's libjs-three, which the page's 3D view draws with "
                  "(/usr/share/javascript/three)");
  add_network_options(*app, a->device, a->threads, a->precision);
  return {app, [a] {
            service::ServiceConfig c;
            c.host = a->host, c.port = a->port, c.model = a->model, c.device = a->device;
            c.workers = a->workers, c.queue = a->queue, c.history = a->history;
            c.three_dir = a->three_dir;
            if (!(a->max_request_mb > 0 && a->max_request_mb <= 4096))
              throw Error("--max-request-mb: must be in (0, 4096]");
            c.max_request_bytes = static_cast<std::size_t>(a->max_request_mb * (1 << 20));
            c.planner = planner_settings(a->config, a->suction_mm);
            c.planner.segmenter.threads = a->threads;
            if (!(a->max_verify_ms >= 0 && a->max_verify_ms <= 600000))
              throw Error("--max-verify-ms: must be in [0, 600000]");
            c.max_verify_ms = a->max_verify_ms;
            const model::PrecisionChoice p =
                model::choose_precision(a->precision, model::parse_device(a->device));
            c.precision = p.precision, c.precision_reason = p.reason;
            model::set_threads(a->threads);
            // SIGTERM/SIGINT are taken by one thread (blocked in all others, which inherit the
            // mask), which stops the server.
            sigset_t set;
            sigemptyset(&set);
            sigaddset(&set, SIGTERM);
            sigaddset(&set, SIGINT);
            pthread_sigmask(SIG_BLOCK, &set, nullptr);
            service::use_few_malloc_arenas();
            service::Service s(c);
            const int port = s.bind();
            std::thread waiter([&s, set] {
              int sig = 0;
              sigwait(&set, &sig);
              s.stop();
            });
            std::printf("serving on http://%s:%d (model %s, %d workers, queue %d, %s)\n",
                        c.host.c_str(), port, c.model.c_str(), c.workers, c.queue,
                        p.reason.c_str());
            std::fflush(stdout);
            s.run();
            pthread_kill(waiter.native_handle(), SIGTERM);  // if it stopped otherwise
            waiter.join();
            std::printf("stopped\n");
            return 0;
          }};
}

}  // namespace shelfpick::cli
