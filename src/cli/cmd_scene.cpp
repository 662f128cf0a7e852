#include <cstdio>
#include <memory>

#include "cli/commands.hpp"
#include "common/atomic_file.hpp"
#include "common/rng.hpp"
#include "scene/mjcf.hpp"
#include "sim/pile.hpp"

namespace shelfpick::cli {

Command add_scene(CLI::App& root) {
  struct Args {
    SettingsOptions settings;
    std::string objects, out, mjcf, style;
    std::uint64_t seed = 1;
    int num_objects = 0;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand("scene", "generate one settled random pile as a scene file");
  app->add_option("--objects", a->objects, "object-set JSON")->required();
  app->add_option("--out", a->out, "scene JSON to write")->required();
  app->add_option("--seed", a->seed, "random seed of the pile");
  app->add_option("--num-objects", a->num_objects, "objects in the pile (default 6)")
      ->check(at_least(1));
  app->add_option("--pile-style", a->style,
                  "flat, spread, upright, leaning, books or mixed (docs/piles.md)");
  app->add_option("--mjcf", a->mjcf, "also write the scene as MJCF XML for MuJoCo's viewer");
  a->settings.add(*app, {"shelf", "material", "pile", "physics", "settle"});
  return {app, [a] {
            GeneratorConfig c =
                a->settings.load("scene", {"shelf", "material", "pile", "physics", "settle"});
            c.objects = load_object_set(a->objects);
            if (a->num_objects > 0) c.pile.num_objects = a->num_objects;
            if (!a->style.empty()) c.pile.style = a->style;
            c.scenes = 1;
            validate(c);
            const sim::PileResult pile = sim::make_pile(c.objects, c.shelf, c.material, c.pile,
                                                        c.physics, c.settle, a->seed);
            FileBatch files;  // both or neither
            files.add(a->out, scene_file_text(pile.scene));
            if (!a->mjcf.empty()) files.add(a->mjcf, to_mjcf(pile.scene, c.physics));
            files.commit();
            std::printf("scene with %zu objects written to %s (%d piles rejected)\n",
                        pile.scene.objects.size(), a->out.c_str(),
                        pile.rejected_left + pile.rejected_unsettled);
            if (!a->mjcf.empty()) std::printf("MJCF written to %s\n", a->mjcf.c_str());
            return 0;
          }};
}

}  // namespace shelfpick::cli
