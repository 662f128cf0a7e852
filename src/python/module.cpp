// `import shelfpick`: the planner, the pile generator, the renderer and the simulator for Python
// (pybind11). Arrays are numpy arrays; every other value is the dict of the JSON the CLI and the
// service read and write (docs/formats.md, docs/plan.schema.json), converted through Python's
// json module so that both always have the same fields. Errors are shelfpick.Error (a
// ValueError) with the CLI's one-line message. docs/python.md has the reference and an example.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <opencv2/imgproc.hpp>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "camera/camera.hpp"
#include "common/error.hpp"
#include "dataset/config.hpp"
#include "model/input.hpp"
#include "model/precision.hpp"
#include "perception/input.hpp"
#include "planner/plan_config.hpp"
#include "planner/planner.hpp"
#include "planner/report.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "sim/world.hpp"

namespace py = pybind11;
using namespace pybind11::literals;

namespace shelfpick::python {

namespace {

/// A dict (or list, number...) as JSON, through json.dumps; `what` names it in errors.
Json to_json_value(const py::handle& value, const std::string& what) {
  std::string text;
  try {
    text = py::module_::import("json").attr("dumps")(value).cast<std::string>();
  } catch (const py::error_already_set& e) {
    throw Error(what + ": not JSON-serialisable (" + std::string(e.what()) + ")");
  }
  return Json::parse(text);
}

/// str(x) of a Python value (a path, a dtype).
std::string text_of(const py::handle& h) { return py::str(h).cast<std::string>(); }

py::object to_python(const Json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

/// A settings argument: None (the defaults), a dict, or the path of a JSON file.
std::optional<Json> settings_value(const py::object& value, const std::string& what) {
  if (value.is_none()) return std::nullopt;
  if (py::isinstance<py::str>(value) || py::hasattr(value, "__fspath__"))
    return read_json_file(text_of(value));
  if (!py::isinstance<py::dict>(value))
    throw Error(what + ": must be a dict, a path to a JSON file, or None");
  return to_json_value(value, what);
}

Scene scene_value(const py::object& value) {
  if (py::isinstance<py::str>(value) || py::hasattr(value, "__fspath__"))
    return load_scene(text_of(value));
  if (!py::isinstance<py::dict>(value))
    throw Error("scene: must be a dict (as make_pile returns) or a path to a scene file");
  return scene_from_json(to_json_value(value, "scene"), "scene");
}

GeneratorConfig generator_settings(const py::object& settings) {
  GeneratorConfig c;
  if (auto j = settings_value(settings, "settings")) apply_settings(c, *j, "settings");
  validate_settings(c);
  return c;
}

/// A 2-D numpy array -> cv::Mat (a copy) of `type`; dtypes other than those listed are refused.
cv::Mat depth_array(const py::array& a, const std::string& what) {
  if (a.ndim() != 2)
    throw Error(what + ": must be a 2-D array (rows x columns), got " + std::to_string(a.ndim()) +
                " dimensions");
  const int rows = static_cast<int>(a.shape(0)), cols = static_cast<int>(a.shape(1));
  const auto copy = [&](auto tag, int type) {
    using T = decltype(tag);
    const auto c = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(a);
    return cv::Mat(rows, cols, type, const_cast<T*>(c.data())).clone();
  };
  const py::dtype dt = a.dtype();
  if (dt.is(py::dtype::of<std::uint16_t>())) return copy(std::uint16_t{}, CV_16UC1);
  if (dt.is(py::dtype::of<std::uint8_t>())) return copy(std::uint8_t{}, CV_8UC1);
  if (dt.is(py::dtype::of<float>()) || dt.is(py::dtype::of<double>()))
    return copy(float{}, CV_32FC1);
  throw Error(what + ": dtype must be uint16 (mm), uint8 (with depth_range) or float (m), got " +
              text_of(dt));
}

/// An integer (or bool) 2-D instance mask -> CV_16UC1, values checked to be 0..65535.
cv::Mat mask_array(const py::array& a, const std::string& what) {
  if (a.ndim() != 2)
    throw Error(what + ": must be a 2-D array (rows x columns), got " + std::to_string(a.ndim()) +
                " dimensions");
  const char kind = a.dtype().kind();
  if (kind != 'u' && kind != 'i' && kind != 'b')
    throw Error(what + ": dtype must be an integer type (0 = none, k = object k), got " +
                text_of(a.dtype()));
  const auto c = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(a);
  cv::Mat out(static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1)), CV_16UC1);
  const std::int64_t* p = c.data();
  for (int v = 0; v < out.rows; ++v)
    for (int u = 0; u < out.cols; ++u, ++p) {
      if (*p < 0 || *p > 65535)
        throw Error(what + ": object values must be 1..254 (found " + std::to_string(*p) + ")");
      out.at<std::uint16_t>(v, u) = static_cast<std::uint16_t>(*p);
    }
  return out;
}

template <typename T>
py::array_t<T> to_array(const cv::Mat& m) {
  cv::Mat c = m.isContinuous() ? m : m.clone();
  if (m.channels() == 1)
    return py::array_t<T>({c.rows, c.cols}, reinterpret_cast<const T*>(c.data));
  return py::array_t<T>({c.rows, c.cols, c.channels()}, reinterpret_cast<const T*>(c.data));
}

/// The planner with its warm network; one plan at a time (calls from other threads wait).
class PyPlanner {
 public:
  PyPlanner(const std::string& model, const py::object& settings, const std::string& device,
            const std::string& precision, int threads) {
    model_ = model.empty() ? std::string(SHELFPICK_DEFAULT_MODEL) : model;
    config_ = planner::front_end_config();
    if (auto j = settings_value(settings, "settings"))
      config_ = planner::planner_config_from_json(*j, "settings", config_);
    if (threads < 0)
      throw Error("threads: must be >= 0 (0 = all cores), got " + std::to_string(threads));
    config_.segmenter.threads = threads;
    config_.validate("settings");
    const model::PrecisionChoice p =
        model::choose_precision(precision, model::parse_device(device), "precision");
    precision_ = p.precision, precision_reason_ = p.reason, device_ = device;
    model::set_threads(threads);
    py::gil_scoped_release release;
    planner_ = planner::warm_planner(model_, device, precision_, config_);
  }

