#include "dataset/generator.hpp"

#include <chrono>
#include <set>
#include <thread>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/reader.hpp"
#include "dataset/writer.hpp"
#include "sim/pile.hpp"

namespace shelfpick {
namespace fs = std::filesystem;

std::vector<std::pair<int, std::optional<int>>> candidate_pairs(const std::vector<int>& visible) {
  std::vector<std::pair<int, std::optional<int>>> pairs;
  for (int e : visible) {
    pairs.emplace_back(e, std::nullopt);
    for (int s : visible)
      if (s != e) pairs.emplace_back(e, s);
  }
  return pairs;
}

std::vector<std::pair<int, std::optional<int>>> pick_candidates(
    std::vector<std::pair<int, std::optional<int>>> pairs, int k, Rng& rng) {
  if (k <= 0 || static_cast<std::size_t>(k) >= pairs.size()) return pairs;
  std::vector<std::size_t> bare, order;
  for (std::size_t i = 0; i < pairs.size(); ++i) (pairs[i].second ? order : bare).push_back(i);
  if (bare.empty()) throw Error("pick_candidates: no candidate without support");
  const std::size_t first = bare[rng.below(bare.size())];
  order.clear();
  for (std::size_t i = 0; i < pairs.size(); ++i)
    if (i != first) order.push_back(i);
  for (std::size_t i = 0; i + 1 < order.size(); ++i)  // partial Fisher-Yates
    std::swap(order[i], order[i + rng.below(order.size() - i)]);
  std::vector<std::size_t> chosen{first};
  chosen.insert(chosen.end(), order.begin(), order.begin() + (k - 1));
  std::sort(chosen.begin(), chosen.end());  // keep candidate_pairs' order
  std::vector<std::pair<int, std::optional<int>>> out;
  for (std::size_t i : chosen) out.push_back(pairs[i]);
  return out;
}

std::vector<int> visible_objects(const Observation& view, int num_objects, double min_fraction) {
  const std::vector<int> pixels = visible_pixels(view.instance, num_objects);
  const double need = min_fraction * view.instance.total();
  std::vector<int> ids;
  for (int i = 0; i < num_objects; ++i)
    if (pixels[i] >= need) ids.push_back(i);
  return ids;
}

SceneResult simulate_scene(const GeneratorConfig& c, int index) {
  SceneResult out;
  const std::uint64_t seed = derive_seed(c.seed, static_cast<std::uint64_t>(index));
  ObjectSet set = c.objects;
  if (c.random_set_probability > 0) {
    Rng draw(derive_seed(seed, 0x736574ull));  // "set"
    if (draw.uniform() < c.random_set_probability)
      set = random_object_set(c.random_box_min_m, c.random_box_max_m, draw);
  }
  PileConfig pile_config = c.pile;
  sim::PileResult pile;
  for (;;) {  // a random set's count that does not fit or never rests: one box fewer
    try {
      pile = sim::make_pile(set, c.shelf, c.material, pile_config, c.physics, c.settle, seed);
      break;
    } catch (const Error&) {
      if (set.name != "random" || pile_config.num_objects <= 1) throw;
      --pile_config.num_objects;
      pile_config.min_objects = std::min(pile_config.min_objects, pile_config.num_objects);
    }
  }
  out.scene = pile.scene;
  out.steps = pile.steps;
  out.view = render(out.scene, c.camera);
  if (c.noise.enabled()) {
    Rng rng(derive_seed(seed, 0x6E6F697365ull));  // "noise"
    out.noisy_depth = apply_noise(out.view.depth, c.noise, rng);
  }
  const int n = static_cast<int>(out.scene.objects.size());
  SceneRecord& rec = out.record;
  rec.scene = index;
  rec.seed = seed;
  rec.objects = n;
  rec.style = out.scene.style;
  rec.visible = visible_objects(out.view, n, c.min_visible_fraction);
  rec.rejected_left = pile.rejected_left;
  rec.rejected_unsettled = pile.rejected_unsettled;
  rec.folder = scene_folder(index);

  sim::World world(out.scene, c.physics);
  // Every candidate is simulated, reachable or not (the labels are physics); the access is
  // recorded beside the label.
  sim::ExtractionConfig extraction = c.extraction;
  extraction.require_access = 0;
  Rng pick(derive_seed(seed, 0x7069636Bull));  // "pick"
  for (const auto& [e, s] :
       pick_candidates(candidate_pairs(rec.visible), c.samples_per_scene, pick)) {
    sim::ExtractionResult r;
    try {
      r = world.extract(e, s, extraction);
    } catch (const sim::UnstableSimulation&) {
      ++rec.unstable;
      continue;
    }
    SampleRecord sr;
    sr.scene = index;
    sr.extract = e;
    sr.support = s;
    sr.collapsed = r.collapsed;
    sr.target_removed = r.target_removed;
    sr.blocked = r.blocked != sim::Blocked::no;
    if (sr.blocked) {
      sr.blocked_reason = sim::to_string(r.blocked);
      ++rec.blocked;
    }
    sr.reachable = r.access.reachable;
    sr.unreachable = r.access.why();
    sr.motions = r.motions;
    sr.object_set = set.name;
    sr.seed = seed;
    sr.depth = rec.folder + "/depth.png";
    sr.instance = rec.folder + "/instance.png";
    sr.scene_file = rec.folder + "/scene.json";
    out.samples.push_back(std::move(sr));
  }
  rec.samples = static_cast<int>(out.samples.size());
  rec.phantom_contacts = world.phantom_contacts();
  out.steps += world.steps();
  return out;
}

void write_scene_files(const SceneResult& r, const fs::path& folder) {
  create_folder(folder);
  save_scene(r.scene, folder / "scene.json");
  write_png_atomic(folder / "depth.png", r.view.depth);
  write_png_atomic(folder / "instance.png", r.view.instance);
  if (!r.noisy_depth.empty()) write_png_atomic(folder / "depth_noisy.png", r.noisy_depth);
}

GenerateSummary generate_dataset(const GeneratorConfig& c, const fs::path& folder,
                                 const GenerateOptions& opt) {
  validate(c);
  const auto t0 = std::chrono::steady_clock::now();
  const Json config_json = to_json(c);
  const fs::path manifest_path = folder / "manifest.jsonl";
  const fs::path scenes_path = folder / "scenes.jsonl";

  const auto lock = open_dataset_folder(folder, config_json, "dataset.json", "a generate run");

  // Resume: the scenes in scenes.jsonl are complete; drop anything after them.
  bool partial_scenes = false, partial_manifest = false;
  std::vector<std::string> scene_lines = complete_lines(scenes_path, &partial_scenes);
  std::set<int> done;
  GenerateSummary sum;
  for (std::size_t i = 0; i < scene_lines.size(); ++i) {
    const SceneRecord r = scene_record_from_json(
        parse_json(scene_lines[i], scenes_path.string() + ":" + std::to_string(i + 1)),
        scenes_path.string());
    done.insert(r.scene);
    sum.rejected_left += r.rejected_left;
    sum.rejected_unsettled += r.rejected_unsettled;
    sum.unstable += r.unstable;
    sum.blocked += r.blocked;
    sum.phantom_contacts += r.phantom_contacts;
  }
  std::vector<std::string> kept;
  const std::vector<std::string> manifest_lines = complete_lines(manifest_path, &partial_manifest);
  for (std::size_t i = 0; i < manifest_lines.size(); ++i) {
    const SampleRecord r = sample_from_json(
        parse_json(manifest_lines[i], manifest_path.string() + ":" + std::to_string(i + 1)),
        manifest_path.string());
    if (!done.count(r.scene)) continue;
    kept.push_back(manifest_lines[i]);
    sum.collapse_free += !r.blocked && r.collapse_free();
  }
  if (partial_manifest || kept.size() != manifest_lines.size() || !fs::exists(manifest_path))
    write_file_atomic(manifest_path, join_lines(kept));
  if (partial_scenes || !fs::exists(scenes_path))
    write_file_atomic(scenes_path, join_lines(scene_lines));
  sum.samples = static_cast<long long>(kept.size());

  const auto [begin, end] = shard_range(c);
  std::vector<int> todo;
  for (int i = begin; i < end; ++i)
    if (!done.count(i)) todo.push_back(i);
  if (opt.max_new_scenes >= 0 && static_cast<int>(todo.size()) > opt.max_new_scenes)
    todo.resize(opt.max_new_scenes);
  sum.scenes_total = end - begin;
  sum.scenes_before = static_cast<int>(done.size());
  sum.folder = folder;

  Appender manifest(manifest_path), scenes(scenes_path);
  const int workers =
      opt.workers > 0 ? opt.workers : static_cast<int>(std::thread::hardware_concurrency());
  const std::function<SceneResult(std::size_t)> work = [&](std::size_t k) {
    SceneResult r = simulate_scene(c, todo[k]);
    write_scene_files(r, folder / r.record.folder);
    r.view = {};
    r.noisy_depth = cv::Mat();
    return r;
  };
  const std::function<void(std::size_t, SceneResult&)> commit = [&](std::size_t, SceneResult& r) {
    std::string lines;
    long long free = 0;
    for (const auto& s : r.samples) {
      lines += to_json(s).dump() + "\n";
      free += !s.blocked && s.collapse_free();
    }
    manifest.append(lines);
    scenes.append(to_json(r.record).dump() + "\n");
    sum.collapse_free += free;
    sum.samples += r.record.samples;
    sum.samples_new += r.record.samples;
    sum.steps_new += r.steps;
    sum.rejected_left += r.record.rejected_left;
    sum.rejected_unsettled += r.record.rejected_unsettled;
    sum.unstable += r.record.unstable;
    sum.blocked += r.record.blocked;
    sum.phantom_contacts += r.record.phantom_contacts;
    ++sum.scenes_new;
    if (opt.progress) {
      GenerateProgress p;
      p.done = sum.scenes_before + sum.scenes_new;
      p.total = sum.scenes_total;
      p.samples = static_cast<int>(sum.samples_new);
      p.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      opt.progress(p);
    }
  };
  run_in_order(todo.size(), workers, work, commit, opt.stop);
  sum.scenes = sum.scenes_before + sum.scenes_new;
  sum.complete = sum.scenes == sum.scenes_total;
  sum.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return sum;
}

}  // namespace shelfpick
