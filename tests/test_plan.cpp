// The planner end to end: inputs (8-bit, point clouds, external masks) against the 16-bit depth
// of the same scene, the JSON schema, bad inputs and their exit codes.
#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "common/rng.hpp"
#include "model/model_file.hpp"
#include "model/net.hpp"
#include "perception/input.hpp"
#include "perception/segmenter.hpp"
#include "planner/planner.hpp"
#include "planner/report.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {

namespace fs = std::filesystem;
using test::cli;
using test::expect_error;

using test::work_dir;

double iou(const cv::Mat& a, const cv::Mat& b) {
  const int inter = cv::countNonZero(a & b), uni = cv::countNonZero(a | b);
  return uni ? double(inter) / uni : 0.0;
}

/// Three boxes on the floor at different depths and a box on top of the middle one, set back.
Scene test_scene() {
  Scene s;
  s.objects.push_back({"a", {0.08, 0.10, 0.04}, {{-0.09, 0.20, 0.02}, Quat{}}});
  s.objects.push_back({"b", {0.09, 0.14, 0.05}, {{0.0, 0.17, 0.025}, Quat{}}});
  s.objects.push_back({"c", {0.08, 0.10, 0.03}, {{0.09, 0.24, 0.015}, Quat{}}});
  s.objects.push_back({"d", {0.07, 0.08, 0.03}, {{0.0, 0.20, 0.065}, Quat{}}});
  return s;
}

/// Every segment of `a` has a segment of `b` with IoU >= min_iou, and the counts agree.
void expect_same_segments(const std::vector<perception::Segment>& a,
                          const std::vector<perception::Segment>& b, double min_iou,
                          const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (const auto& s : a) {
    double best = 0;
    for (const auto& t : b) best = std::max(best, iou(s.mask, t.mask));
    EXPECT_GE(best, min_iou) << what << ": segment " << s.id;
  }
}

struct Fixture {
  fs::path dir;
  CameraConfig camera;
  Observation obs;
  std::vector<perception::Segment> segments;  // of the 16-bit depth
};

Fixture make_fixture(const std::string& name) {
  Fixture f;
  f.dir = work_dir(name);
  f.obs = render(test_scene(), f.camera);
  write_png_atomic(f.dir / "depth.png", f.obs.depth);
  f.segments = perception::segment_depth(f.obs.depth, f.camera, {}, "16-bit depth");
  return f;
}

TEST(PlanInputs, EightBitDepthGivesTheSameSegments) {
  Fixture f = make_fixture("plan_8bit");
  ASSERT_EQ(f.segments.size(), 4u);
  const perception::DepthRange range{400, 900};
  write_png_atomic(f.dir / "depth8.png", perception::depth_to_8bit(f.obs.depth, range));
  const cv::Mat d8 = perception::load_depth(f.dir / "depth8.png", range, f.camera.intrinsics);
  // The mapping: every valid pixel within half a grey level (about 1 mm) of the true depth.
  for (int v = 0; v < d8.rows; ++v)
    for (int u = 0; u < d8.cols; ++u) {
      const int truth = f.obs.depth.at<std::uint16_t>(v, u);
      if (truth < 400 || truth > 900) continue;
      ASSERT_NEAR(d8.at<std::uint16_t>(v, u), truth, 1.5) << u << "," << v;
    }
  // With the smoothing `plan` switches on for 8-bit input.
  const perception::SegmenterConfig smooth = perception::settings_for_8bit({}, range);
  EXPECT_EQ(smooth.smooth_radius_px, 3);
  expect_same_segments(f.segments, perception::segment_depth(d8, f.camera, smooth, "8-bit"), 0.9,
                       "8-bit");
}

