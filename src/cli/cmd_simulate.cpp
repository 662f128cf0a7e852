#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>

#include "cli/commands.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "scene/mjcf.hpp"
#include "sim/world.hpp"

namespace shelfpick::cli {

Command add_simulate(CLI::App& root) {
  struct Args {
    SettingsOptions settings;
    std::string scene, mjcf;
    int extract = -1, support = -1;
    bool json = false;
    CLI::Option* support_given = nullptr;
    bool ignore_access = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand(
      "simulate", "extract one object (optionally supporting another) and report what moved");
  app->add_option("--scene", a->scene, "scene JSON")->required();
  app->add_option("--extract", a->extract, "id of the object to pull out")->required();
  a->support_given =
      app->add_option("--support", a->support, "id of the object to hold still (default: none)");
  app->add_option("--mjcf", a->mjcf, "also write the scene as MJCF XML");
  app->add_flag("--json", a->json, "print the result as JSON");
  app->add_flag("--ignore-access", a->ignore_access,
                "simulate even when the cup or the rod cannot reach (extraction.require_access 0; "
                "the verdict is then the physics alone)");
  a->settings.add(*app, {"material", "physics", "extraction"});
  return {app, [a] {
            // The scene file fixes the shelf and the boxes; material, physics and extraction apply.
            GeneratorConfig c = a->settings.load("simulate", {"material", "physics", "extraction"});
            if (a->ignore_access) c.extraction.require_access = 0;
            Scene scene = load_scene(a->scene);
            if (a->settings.gives("material")) scene.material = c.material;
            check_object_id(scene, a->extract, "--extract");
            std::optional<int> support;
            if (a->support_given->count() > 0) {
              check_object_id(scene, a->support, "--support");
              if (a->support == a->extract)
                throw Error("--support: must differ from --extract (" + std::to_string(a->extract) +
                            ")");
              support = a->support;
            }
            sim::World world(scene, c.physics);
            sim::check_overlap(world, a->scene);
            if (!a->mjcf.empty()) write_file_atomic(a->mjcf, to_mjcf(scene, c.physics));
            const sim::ExtractionResult r = world.extract(a->extract, support, c.extraction);
            if (a->json) {
              std::cout << sim::to_json(r).dump(2) << "\n";
              return 0;
            }
            std::printf("extract %d, support %s, target removed: %s\n", r.target,
                        support ? std::to_string(*support).c_str() : "none",
                        r.target_removed ? "yes" : "no");
            auto contact = [](const char* tool, const std::optional<sim::ToolContact>& t) {
              if (t)
                std::printf("  %s on the %s face at (%.1f, %.1f, %.1f) mm\n", tool, t->face.c_str(),
                            t->point.x * 1000, t->point.y * 1000, t->point.z * 1000);
            };
            contact("cup", r.access.cup);
            contact("rod", r.access.rod);
            if (!r.access.reachable) std::printf("  unreachable: %s\n", r.access.why().c_str());
            if (!r.simulated) {
              std::printf("verdict: unreachable (%s): not simulated\n", r.access.why().c_str());
              return 0;
            }
            std::printf("  id  translation_mm  rotation_deg  left_shelf  collapsed\n");
            for (const auto& m : r.motions)
              std::printf("  %2d  %14.2f  %12.2f  %10s  %9s\n", m.id, m.translation * 1000,
                          m.rotation * 180 / M_PI, m.left_shelf ? "yes" : "no",
                          m.collapsed ? "YES" : "no");
            if (r.blocked != sim::Blocked::no) {
              std::printf("verdict: blocked (%s): the target does not come out\n",
                          sim::to_string(r.blocked));
            } else if (r.collapse_free()) {
              std::printf("verdict: collapse-free\n");
            } else {
              std::printf("verdict: collapse of");
              for (int id : r.collapsed) std::printf(" %d", id);
              std::printf("\n");
            }
            return 0;
          }};
}

}  // namespace shelfpick::cli
