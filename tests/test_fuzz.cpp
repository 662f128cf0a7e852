// A seeded random-mutation fuzzer over every reader of user files (issue 21). Each reader is fed
// valid inputs mutated at random (bit flips, byte runs, truncation, duplication, and in JSON
// extreme numbers, wrong types and deleted keys); it must either accept the input or throw
// shelfpick::Error, never crash, hang or throw anything else. CI runs a bounded number of
// inputs per reader; SHELFPICK_FUZZ_INPUTS=N runs N per reader (longer, on demand), and
// SHELFPICK_FUZZ_SEED=S another sequence. Each test prints how many inputs it tried.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "camera/camera.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "dataset/config.hpp"
#include "dataset/reader.hpp"
#include "dataset/store.hpp"
#include "model/model_file.hpp"
#include "perception/input.hpp"
#include "perception/segmenter.hpp"
#include "planner/plan_config.hpp"
#include "scene/object_set.hpp"
#include "scene/scene.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {
namespace fs = std::filesystem;

int inputs_per_reader(int ci_default) {
  const char* n = std::getenv("SHELFPICK_FUZZ_INPUTS");
  return n ? std::max(1, std::atoi(n)) : ci_default;
}

std::uint32_t fuzz_seed() {
  const char* s = std::getenv("SHELFPICK_FUZZ_SEED");
  return s ? static_cast<std::uint32_t>(std::strtoul(s, nullptr, 10)) : 21u;
}

/// Byte-level mutations of `in`.
std::string mutate_bytes(std::string s, std::mt19937& rng) {
  const int edits = 1 + static_cast<int>(rng() % 4);
  for (int e = 0; e < edits; ++e) {
    if (s.empty()) s = std::string(1, static_cast<char>(rng()));
    const std::size_t at = rng() % s.size();
    switch (rng() % 7) {
      case 0:  // flip a bit
        s[at] = static_cast<char>(s[at] ^ (1 << (rng() % 8)));
        break;
      case 1:  // a random byte
        s[at] = static_cast<char>(rng());
        break;
      case 2:  // truncate
        s.resize(at);
        break;
      case 3:  // delete a run
        s.erase(at, 1 + rng() % 64);
        break;
      case 4:  // insert random bytes
        s.insert(at, std::string(1 + rng() % 16, static_cast<char>(rng())));
        break;
      case 5:  // duplicate a run
        s.insert(at, s.substr(at, 1 + rng() % 256));
        break;
      default:  // an extreme digit string
        s.insert(at, std::to_string(rng()) + "99999999999");
        break;
    }
  }
  return s;
}

/// Structure-aware mutations of a JSON value: a random node becomes an extreme number, another
/// type, or disappears.
void mutate_json(Json& j, std::mt19937& rng) {
  static const std::vector<Json> extremes = {Json(1e308),
                                             Json(-1e308),
                                             Json(-1),
                                             Json(0),
                                             Json(std::int64_t(4294967297)),
                                             Json(std::uint64_t(18446744073709551615ull)),
                                             Json(-2147483649ll),
                                             Json(0.5),
                                             Json("x"),
                                             Json::array(),
                                             Json::object(),
                                             Json(nullptr),
                                             Json(true)};
  Json* node = &j;
  for (int depth = 0; depth < 6 && (node->is_object() || node->is_array()) && !node->empty();
       ++depth) {
    if (rng() % 3 == 0) break;
    auto it = node->begin();
    std::advance(it, static_cast<long>(rng() % node->size()));
    if (rng() % 5 == 0 && node->is_object()) {  // delete this key
      node->erase(it.key());
      return;
    }
    node = &*it;
  }
  *node = extremes[rng() % extremes.size()];
}

enum class Outcome { accepted, refused };

/// Runs `read` on every input; a crash ends the test binary, anything thrown that is not an
/// Error fails the test with the input's number.
void fuzz(const std::string& name, int count, const std::function<std::string(int)>& input,
          const std::function<void(const std::string&)>& read) {
  int accepted = 0, refused = 0;
  for (int i = 0; i < count; ++i) {
    const std::string data = input(i);
    try {
      read(data);
      ++accepted;
    } catch (const Error&) {
      ++refused;
    } catch (const std::exception& e) {
      ADD_FAILURE() << name << " input " << i << ": not an Error but " << typeid(e).name() << ": "
                    << e.what();
    } catch (...) {
      ADD_FAILURE() << name << " input " << i << ": an exception of an unknown type";
    }
  }
  std::printf("[ fuzz     ] %s: %d inputs, %d accepted, %d refused with a message\n", name.c_str(),
              count, accepted, refused);
}