// JPEG depth (issue 18), as real datasets ship it: 8-bit, often three equal channels, with
// ringing around the black (no return) pixels. Read as the 8-bit PNG is, within the JPEG's
// error, and the same segments; ringing in the black reads as no return, not as far depth.
TEST(PlanInputs, JpegDepthGivesTheSameSegmentsAsTheEightBitPng) {
  Fixture f = make_fixture("plan_jpeg");
  ASSERT_EQ(f.segments.size(), 4u);
  const perception::DepthRange range{400, 900};
  const cv::Mat d8 = perception::depth_to_8bit(f.obs.depth, range);
  write_file_atomic(f.dir / "depth.jpg", encode_image(f.dir / "depth.jpg", d8));
  cv::Mat bgr;
  cv::cvtColor(d8, bgr, cv::COLOR_GRAY2BGR);
  write_file_atomic(f.dir / "depth3.jpg", encode_image(f.dir / "depth3.jpg", bgr));
  for (const char* name : {"depth.jpg", "depth3.jpg"}) {
    const cv::Mat dj = perception::load_depth(f.dir / name, range, f.camera.intrinsics);
    const cv::Mat d8mm = perception::depth_from_8bit(d8, range);
    int far_wrong = 0, valid = 0;
    for (int v = 0; v < dj.rows; ++v)
      for (int u = 0; u < dj.cols; ++u) {
        const int a = dj.at<std::uint16_t>(v, u), b = d8mm.at<std::uint16_t>(v, u);
        if (b == 0) {
          far_wrong += a != 0;  // ringing in the black must not become depth
          continue;
        }
        ++valid;
      }
    EXPECT_LT(far_wrong, 0.001 * dj.total()) << name;
    const perception::SegmenterConfig smooth = perception::settings_for_8bit({}, range);
    expect_same_segments(f.segments, perception::segment_depth(dj, f.camera, smooth, name), 0.85,
                         name);
  }
  // A colour photo saved as .jpg is not a depth image.
  cv::Mat colour(d8.size(), CV_8UC3, cv::Scalar(200, 40, 90));
  write_file_atomic(f.dir / "colour.jpg", encode_image(f.dir / "colour.jpg", colour));
  try {
    perception::load_depth(f.dir / "colour.jpg", range, f.camera.intrinsics);
    ADD_FAILURE() << "a colour JPEG was read as depth";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("colour JPEG"), std::string::npos) << e.what();
  }
  expect_error(cli("render --scene " + (f.dir / "none.json").string() + " --depth " +
                   (f.dir / "x.jpg").string()),
               "none.json");
}

TEST(PlanInputs, PointCloudsGiveTheSameDepthAndSegments) {
  Fixture f = make_fixture("plan_cloud");
  const cv::Mat pts = perception::depth_to_points(f.obs.depth, f.camera.intrinsics);
  pcl::PointCloud<pcl::PointXYZ> organized(pts.cols, pts.rows), loose;
  for (int v = 0; v < pts.rows; ++v)
    for (int u = 0; u < pts.cols; ++u) {
      const cv::Vec3f& p = pts.at<cv::Vec3f>(v, u);
      organized.at(u, v) = pcl::PointXYZ(p[0], p[1], p[2]);
      if (std::isfinite(p[2])) loose.push_back(pcl::PointXYZ(p[0], p[1], p[2]));
    }
  organized.is_dense = false;
  pcl::io::savePCDFileBinary((f.dir / "organized.pcd").string(), organized);
  pcl::io::savePLYFileBinary((f.dir / "loose.ply").string(), loose);
  for (const char* name : {"organized.pcd", "loose.ply"}) {
    const cv::Mat d = perception::load_depth(f.dir / name, std::nullopt, f.camera.intrinsics);
    EXPECT_EQ(cv::countNonZero(d != f.obs.depth), 0) << name;
    expect_same_segments(f.segments, perception::segment_depth(d, f.camera, {}, name), 0.99, name);
  }
}

TEST(PlanInputs, ExternalMaskGivesTheSameSegments) {
  Fixture f = make_fixture("plan_mask");
  cv::Mat mask = f.obs.instance.clone();
  mask.setTo(0, mask == kInstanceShelf);  // an external segmenter labels objects only
  write_png_atomic(f.dir / "mask.png", mask);
  const cv::Mat loaded = perception::load_instance_mask(f.dir / "mask.png", mask.size());
  const auto from_mask =
      perception::segments_from_mask(f.obs.depth, loaded, f.camera, {}, "external mask");
  // The mask also holds crease and step pixels the region growing leaves out: IoU >= 0.85.
  expect_same_segments(f.segments, from_mask, 0.85, "external mask");
  // The renderer's own map (`render --instance`: 255 = the shelf) reads as the same mask.
  write_png_atomic(f.dir / "instance.png", f.obs.instance);
  const cv::Mat rendered = perception::load_instance_mask(f.dir / "instance.png", mask.size());
  EXPECT_EQ(cv::countNonZero(rendered != loaded), 0);
}

TEST(PlanInputs, CameraInfoJson) {
  const fs::path dir = work_dir("plan_caminfo");
  std::ofstream(dir / "info.json")
      << R"({"header": {"frame_id": "cam"}, "width": 320, "height": 240,
             "distortion_model": "plumb_bob", "D": [0, 0, 0, 0, 0],
             "K": [300, 0, 160.5, 0, 301, 119.5, 0, 0, 1],
             "R": [1, 0, 0, 0, 1, 0, 0, 0, 1], "P": [300, 0, 160.5, 0, 0, 301, 119.5, 0, 0, 0, 1, 0]})";
  bool pose = true;
  const CameraConfig c = perception::load_camera(dir / "info.json", &pose);
  EXPECT_EQ(c.intrinsics.width, 320);
  EXPECT_EQ(c.intrinsics.height, 240);
  EXPECT_DOUBLE_EQ(c.intrinsics.fx, 300);
  EXPECT_DOUBLE_EQ(c.intrinsics.fy, 301);
  EXPECT_DOUBLE_EQ(c.intrinsics.cx, 160.5);
  EXPECT_DOUBLE_EQ(c.intrinsics.cy, 119.5);
  EXPECT_FALSE(pose);
}

