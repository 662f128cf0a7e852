// Label stability of the extraction: how many verdicts flip when nothing that should matter
// changes. Piles of the `same` and `various` sets (6 boxes, back-aligned) are settled once;
// every (E, S) candidate of every pile (E with no support, then with each other box) is
// extracted with the default settings and again with one perturbation at a time:
//   shift 1 um   every box moved 1 um along x (the physics is translation invariant)
//   arm x10      arm_inertia_factor 1e4 -> 1e5 (the arms are rigid either way)
//   iterations   the solver's 50 -> 100 iterations
//   cup 20 Hz    the cup's lateral compliance 10 -> 20 Hz
//   full pull    stop_when_clear and ignore_fallen off: the whole pull is simulated and the
//                settling waits for every box (the speed-ups' check); its simulation time
//                against the default's is printed too
//   issue-31 rules  stop_when_clear 1 (only once the target is in front of every box),
//                ignore_fallen off and rest hold 0.2 s: the settings before issue 32's speed-up
// A verdict is one of collapse-free / collapse / blocked; a flip is a change of verdict, a
// set change a change of which boxes collapsed. Also counted: MuJoCo blow-ups ("unstable")
// and the phantom box-box contacts dropped. Two threads.
// Usage: shelfpick_bench_labels [piles per set = 15] [first seed = 500] [pile style = flat]
#include <atomic>
#include <chrono>
#include <cstdio>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <algorithm>

#include "scene/object_set.hpp"
#include "sim/pile.hpp"

using namespace shelfpick;

namespace {

struct Outcome {
  std::string verdict;
  std::vector<int> collapsed;
  bool unstable = false;
  int phantoms = 0;
};

struct Variant {
  const char* name;
  std::function<void(Scene&, PhysicsSettings&, sim::ExtractionConfig&)> apply;
};

std::vector<Outcome> run_pile(const Scene& pile, const Variant& v) {
  Scene s = pile;
  PhysicsSettings physics;
  sim::ExtractionConfig extraction;
  v.apply(s, physics, extraction);
  sim::World w(s, physics);
  const int n = static_cast<int>(s.objects.size());
  std::vector<Outcome> out;
  for (int e = 0; e < n; ++e)
    for (int k = -1; k < n; ++k) {
      if (k == e) continue;
      std::optional<int> support;
      if (k >= 0) support = k;
      Outcome o;
      try {
        const sim::ExtractionResult r = w.extract(e, support, extraction);
        o.verdict = r.verdict();
        o.collapsed = r.collapsed;
        o.phantoms = r.phantom_contacts;
      } catch (const sim::UnstableSimulation&) {
        o.unstable = true;
        o.verdict = "unstable";
      }
      out.push_back(o);
    }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  const int piles_per_set = argc > 1 ? std::stoi(argv[1]) : 15;
  const std::uint64_t seed0 = argc > 2 ? std::stoull(argv[2]) : 500;
  PileConfig pile_config;
  if (argc > 3) pile_config.style = argv[3];
  const std::string dir = std::string(SHELFPICK_SOURCE_DIR) + "/configs/objects/";
  std::vector<Scene> piles;
  for (const char* set : {"same", "various"}) {
    const ObjectSet objects = load_object_set(dir + set + ".json");
    for (int i = 0; i < piles_per_set; ++i)
      piles.push_back(sim::make_pile(objects, Shelf{}, Material{}, pile_config, PhysicsSettings{},
                                     sim::PileSettleConfig{}, seed0 + static_cast<std::uint64_t>(i))
                          .scene);
  }
  const std::vector<Variant> variants = {
      {"default", [](Scene&, PhysicsSettings&, sim::ExtractionConfig&) {}},
      {"shift 1 um",
       [](Scene& s, PhysicsSettings&, sim::ExtractionConfig&) {
         for (auto& o : s.objects) o.pose.position.x += 1e-6;
       }},
      {"arm x10",
       [](Scene&, PhysicsSettings&, sim::ExtractionConfig& e) { e.arm_inertia_factor *= 10; }},
      {"iterations 100",
       [](Scene&, PhysicsSettings& p, sim::ExtractionConfig&) { p.iterations = 100; }},
      {"cup 20 Hz",
       [](Scene&, PhysicsSettings&, sim::ExtractionConfig& e) { e.cup_lateral_hz = 20; }},
      {"full pull",
       [](Scene&, PhysicsSettings&, sim::ExtractionConfig& e) {
         e.stop_when_clear = 0;
         e.ignore_fallen = 0;
       }},
      {"issue-31 rules",
       [](Scene&, PhysicsSettings&, sim::ExtractionConfig& e) {
         e.stop_when_clear = 1;
         e.ignore_fallen = 0;
         e.rest.hold_time = 0.2;
       }},
  };
  std::printf(
      "label stability: %zu piles (%d same, %d various, 6 boxes, style %s, seeds %llu..), "
      "every candidate\n",
      piles.size(), piles_per_set, piles_per_set, pile_config.style.c_str(),
      static_cast<unsigned long long>(seed0));
  std::vector<std::vector<std::vector<Outcome>>> results(
      variants.size(), std::vector<std::vector<Outcome>>(piles.size()));
  std::atomic<std::size_t> next{0};
  const std::size_t jobs = variants.size() * piles.size();
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<double> busy(variants.size(), 0.0);  // thread seconds per variant
  std::mutex mu;
  auto work = [&] {
    for (std::size_t j; (j = next++) < jobs;) {
      const auto s0 = std::chrono::steady_clock::now();
      results[j / piles.size()][j % piles.size()] =
          run_pile(piles[j % piles.size()], variants[j / piles.size()]);
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - s0).count();
      std::lock_guard<std::mutex> lock(mu);
      busy[j / piles.size()] += s;
    }
  };
  std::thread a(work), b(work);
  a.join();
  b.join();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  long long total = 0, free = 0, blocked = 0, unstable = 0, phantoms = 0;
  for (const auto& pile : results[0])
    for (const Outcome& o : pile) {
      ++total;
      free += o.verdict == "collapse-free";
      blocked += o.verdict == "blocked";
      unstable += o.unstable;
      phantoms += o.phantoms;
    }
  std::printf(
      "  default: %lld extractions, %lld collapse-free, %lld blocked, %lld unstable, "
      "%lld phantom contacts dropped (%.1f extractions/s on 2 threads, all variants)\n",
      total, free, blocked, unstable, phantoms, jobs * double(total) / piles.size() / wall);
  for (std::size_t v = 1; v < variants.size(); ++v) {
    long long flips = 0, set_changes = 0;
    for (std::size_t p = 0; p < piles.size(); ++p)
      for (std::size_t k = 0; k < results[0][p].size(); ++k) {
        const Outcome &x = results[0][p][k], &y = results[v][p][k];
        flips += x.verdict != y.verdict;
        set_changes += x.collapsed != y.collapsed;
      }
    std::printf(
        "  %-15s %lld of %lld verdicts flip (%.2f %%), %lld collapsed sets change, "
        "%.2f x the default's time\n",
        variants[v].name, flips, total, 100.0 * flips / total, set_changes,
        busy[v] / std::max(busy[0], 1e-9));
  }
  return 0;
}