  py::dict plan(const py::array& depth, const py::object& camera, const py::object& mask,
                const std::optional<std::string>& mode, const std::optional<int>& target,
                const std::optional<std::pair<int, int>>& target_pixel,
                const std::optional<std::pair<double, double>>& depth_range, bool pictures,
                const py::object& settings, bool replay) {
    planner::PlannerConfig pc = config_;
    if (auto j = settings_value(settings, "settings")) {
      pc = planner::planner_config_from_json(*j, "settings", config_);
    }
    if (replay) pc.verify.extraction.record_hz = 30;  // as serve's ?replay=1
    if (mode) {
      if (*mode != "safest" && *mode != "target")
        throw Error("mode: must be 'safest' or 'target', got '" + *mode + "'");
      pc.mode = *mode == "target" ? planner::Mode::kTarget : planner::Mode::kSafest;
    }
    if (target) pc.target = *target;
    if (target_pixel) pc.target_pixel = cv::Point(target_pixel->first, target_pixel->second);
    planner::PlanInput in;
    if (!py::isinstance<py::dict>(camera))
      throw Error("camera: must be a dict (width, height, fx, fy, cx, cy, optionally the pose)");
    in.camera = perception::camera_from_json_value(to_json_value(camera, "camera"), "camera",
                                                   &in.pose_known);
    std::optional<perception::DepthRange> range;
    if (depth_range) {
      range = perception::DepthRange{depth_range->first, depth_range->second};
      if (!(range->near_mm > 0 && range->far_mm > range->near_mm))
        throw Error("depth_range: must be (near_mm, far_mm) with 0 < near < far");
      pc.segmenter = perception::settings_for_8bit(pc.segmenter, *range);
    }
    in.depth = perception::depth_from_image(depth_array(depth, "depth"), range,
                                            in.camera.intrinsics, "depth");
    if (!mask.is_none())
      in.instance = perception::instance_from_image(mask_array(py::cast<py::array>(mask), "mask"),
                                                    in.depth.size(), "mask");
    pc.keep_probabilities = pictures;
    pc.validate("plan");
    Json j;
    std::vector<std::pair<std::string, cv::Mat>> images;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      const planner::Plan plan = planner_->plan(in, pc);
      j = planner::plan_to_json(plan, in, pc, {model_, true});
      if (pictures) images = planner::plan_pictures(plan, in, pc.threshold);
    }
    py::dict out = to_python(j);
    if (pictures) {
      py::dict pics;
      for (auto& [name, image] : images) {
        cv::Mat rgb;
        cv::cvtColor(image, rgb, image.channels() == 1 ? cv::COLOR_GRAY2RGB : cv::COLOR_BGR2RGB);
        pics[py::str(name)] = to_array<std::uint8_t>(rgb);
      }
      out["pictures"] = pics;
    }
    // Each replay's frames as one float64 array (frames x objects x 7: x, y, z, qw, qx, qy, qz).
    if (replay && j.contains("candidates")) {
      py::list cands = out["candidates"];
      for (std::size_t i = 0; i < j["candidates"].size(); ++i) {
        const Json& c = j["candidates"][i];
        if (!c.contains("replay")) continue;
        py::list runs = py::cast<py::dict>(cands[i])["replay"];
        for (std::size_t r = 0; r < c["replay"].size(); ++r) {
          const Json& frames = c["replay"][r]["frames"];
          const std::size_t nf = frames.size(), no = nf ? frames[0].size() : 0;
          py::array_t<double> a({nf, no, std::size_t(7)});
          auto v = a.mutable_unchecked<3>();
          for (std::size_t f = 0; f < nf; ++f)
            for (std::size_t o = 0; o < no; ++o)
              for (std::size_t k = 0; k < 7; ++k) v(f, o, k) = frames[f][o][k].get<double>();
          py::cast<py::dict>(runs[r])["frames"] = a;
        }
      }
    }
    return out;
  }