/// A lite model with random weights (the CLI's behaviour, not the prediction, is tested).
fs::path random_model(const fs::path& dir,
                      model::ModelConfig config = model::preset_config("lite")) {
  torch::manual_seed(3);
  model::CollapseNet net(config);
  const fs::path p = dir / "random.model";
  model::save_model(net, p);
  return p;
}

TEST(PlanCli, JsonValidatesAgainstTheSchemaAndPicturesAreWritten) {
  Fixture f = make_fixture("plan_cli");
  const fs::path model = random_model(f.dir);
  const std::string schema = (fs::path(SHELFPICK_SOURCE_DIR) / "docs/plan.schema.json").string();
  const std::string base =
      "plan --model " + model.string() + " --depth " + (f.dir / "depth.png").string();
  const auto r = cli(base + " --out " + (f.dir / "plan.json").string() + " --images " +
                     (f.dir / "img").string() + " --timing --threads 1");
  ASSERT_TRUE(r.code == 0 || r.code == 4) << r.out;
  for (const char* pic : {"segmentation.png", "chosen.png", "candidates.png"})
    EXPECT_FALSE(cv::imread((f.dir / "img" / pic).string()).empty()) << pic;
  const Json j = read_json_file(f.dir / "plan.json");
  EXPECT_EQ(j["segments"].size(), 4u);
  EXPECT_EQ(j["candidates"].size(), 16u);  // 4 x 3 pairs + 4 without support
  EXPECT_TRUE(j.contains("timing_ms"));
  EXPECT_EQ(std::system(("/usr/bin/python3 -m jsonschema -i " + (f.dir / "plan.json").string() +
                         " " + schema)
                            .c_str()),
            0);
  // The measured depth noise and the smoothing applied: a render rounded to whole mm (noise
  // 1/sqrt(12) mm before the second differences) is not smoothed; with 3 mm noise (1.1-1.3 mm
  // at these boxes) a 3 x 3 window is.
  EXPECT_LT(j["image"]["depth_noise_mm"].get<double>(), 0.5);
  EXPECT_EQ(j["image"]["smooth_radius_px"], 0);
  Rng rng(5);
  write_png_atomic(f.dir / "noisy.png",
                   apply_noise(f.obs.depth, parse_noise("gaussian=3", "noise"), rng));
  const auto noisy =
      cli("plan --model " + model.string() + " --depth " + (f.dir / "noisy.png").string() +
          " --out " + (f.dir / "noisy.json").string());
  ASSERT_TRUE(noisy.code == 0 || noisy.code == 4) << noisy.out;
  const Json jn = read_json_file(f.dir / "noisy.json");
  EXPECT_GT(jn["image"]["depth_noise_mm"].get<double>(), 1.0);
  EXPECT_EQ(jn["image"]["smooth_radius_px"], 1);
  // --feasible-only: infeasible candidates have no r_c (null, still valid); feasible ones keep
  // theirs.
  const auto fo = cli(base + " --feasible-only --out " + (f.dir / "feasible.json").string());
  ASSERT_TRUE(fo.code == 0 || fo.code == 4) << fo.out;
  const Json jf = read_json_file(f.dir / "feasible.json");
  ASSERT_EQ(jf["candidates"].size(), j["candidates"].size());
  EXPECT_FALSE(jf["score_infeasible"].get<bool>());
  for (const Json& c : jf["candidates"]) {
    EXPECT_EQ(c["risk"].is_null(), !c["feasible"].get<bool>());
    if (c["risk"].is_null()) continue;
    for (const Json& d : j["candidates"])
      if (d["extract"] == c["extract"] && d["support"] == c["support"]) {
        EXPECT_NEAR(d["risk"].get<double>(), c["risk"].get<double>(), 3.0 / (256 * 256));
      }
  }
  EXPECT_EQ(std::system(("/usr/bin/python3 -m jsonschema -i " + (f.dir / "feasible.json").string() +
                         " " + schema)
                            .c_str()),
            0);
  // Target mode with a camera file without a pose: the pose is estimated from the shelf's
  // planes (the render's camera is the simulator's default, known here), still valid.
  std::ofstream(f.dir / "cam.json")
      << R"({"width": 256, "height": 256, "fx": 380, "fy": 380, "cx": 127.5, "cy": 127.5})";
  const auto t = cli(base + " --camera " + (f.dir / "cam.json").string() +
                     " --mode target --target 1 --out " + (f.dir / "target.json").string());
  ASSERT_TRUE(t.code == 0 || t.code == 4) << t.out;
  const Json jt = read_json_file(f.dir / "target.json");
  EXPECT_EQ(jt["candidates"].size(), 4u);  // 3 supports + none
  EXPECT_TRUE(jt["shelf_frame"].get<bool>());
  EXPECT_EQ(jt["pose"]["source"], "planes");
  EXPECT_LE((vec3_from_json(jt["pose"]["position_m"], "p") - CameraConfig{}.position).norm(), 0.01);
  EXPECT_TRUE(jt["segments"][0].contains("centroid_shelf_m"));
  EXPECT_EQ(j["pose"]["source"], "given");  // no --camera: the simulator's camera
  EXPECT_EQ(std::system(("/usr/bin/python3 -m jsonschema -i " + (f.dir / "target.json").string() +
                         " " + schema)
                            .c_str()),
            0);
  // The schema rejects a broken plan (so the check above can fail).
  Json broken = j;
  broken.erase("candidates");
  write_file_atomic(f.dir / "broken.json", broken.dump());
  EXPECT_NE(std::system(("/usr/bin/python3 -m jsonschema -i " + (f.dir / "broken.json").string() +
                         " " + schema + " 2>/dev/null")
                            .c_str()),
            0);
}

