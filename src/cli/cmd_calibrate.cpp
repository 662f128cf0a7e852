// `shelfpick calibrate`: the camera's pose relative to the shelf, estimated from one depth image
// and the intrinsics, written as a camera JSON that `plan --camera` reads (the pose then given).
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>

#include "cli/commands.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "perception/input.hpp"
#include "perception/shelf_frame.hpp"

namespace shelfpick::cli {

Command add_calibrate(CLI::App& root) {
  struct Args {
    std::string depth, depth_range, camera, out;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand(
      "calibrate", "estimate the camera's pose relative to the shelf from a depth image");
  app->add_option("--depth", a->depth,
                  "depth: 16-bit PNG (mm), 8-bit PNG/JPEG with --depth-range, or PCD/PLY cloud")
      ->required();
  app->add_option("--depth-range", a->depth_range, "NEAR,FAR mm of an 8-bit depth image");
  app->add_option("--camera", a->camera,
                  "camera JSON with the intrinsics (width, height, fx, fy, cx, cy or a ROS "
                  "CameraInfo); a pose in it is ignored")
      ->required();
  app->add_option("--out", a->out, "write the camera JSON with the estimated pose here")
      ->required();
  return {app, [a] {
            bool pose_given = false;
            const CameraConfig camera = perception::load_camera(a->camera, &pose_given);
            std::optional<perception::DepthRange> range;
            if (!a->depth_range.empty())
              range = perception::parse_depth_range(a->depth_range, "--depth-range");
            const cv::Mat depth = perception::load_depth(a->depth, range, camera.intrinsics);
            const perception::ShelfFrame f =
                perception::estimate_shelf_frame(depth, camera.intrinsics, Shelf{}, a->depth);
            Json j = to_json(f.camera);
            j["estimate"] = perception::frame_json(f);
            write_file_atomic(a->out, j.dump(2) + "\n");
            std::printf(
                "calibrate: %s estimate, camera at (%.3f, %.3f, %.3f) m in the shelf frame "
                "(x from %s, y from %s, z from %s)%s\n",
                f.source.c_str(), f.camera.position.x, f.camera.position.y, f.camera.position.z,
                f.origin_from[0].c_str(), f.origin_from[1].c_str(), f.origin_from[2].c_str(),
                pose_given ? "; the pose in --camera was ignored" : "");
            return 0;
          }};
}

}  // namespace shelfpick::cli