  py::dict info() const {
    return to_python({{"model", model_},
                      {"device", device_},
                      {"precision", model::to_string(precision_)},
                      {"precision_reason", precision_reason_},
                      {"settings", planner::to_json(config_)}});
  }

 private:
  std::string model_, device_, precision_reason_;
  model::Precision precision_ = model::Precision::fp32;
  planner::PlannerConfig config_;
  std::unique_ptr<planner::Planner> planner_;
  std::mutex mutex_;
};

}  // namespace

}  // namespace shelfpick::python

PYBIND11_MODULE(shelfpick, m) {
  using namespace shelfpick;
  using shelfpick::python::PyPlanner;
  m.doc() = "shelfpick: bimanual shelf picking by collapse prediction (docs/python.md)";
  py::register_exception<Error>(m, "Error", PyExc_ValueError);
  m.attr("default_model") = std::string(SHELFPICK_DEFAULT_MODEL);
  m.attr("default_objects") = std::string(SHELFPICK_SOURCE_DIR "/configs/objects/various.json");

  m.def(
      "default_camera", [] { return python::to_python(to_json(CameraConfig{})); },
      "The simulator's camera (the one the shipped networks were trained with), as a dict.");

  m.def(
      "make_pile",
      [](const py::object& objects, std::uint64_t seed, int num_objects,
         const std::optional<std::string>& style, const py::object& settings) {
        GeneratorConfig c = python::generator_settings(settings);
        if (objects.is_none()) {
          c.objects = load_object_set(SHELFPICK_SOURCE_DIR "/configs/objects/various.json");
        } else if (py::isinstance<py::dict>(objects)) {
          c.objects = object_set_from_json(python::to_json_value(objects, "objects"), "objects");
        } else {
          c.objects = load_object_set(python::text_of(objects));
        }
        if (num_objects < 1)
          throw Error("num_objects: must be >= 1, got " + std::to_string(num_objects));
        c.pile.num_objects = num_objects;
        if (style) c.pile.style = *style;
        c.scenes = 1;
        validate(c);
        sim::PileResult pile;
        {
          py::gil_scoped_release release;
          pile = sim::make_pile(c.objects, c.shelf, c.material, c.pile, c.physics, c.settle, seed);
        }
        return python::to_python(to_json(pile.scene));
      },
      "A settled random pile (as `shelfpick scene`): the scene dict.", "objects"_a = py::none(),
      "seed"_a = 1, "num_objects"_a = 6, "style"_a = py::none(), "settings"_a = py::none());

  m.def(
      "render",
      [](const py::object& scene, const py::object& camera) {
        const Scene s = python::scene_value(scene);
        CameraConfig cam;
        if (!camera.is_none()) {
          if (!py::isinstance<py::dict>(camera)) throw Error("camera: must be a dict or None");
          cam = camera_from_json(python::to_json_value(camera, "camera"), "camera");
        }
        validate(cam, "camera");
        const Observation o = render(s, cam);
        cv::Mat mask = o.instance.clone();
        mask.setTo(0, o.instance == kInstanceShelf);
        py::dict out;
        out["depth"] = python::to_array<std::uint16_t>(o.depth);
        out["mask"] = python::to_array<std::uint8_t>(mask);
        out["camera"] = python::to_python(to_json(cam));
        return out;
      },
      "The camera's exact view of a scene: depth (uint16 mm), mask (uint8: 0 none, id+1 object "
      "id) and the camera dict.",
      "scene"_a, "camera"_a = py::none());

  m.def(
      "simulate",
      [](const py::object& scene, int extract, const std::optional<int>& support,
         const py::object& settings) {
        const GeneratorConfig c = python::generator_settings(settings);
        Scene s = python::scene_value(scene);
        check_object_id(s, extract, "extract");
        if (support) {
          check_object_id(s, *support, "support");
          if (*support == extract)
            throw Error("support: must differ from extract (" + std::to_string(extract) + ")");
        }
        Json j;
        {
          py::gil_scoped_release release;
          sim::World world(s, c.physics);
          sim::check_overlap(world, "scene");
          j = sim::to_json(world.extract(extract, support, c.extraction));
        }
        return python::to_python(j);
      },
      "Pull object `extract` out (holding `support` still) in MuJoCo: the result dict of "
      "`shelfpick simulate --json`.",
      "scene"_a, "extract"_a, "support"_a = py::none(), "settings"_a = py::none());

  py::class_<PyPlanner>(m, "Planner")
      .def(py::init<const std::string&, const py::object&, const std::string&, const std::string&,
                    int>(),
           "Loads the model (file or folder) and warms it.", "model"_a = "",
           "settings"_a = py::none(), "device"_a = "cpu", "precision"_a = "auto", "threads"_a = 0)
      .def("plan", &PyPlanner::plan,
           "Plan on a depth image: the dict of docs/plan.schema.json (pictures: RGB arrays).",
           "depth"_a, "camera"_a, "mask"_a = py::none(), "mode"_a = py::none(),
           "target"_a = py::none(), "target_pixel"_a = py::none(), "depth_range"_a = py::none(),
           "pictures"_a = false, "settings"_a = py::none(), "replay"_a = false)
      .def_property_readonly("info", &PyPlanner::info);
}