// Issue 38's outcome heads in the plan JSON: each scored candidate's probabilities, the outcome
// risk made of them (by default 1 - (1 - p_collapse)(1 - p_blocked)), the ranking by it
// (--ranking auto or outcome), all valid against the schema; by default r_c ranks; a model
// without heads cannot rank by them.
TEST(PlanCli, OutcomeHeadsAreInThePlanJsonAndRankIt) {
  Fixture f = make_fixture("plan_outcomes");
  model::ModelConfig mc = model::preset_config("lite");
  mc.outcomes = 3;
  const fs::path model = random_model(f.dir, mc);
  const std::string schema = (fs::path(SHELFPICK_SOURCE_DIR) / "docs/plan.schema.json").string();
  const std::string base = "plan --model " + model.string() + " --depth " +
                           (f.dir / "depth.png").string() + " --threads 1";
  const auto r = cli(base + " --ranking auto --out " + (f.dir / "plan.json").string());
  ASSERT_TRUE(r.code == 0 || r.code == 4) << r.out;
  const Json j = read_json_file(f.dir / "plan.json");
  EXPECT_EQ(j["ranking"], "outcome");
  double last = -1;
  for (const Json& c : j["candidates"]) {
    if (c["risk"].is_null()) continue;
    ASSERT_TRUE(c.contains("outcome")) << c.dump();
    const double pc = c["outcome"]["collapse"].get<double>();
    const double pb = c["outcome"]["blocked"].get<double>();
    const double pu = c["outcome"]["unreachable"].get<double>();
    for (double p : {pc, pb, pu}) EXPECT_TRUE(p > 0 && p < 1) << c.dump();
    const double risk = c["outcome_risk"].get<double>();
    EXPECT_NEAR(risk, 1 - (1 - pc) * (1 - pb), 1e-9);
    EXPECT_GE(risk, last);  // ranked by it
    last = risk;
  }
  EXPECT_EQ(std::system(("/usr/bin/python3 -m jsonschema -i " + (f.dir / "plan.json").string() +
                         " " + schema)
                            .c_str()),
            0);
  const auto rc = cli(base + " --out " + (f.dir / "rc.json").string());  // the default: r_c
  ASSERT_TRUE(rc.code == 0 || rc.code == 4) << rc.out;
  const Json jr = read_json_file(f.dir / "rc.json");
  EXPECT_EQ(jr["ranking"], "rc");
  last = -1;
  for (const Json& c : jr["candidates"]) {
    if (c["risk"].is_null()) continue;
    EXPECT_GE(c["risk"].get<double>(), last);
    last = c["risk"].get<double>();
  }
  // Without heads: auto ranks by r_c and the JSON has no outcome; "outcome" is refused.
  fs::create_directories(f.dir / "plain");
  const fs::path plain = random_model(f.dir / "plain");
  const auto np = cli("plan --model " + plain.string() + " --depth " +
                      (f.dir / "depth.png").string() + " --ranking outcome --threads 1");
  EXPECT_EQ(np.code, 1) << np.out;
  EXPECT_NE(np.out.find("no outcome heads"), std::string::npos) << np.out;
  const auto bad = cli(base + " --ranking best");
  EXPECT_EQ(bad.code, 1) << bad.out;
  EXPECT_NE(bad.out.find("ranking"), std::string::npos) << bad.out;
}

TEST(PlanCli, OneObjectHasOnlyItsNoSupportCandidate) {
  const fs::path dir = work_dir("plan_one");
  Scene s;
  s.objects.push_back({"a", {0.10, 0.10, 0.04}, {{0.0, 0.20, 0.02}, Quat{}}});
  write_png_atomic(dir / "depth.png", render(s, CameraConfig{}).depth);
  const auto r = cli("plan --model " + random_model(dir).string() + " --depth " +
                     (dir / "depth.png").string() + " --out " + (dir / "plan.json").string());
  ASSERT_TRUE(r.code == 0 || r.code == 4) << r.out;
  const Json j = read_json_file(dir / "plan.json");
  ASSERT_EQ(j["candidates"].size(), 1u);
  EXPECT_TRUE(j["candidates"][0]["support"].is_null());
}

