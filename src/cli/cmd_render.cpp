#include <cstdio>
#include <memory>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "cli/commands.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "dataset/labels.hpp"
#include "perception/input.hpp"

namespace shelfpick::cli {

Command add_render(CLI::App& root) {
  struct Args {
    SettingsOptions settings;
    std::string scene, depth, instance, preview, noise, depth_range, camera_json, artefacts;
    bool black_outside = false;
    std::uint64_t seed = 1;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand("render", "render a scene's depth image and instance map");
  app->add_option("--scene", a->scene, "scene JSON")->required();
  app->add_option("--depth", a->depth,
                  "depth image to write: 16-bit PNG (mm), or 8-bit PNG/JPEG with --depth-range")
      ->required();
  app->add_option("--instance", a->instance, "8-bit instance map PNG to write");
  app->add_option("--preview", a->preview, "colour picture of the instance map");
  app->add_option("--noise", a->noise, "depth noise model (see generate --noise)");
  app->add_option("--artefacts", a->artefacts,
                  "real-sensor artefacts before the noise: shadow=BASELINE_M (structured-light "
                  "shadows, projector to the right), labels=N (dark labels without a return)");
  app->add_flag("--black-outside-range", a->black_outside,
                "with --depth-range: depths outside it are stored as 0 (no data), not clamped");
  app->add_option("--seed", a->seed, "seed of the noise");
  app->add_option("--depth-range", a->depth_range,
                  "write an 8-bit depth image instead: NEAR,FAR mm (255 = near, 0 = no data)");
  app->add_option("--camera-json", a->camera_json,
                  "also write the camera (intrinsics and pose) as JSON for plan --camera");
  a->settings.add(*app, {"camera", "noise"});
  return {app, [a] {
            const GeneratorConfig c = a->settings.load("render", {"camera", "noise"});
            const Scene scene = load_scene(a->scene);
            const Observation obs = render(scene, c.camera);
            cv::Mat depth = obs.depth;
            const SensorArtefacts artefacts = parse_artefacts(a->artefacts, "--artefacts");
            if (artefacts.enabled()) {
              Rng rng(a->seed ^ 0x9e3779b97f4a7c15ULL);  // its own stream: noise draws unchanged
              depth = apply_artefacts(depth, obs.instance, c.camera.intrinsics.fx, artefacts, rng);
            }
            const NoiseModel noise =
                a->noise.empty() ? c.noise : parse_noise(a->noise, "--noise");  // --noise wins
            if (noise.enabled()) {
              Rng rng(a->seed);
              depth = apply_noise(depth, noise, rng);
            }
            if (!a->depth_range.empty())
              depth = perception::depth_to_8bit(
                  depth, perception::parse_depth_range(a->depth_range, "--depth-range"),
                  a->black_outside);
            else if (a->black_outside)
              throw Error("--black-outside-range needs --depth-range");
            if (is_jpeg(a->depth) && a->depth_range.empty())
              throw Error(a->depth + ": a JPEG depth image is 8-bit; give --depth-range NEAR,FAR");
            FileBatch files;  // all of them or none
            files.add_image(a->depth, depth);
            if (!a->camera_json.empty())
              files.add(a->camera_json, to_json(c.camera).dump(2) + "\n");
            if (!a->instance.empty()) files.add_png(a->instance, obs.instance);
            if (!a->preview.empty()) files.add_png(a->preview, instance_preview(obs.instance));
            files.commit();
            std::printf("rendered %d x %d to %s\n", obs.intrinsics.width, obs.intrinsics.height,
                        a->depth.c_str());
            return 0;
          }};
}

}  // namespace shelfpick::cli