/// Fuzzes a JSON reader: half the inputs byte-mutated text, half structure-mutated values.
void fuzz_json(const std::string& name, const Json& valid,
               const std::function<void(const Json&)>& read) {
  std::mt19937 rng(fuzz_seed());
  const std::string text = valid.dump(1);
  fuzz(
      name, inputs_per_reader(300),
      [&](int i) {
        if (i % 2 == 0) return mutate_bytes(text, rng);
        Json j = valid;
        for (int k = 0, n = 1 + static_cast<int>(rng() % 3); k < n; ++k) mutate_json(j, rng);
        return j.dump();
      },
      [&](const std::string& data) { read(parse_json(data, name)); });
}

const std::string kSource = SHELFPICK_SOURCE_DIR;

TEST(Fuzz, JsonReaders) {
  fuzz_json("object set", read_json_file(kSource + "/configs/objects/various.json"),
            [](const Json& j) { object_set_from_json(j, "set"); });
  fuzz_json("camera",
            Json::parse(R"({"width": 256, "height": 192, "fx": 220, "fy": 220, "cx": 127.5,
                            "cy": 95.5, "position_m": [0, -0.45, 0.2], "look_at_m": [0, 0.2, 0.2],
                            "max_range_m": 3})"),
            [](const Json& j) { camera_from_json(j, "camera"); });
  GeneratorConfig g;
  g.objects = load_object_set(kSource + "/configs/objects/various.json");
  fuzz_json("settings", settings_to_json(g), [&](const Json& j) {
    GeneratorConfig c = g;
    apply_settings(c, j, "settings");
    validate(c);
  });
  fuzz_json("planner settings", to_json(planner::PlannerConfig{}),
            [](const Json& j) { planner::planner_config_from_json(j, "plan settings"); });
  Scene scene;
  scene.objects.push_back({"a", {0.1, 0.1, 0.05}, {{0, 0.2, 0.025}, {}}});
  scene.objects.push_back({"b", {0.1, 0.1, 0.05}, {{0, 0.2, 0.075}, {}}});
  fuzz_json("scene", to_json(scene), [](const Json& j) { scene_from_json(j, "scene"); });
}

TEST(Fuzz, DepthImagesAndClouds) {
  const auto dir = test::work_dir("fuzz_images");
  const CameraConfig cam;
  cv::Mat depth(cam.intrinsics.height, cam.intrinsics.width, CV_16UC1, cv::Scalar(600));
  depth(cv::Rect(40, 40, 60, 50)).setTo(450);
  cv::Mat d8 = perception::depth_to_8bit(depth, {400, 900});
  std::vector<uchar> png16, png8, jpg, tiff;
  cv::imencode(".png", depth, png16);
  cv::imencode(".png", d8, png8);
  cv::imencode(".jpg", d8, jpg);
  cv::Mat metres;
  depth.convertTo(metres, CV_32FC1, 1e-3);
  cv::imencode(".tiff", metres, tiff);
  const cv::Mat pts = perception::depth_to_points(depth, cam.intrinsics);
  std::string pcd =
      "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 200\n"
      "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 200\nDATA ascii\n";
  std::string ply_body;
  for (int i = 0; i < 200; ++i) {
    const cv::Vec3f p = pts.at<cv::Vec3f>(50 + i % 40, 50 + i / 40);
    const std::string line =
        std::to_string(p[0]) + " " + std::to_string(p[1]) + " " + std::to_string(p[2]) + "\n";
    pcd += line, ply_body += line;
  }
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 200\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n" +
      ply_body;
  struct Kind {
    std::string ext;
    std::string valid;
    std::optional<perception::DepthRange> range;
  };
  const Kind kinds[] = {
      {".png", std::string(png16.begin(), png16.end()), std::nullopt},
      {".png", std::string(png8.begin(), png8.end()), perception::DepthRange{400, 900}},
      {".jpg", std::string(jpg.begin(), jpg.end()), perception::DepthRange{400, 900}},
      {".tiff", std::string(tiff.begin(), tiff.end()), std::nullopt},
      {".pcd", pcd, std::nullopt},
      {".ply", ply, std::nullopt},
  };
  std::mt19937 rng(fuzz_seed());
  int n = 0;
  for (const Kind& k : kinds) {
    const fs::path f = dir / ("input" + std::to_string(n++) + k.ext);
    write_file_atomic(f, k.valid);
    EXPECT_NO_THROW(perception::load_depth(f, k.range, cam.intrinsics)) << k.ext;  // the seed
    fuzz(
        "depth " + k.ext + (k.range ? " (8-bit)" : ""), inputs_per_reader(100),
        [&](int) { return mutate_bytes(k.valid, rng); },
        [&](const std::string& data) {
          write_file_atomic(f, data);
          perception::load_depth(f, k.range, cam.intrinsics);
        });
  }
}