TEST(PlanCli, NoSafeActionHasItsOwnExitCode) {
  Fixture f = make_fixture("plan_nosafe");
  std::ofstream(f.dir / "big_cup.json") << R"({"feasibility": {"suction_diameter_m": 0.5}})";
  const auto r =
      cli("plan --model " + random_model(f.dir).string() + " --depth " +
          (f.dir / "depth.png").string() + " --config " + (f.dir / "big_cup.json").string() +
          " --out " + (f.dir / "plan.json").string());
  EXPECT_EQ(r.code, 4) << r.out;
  const Json j = read_json_file(f.dir / "plan.json");
  EXPECT_EQ(j["status"], "no_safe_action");
  EXPECT_TRUE(j["action"].is_null());
  EXPECT_EQ(j["no_action_reason"], "no candidate is feasible");
  // The same cup from the command line.
  const auto flag = cli("plan --model " + random_model(f.dir).string() + " --depth " +
                        (f.dir / "depth.png").string() + " --suction-mm 500 --out " +
                        (f.dir / "flag.json").string());
  EXPECT_EQ(flag.code, 4) << flag.out;
  EXPECT_EQ(read_json_file(f.dir / "flag.json")["no_action_reason"], "no candidate is feasible");
}

TEST(PlanCli, BadInputs) {
  Fixture f = make_fixture("plan_bad");
  const std::string model = random_model(f.dir).string();
  const std::string depth = (f.dir / "depth.png").string();
  auto plan = [&](const std::string& args) { return cli("plan --model " + model + " " + args); };
  // Missing and corrupt files.
  expect_error(plan("--depth " + (f.dir / "nope.png").string()), "nope.png");
  write_file_atomic(f.dir / "corrupt.png", "not a png");
  expect_error(plan("--depth " + (f.dir / "corrupt.png").string()), "corrupt.png");
  expect_error(cli("plan --model " + (f.dir / "none.model").string() + " --depth " + depth),
               "none.model");
  expect_error(plan("--depth " + depth + " --camera " + (f.dir / "nocam.json").string()),
               "nocam.json");
  expect_error(plan("--depth " + depth + " --suction-mm 0"), "--suction-mm");
  // Size disagreeing with the intrinsics.
  std::ofstream(f.dir / "cam320.json")
      << R"({"width": 320, "height": 240, "fx": 300, "fy": 300, "cx": 160, "cy": 120})";
  expect_error(plan("--depth " + depth + " --camera " + (f.dir / "cam320.json").string()),
               "intrinsics");
  // All-zero depth, NaN depth (float image), 8-bit without a range, 16-bit with one.
  write_png_atomic(f.dir / "zero.png", cv::Mat::zeros(256, 256, CV_16UC1));
  expect_error(plan("--depth " + (f.dir / "zero.png").string()), "no valid pixel");
  cv::imwrite((f.dir / "nan.tiff").string(),
              cv::Mat(256, 256, CV_32FC1, cv::Scalar(std::numeric_limits<float>::quiet_NaN())));
  expect_error(plan("--depth " + (f.dir / "nan.tiff").string()), "no valid pixel");
  write_png_atomic(f.dir / "grey.png", cv::Mat(256, 256, CV_8UC1, cv::Scalar(100)));
  expect_error(plan("--depth " + (f.dir / "grey.png").string()), "--depth-range");
  expect_error(plan("--depth " + depth + " --depth-range 400,900"), "16-bit");
  expect_error(plan("--depth " + (f.dir / "grey.png").string() + " --depth-range 900,400"),
               "NEAR < FAR");
  // A point cloud without a valid point.
  pcl::PointCloud<pcl::PointXYZ> empty_cloud;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i = 0; i < 10; ++i) empty_cloud.push_back(pcl::PointXYZ(nan, nan, nan));
  empty_cloud.is_dense = false;
  pcl::io::savePCDFileASCII((f.dir / "nan.pcd").string(), empty_cloud);
  expect_error(plan("--depth " + (f.dir / "nan.pcd").string()), "no valid point");
  write_file_atomic(f.dir / "junk.ply", "ply\nformat nonsense\n");
  expect_error(plan("--depth " + (f.dir / "junk.ply").string()), "junk.ply");
  // Targets that are not objects.
  expect_error(plan("--depth " + depth + " --mode target --target 9"), "--target 9");
  expect_error(plan("--depth " + depth + " --mode target --target-pixel 2,2"), "no object");
  expect_error(plan("--depth " + depth + " --mode target --target-pixel 999,2"), "outside");
  expect_error(plan("--depth " + depth + " --mode target"), "--target");
  // No object: an empty shelf.
  write_png_atomic(f.dir / "shelf.png", render(Scene{}, f.camera).depth);
  expect_error(plan("--depth " + (f.dir / "shelf.png").string()), "no object");
  // A LibTorch archive that is not a collapse model, and a file that is no archive at all.
  torch::save(torch::ones({3}), (f.dir / "tensor.pt").string());
  expect_error(cli("plan --model " + (f.dir / "tensor.pt").string() + " --depth " + depth),
               "tensor.pt");
  expect_error(cli("plan --model " + depth + " --depth " + depth), "depth.png");
  // A mask of the wrong size, and bad settings.
  write_png_atomic(f.dir / "mask_small.png", cv::Mat(10, 10, CV_8UC1, cv::Scalar(1)));
  expect_error(plan("--depth " + depth + " --mask " + (f.dir / "mask_small.png").string()),
               "mask_small.png");
  expect_error(plan("--depth " + depth + " --threshold 1.5"), "threshold");
  // Values that an earlier version read as "not given" (and silently ignored).
  expect_error(plan("--depth " + depth + " --threshold -0.5"), "threshold");
  expect_error(plan("--depth " + depth + " --max-risk -1"), "max r_c");
  expect_error(plan("--depth " + depth + " --batch 0"), "batch");
  expect_error(plan("--depth " + depth + " --suction-mm -1"), "--suction-mm");
  // Planner settings files that must be refused, with the words the error must contain.
  auto bad_settings = [&](const std::string& name, const std::string& json,
                          const std::string& mentions) {
    std::ofstream(f.dir / name) << json;
    expect_error(plan("--depth " + depth + " --config " + (f.dir / name).string()), mentions);
  };
  bad_settings("typo.json", R"({"feasibility": {"suction_diameter": 0.02}})", "suction_diameter");
  bad_settings("negative.json", R"({"segmentation": {"fill_no_return_px": -1}})",
               "fill_no_return_px");
  bad_settings("zero_split.json", R"({"segmentation": {"split_rms_mm": 0}})", "split_rms_mm");
  bad_settings("smooth.json", R"({"segmentation": {"smooth_radius_px": -2}})",
               "'smooth_radius_px' must be an integer in [-1, 50]");
  // Bad inputs exit with 1 (errors), not 4 (no safe action) or a crash.
  EXPECT_EQ(plan("--depth " + (f.dir / "zero.png").string()).code, 1);
}

}  // namespace
}  // namespace shelfpick

namespace shelfpick {
namespace {

// The stand-in for a real 8-bit structured-light photo (scripts/make_test_photo.sh): noise,
// dropouts, missing edges and 2.4 mm depth steps. Each box covering >= 1% of the image is found
// (most of it in one segment, which is mostly that box), and nothing on the shelf is a segment.
TEST(PlanInputs, NoisyEightBitPhotoFindsTheBoxes) {
  const fs::path data = fs::path(SHELFPICK_SOURCE_DIR) / "tests/data";
  bool pose = false;
  const CameraConfig camera = perception::load_camera(data / "structured_light_camera.json", &pose);
  EXPECT_TRUE(pose);
  const cv::Mat depth = perception::load_depth(
      data / "structured_light_8bit.png", perception::DepthRange{400, 1000}, camera.intrinsics);
  const cv::Mat truth = read_png(data / "structured_light_instance.png");
  // What `plan --depth-range 400,1000` uses.
  const perception::SegmenterConfig cfg =
      perception::settings_for_8bit({}, perception::DepthRange{400, 1000});
  EXPECT_DOUBLE_EQ(cfg.coplanar_mm, 1.5 * 600.0 / 254);
  const auto segs = perception::segment_depth(depth, camera, cfg, "photo");
  const cv::Mat shelf = truth == kInstanceShelf;
  for (const auto& s : segs)
    EXPECT_LT(cv::countNonZero(s.mask & shelf), 0.05 * s.area) << "segment " << s.id;
  int found = 0, objects = 0;
  for (int k = 1; k < 255; ++k) {
    const cv::Mat obj = truth == k;
    const int area = cv::countNonZero(obj);
    if (area < 0.01 * truth.total()) continue;
    ++objects;
    for (const auto& s : segs) {
      const int inter = cv::countNonZero(obj & s.mask);
      if (inter >= 0.7 * area && inter >= 0.8 * s.area) ++found;
    }
  }
  EXPECT_EQ(objects, 3);  // the fourth box is mostly hidden (under 1% of the image)
  EXPECT_EQ(found, objects);
}

}  // namespace
}  // namespace shelfpick