TEST(Fuzz, ManifestsAndSceneLists) {
  const std::string pid = std::to_string(::getpid());
  const auto src = test::fresh_dir("fuzz_ds_" + pid);
  const auto r = test::generate_small_dataset(src, test::work_dir("fuzz_cfg"));
  ASSERT_EQ(r.code, 0) << r.out;
  std::mt19937 rng(fuzz_seed());
  for (const char* file : {"manifest.jsonl", "scenes.jsonl", "dataset.json"}) {
    const std::string valid = read_file(src / file);
    const auto d = test::fresh_dir("fuzz_ds_copy_" + pid);
    fs::copy(src, d, fs::copy_options::recursive);
    fuzz(
        std::string("dataset ") + file, inputs_per_reader(150),
        [&](int i) {
          if (i % 2 == 0 || std::string(file) == "dataset.json") return mutate_bytes(valid, rng);
          // Structure-aware: mutate one line's JSON.
          std::istringstream in(valid);
          std::vector<std::string> lines;
          for (std::string l; std::getline(in, l);) lines.push_back(l);
          std::string& l = lines[rng() % lines.size()];
          Json j = Json::parse(l);
          mutate_json(j, rng);
          l = j.dump();
          std::string out;
          for (const auto& x : lines) out += x + "\n";
          return out;
        },
        [&](const std::string& data) {
          write_file_atomic(d / file, data);
          const Dataset ds(d, true);
          for (std::size_t i = 0; i < ds.size(); ++i) ds.sample(i);
          for (std::size_t i = 0; i < ds.scenes().size(); ++i) ds.scene(i);
        });
  }
}

// A packed dataset (one tar file): headers, sizes, names and member bytes mutated.
TEST(Fuzz, PackedDatasets) {
  const std::string pid = std::to_string(::getpid());
  const auto src = test::fresh_dir("fuzz_pack_" + pid);
  const auto r = test::generate_small_dataset(src, test::work_dir("fuzz_pack_cfg"));
  ASSERT_EQ(r.code, 0) << r.out;
  const auto dir = test::work_dir("fuzz_pack");
  pack_dataset(src, dir / "valid.tar");
  const std::string valid = read_file(dir / "valid.tar");
  std::mt19937 rng(fuzz_seed());
  fuzz(
      "packed dataset", inputs_per_reader(150),
      [&](int i) {
        if (i % 2 == 0) return mutate_bytes(valid, rng);
        // Aim at the headers (the first 512 bytes of a member): a few edits in one header.
        std::string s = valid;
        const std::size_t blocks = s.size() / 512;
        const std::size_t at = (rng() % blocks) * 512 + rng() % 512;
        for (int e = 0; e < 1 + static_cast<int>(rng() % 3); ++e)
          s[std::min(s.size() - 1, at + rng() % 16)] = static_cast<char>(rng());
        return s;
      },
      [&](const std::string& data) {
        write_file_atomic(dir / "m.tar", data);
        const Dataset ds(dir / "m.tar", true);
        for (std::size_t i = 0; i < ds.size(); ++i) ds.sample(i);
        for (std::size_t i = 0; i < ds.scenes().size(); ++i) ds.scene(i);
      });
}

TEST(Fuzz, ModelFiles) {
  const auto dir = test::work_dir("fuzz_model");
  model::ModelConfig c = model::preset_config("lite");
  c.preset = "custom";
  c.input_height = c.input_width = 32;
  c.width = 0.125;
  model::CollapseNet net(c);
  model::save_model(net, dir / "valid.model");
  const std::string valid = read_file(dir / "valid.model");
  std::mt19937 rng(fuzz_seed());
  fuzz(
      "model file", inputs_per_reader(150), [&](int) { return mutate_bytes(valid, rng); },
      [&](const std::string& data) {
        write_file_atomic(dir / "m.model", data);
        model::load_model(dir / "m.model");
      });
}

}  // namespace
}  // namespace shelfpick