namespace shelfpick {
namespace {

/// Scores candidate i with r_c = risks[pair] (that fraction of the image's pixels at p_C = 0.9,
/// the first rows), independent of the images.
class StubScorer : public planner::CandidateScorer {
 public:
  std::map<std::pair<int, int>, double> risks;  // (E index, S index or -1) -> r_c
  std::vector<cv::Mat> score(const cv::Mat& depth, const std::vector<cv::Mat>&,
                             const std::vector<std::pair<int, int>>& pairs,
                             planner::Timing&) override {
    std::vector<cv::Mat> out;
    for (const auto& p : pairs) {
      cv::Mat m = cv::Mat::zeros(depth.size(), CV_32FC1);
      const auto it = risks.find(p);
      const double r = it == risks.end() ? 0.5 : it->second;
      const int pixels = static_cast<int>(std::lround(r * m.total()));
      for (int i = 0; i < pixels; ++i) m.at<float>(i / m.cols, i % m.cols) = 0.9f;
      out.push_back(m);
    }
    return out;
  }
  std::string name() const override { return "stub"; }
};

/// A 20 mm cup and tools 20 mm apart: every candidate of the test scene is feasible.
planner::PlannerConfig small_cup() {
  planner::PlannerConfig c;
  c.feasibility.suction_diameter = 0.02;
  c.feasibility.min_tool_distance = 0.02;
  return c;
}

planner::Plan stub_plan(const std::map<std::pair<int, int>, double>& risks,
                        planner::PlannerConfig config = small_cup()) {
  auto stub = std::make_unique<StubScorer>();
  stub->risks = risks;
  planner::PlanInput in;
  in.depth = render(test_scene(), in.camera).depth;
  return planner::Planner(std::move(stub), config).plan(in);
}

TEST(PlannerStub, ArgminFeasibleIsChosenInfeasibleSkippedNoneGivesNoSafeAction) {
  // Segments (left to right): 0 = a, 1 = b with d on top (1 and 2 by x), 3 = c. Risks set by
  // the test; all others 0.5.
  const planner::Plan p = stub_plan({{{3, 0}, 0.01}, {{1, -1}, 0.02}, {{2, 1}, 0.03}});
  ASSERT_EQ(p.segments.size(), 4u);
  for (const auto& c : p.candidates) {
    EXPECT_TRUE(c.feasible) << c.infeasible_reason;
  }
  ASSERT_EQ(p.candidates.size(), 16u);
  ASSERT_TRUE(p.chosen);
  EXPECT_NEAR(p.candidates[0].risk, 0.01, 1e-4);  // ranked by r_c
  EXPECT_NEAR(p.candidates[1].risk, 0.02, 1e-4);
  const planner::Candidate* c = p.chosen_candidate();
  EXPECT_EQ(c->pair.extract, 3);
  EXPECT_EQ(c->pair.support, std::optional<int>(0));
  // With supports infeasible (tools at least 1 m apart), the best no-support candidate wins.
  planner::PlannerConfig far = small_cup();
  far.feasibility.min_tool_distance = 1.0;
  const planner::Plan q = stub_plan({{{3, 0}, 0.01}, {{1, -1}, 0.02}, {{2, 1}, 0.03}}, far);
  ASSERT_TRUE(q.chosen);
  EXPECT_FALSE(q.candidates[0].feasible);
  EXPECT_NE(q.candidates[0].infeasible_reason.find("apart"), std::string::npos);
  EXPECT_EQ(q.chosen_candidate()->pair.extract, 1);
  EXPECT_FALSE(q.chosen_candidate()->pair.support);
  // Scoring only the feasible candidates: the same choice; the infeasible ones are unscored,
  // ranked after every scored one, and the scorer never saw them.
  planner::PlannerConfig far_only = far;
  far_only.score_infeasible = false;
  const planner::Plan q2 = stub_plan({{{3, 0}, 0.01}, {{1, -1}, 0.02}, {{2, 1}, 0.03}}, far_only);
  ASSERT_TRUE(q2.chosen);
  EXPECT_EQ(q2.chosen_candidate()->pair, q.chosen_candidate()->pair);
  ASSERT_EQ(q2.candidates.size(), 16u);
  bool unscored_seen = false;
  int scored = 0;
  for (const auto& c : q2.candidates) {
    EXPECT_EQ(c.scored, c.feasible);
    if (!c.scored) unscored_seen = true;
    if (c.scored) {
      ++scored;
      EXPECT_FALSE(unscored_seen) << "a scored candidate after an unscored one";
    }
  }
  EXPECT_EQ(scored, 4);  // the four no-support candidates
  // A cup bigger than every face: nothing is feasible.
  planner::PlannerConfig big;
  big.feasibility.suction_diameter = 0.5;
  const planner::Plan r = stub_plan({}, big);
  EXPECT_FALSE(r.chosen);
  EXPECT_EQ(r.no_action_reason, "no candidate is feasible");
  // Every feasible r_c above the maximum.
  planner::PlannerConfig strict = small_cup();
  strict.max_risk = 0.1;
  const planner::Plan s = stub_plan({}, strict);
  EXPECT_FALSE(s.chosen);
  EXPECT_NE(s.no_action_reason.find("above the maximum"), std::string::npos);
}

// Run lengths of masks whose answer is written out by hand: row-major, outside first.
TEST(PlanPictures, MaskRunsOfHandBuiltMasks) {
  const cv::Mat a = (cv::Mat_<std::uint8_t>(3, 4) << 0, 255, 255, 0, 0, 0, 0, 0, 1, 1, 1, 1);
  EXPECT_EQ(planner::mask_runs(a), (std::vector<int>{1, 2, 5, 4}));
  EXPECT_EQ(planner::mask_runs(cv::Mat::zeros(3, 4, CV_8UC1)), (std::vector<int>{12}));
  const cv::Mat b = (cv::Mat_<std::uint8_t>(2, 2) << 7, 0, 0, 7);  // starts inside
  EXPECT_EQ(planner::mask_runs(b), (std::vector<int>{0, 1, 2, 1}));
  EXPECT_THROW(planner::mask_runs(cv::Mat::zeros(2, 2, CV_32FC1)), Error);
}

// Issue 41's regions, what the page draws a clicked candidate from. The stub scorer puts
// p_C = 0.9 on the first r_c x (pixels) pixels in raster order and 0 elsewhere, so at the
// threshold 0.5 the best candidate's (r_c 0.01 of 256 x 256) C region is exactly the first 655
// pixels; every segment's runs give back its mask; the suction cup's pixel lies on E's mask
// and the support rod's on S's (each tool acts on its own object's face).
TEST(PlanPictures, RegionsGiveEachCandidatesCollapseRegionSegmentsAndTools) {
  const planner::Plan p = stub_plan({{{3, 0}, 0.01}, {{1, -1}, 0.02}, {{2, 1}, 0.03}});
  planner::PlanInput in;
  in.depth = render(test_scene(), in.camera).depth;
  const Json r = planner::PlanPainter(p, in, 0.5).regions();
  ASSERT_EQ(r["width"], 256);
  ASSERT_EQ(r["height"], 256);
  ASSERT_EQ(r["candidates"].size(), p.candidates.size());
  EXPECT_EQ(r["candidates"][0]["rank"], 1);
  EXPECT_EQ(r["candidates"][0]["collapse_runs"], Json({0, 655, 256 * 256 - 655}));
  ASSERT_EQ(r["segments"].size(), p.segments.size());
  for (std::size_t i = 0; i < p.segments.size(); ++i) {
    EXPECT_EQ(r["segments"][i]["id"], p.segments[i].id);
    const cv::Mat back = test::mask_from_runs(r["segments"][i]["runs"], 256, 256);
    ASSERT_FALSE(back.empty()) << "segment " << i << ": the runs do not cover the image";
    EXPECT_EQ(cv::countNonZero(back != (p.segments[i].mask > 0)), 0) << "segment " << i;
  }
  for (std::size_t i = 0; i < p.candidates.size(); ++i) {
    const planner::Candidate& c = p.candidates[i];
    const Json& rc = r["candidates"][i];
    auto on = [&](const Json& px, int segment) {
      const cv::Point q(static_cast<int>(std::lround(px[0].get<double>())),
                        static_cast<int>(std::lround(px[1].get<double>())));
      return q.inside(cv::Rect(0, 0, 256, 256)) && p.segment(segment).mask.at<std::uint8_t>(q) > 0;
    };
    ASSERT_TRUE(c.suction);
    EXPECT_TRUE(on(rc["suction_px"], c.pair.extract)) << "candidate " << i + 1;
    EXPECT_EQ(rc["support_px"].is_null(), !c.pair.support);
    if (c.pair.support) {
      EXPECT_TRUE(on(rc["support_px"], *c.pair.support)) << "candidate " << i + 1;
    }
  }
  // Without the probabilities (a plan made without pictures) no region is claimed.
  planner::PlannerConfig none = small_cup();
  none.keep_probabilities = false;
  const planner::Plan q = stub_plan({}, none);
  EXPECT_TRUE(
      planner::PlanPainter(q, in, 0.5).regions()["candidates"][0]["collapse_runs"].is_null());
}

}  // namespace
}  // namespace shelfpick

namespace shelfpick {
namespace {

TEST(Demo, RunsAndWritesTheReport) {
  const fs::path dir = work_dir("demo");
  const auto r = cli("demo --seed 2 --threads 1 --out " + (dir / "report").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("outcome:"), std::string::npos) << r.out;
  for (const char* f : {"report.md", "observation.png", "segmentation.png", "chosen.png",
                        "candidates.png", "before.png", "after.png", "plan.json"})
    EXPECT_TRUE(fs::exists(dir / "report" / f)) << f;
}

}  // namespace
}  // namespace shelfpick
