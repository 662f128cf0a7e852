#include "train/segtrain.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "model/input.hpp"
#include "model/precision.hpp"

namespace shelfpick::train {

namespace fs = std::filesystem;

void SegTrainConfig::validate() const {
  if (data.empty()) throw Error("train-segmenter: --data names no segdata folder");
  if (run.empty()) throw Error("train-segmenter: --run is required");
  model.validate("train-segmenter model");
  if (steps < 1) throw Error("train-segmenter: --steps must be at least 1");
  if (batch < 1 || batch > 256) throw Error("train-segmenter: --batch must be in 1..256");
  if (crop_width < 32 || crop_height < 32 || crop_width % 16 || crop_height % 16)
    throw Error("train-segmenter: crops must be multiples of 16, at least 32");
  if (!(lr > 0) || !(lr_final > 0)) throw Error("train-segmenter: learning rates must be > 0");
  if (eval_every < 1 || val_images < 1)
    throw Error("train-segmenter: eval_every and val_images must be at least 1");
  if (max_minutes < 0) throw Error("train-segmenter: --minutes must be >= 0");
}

namespace {

Json config_json(const SegTrainConfig& c) {
  Json data = Json::array();
  for (const auto& d : c.data) data.push_back(d.string());
  Json j{{"data", data},
         {"max_piles", c.max_piles},
         {"model", model::to_json(c.model)},
         {"steps", c.steps},
         {"batch", c.batch},
         {"crop", {c.crop_width, c.crop_height}},
         {"lr", c.lr},
         {"lr_final", c.lr_final},
         {"offset_weight", c.offset_weight},
         {"boundary_weight", c.boundary_weight},
         {"boundary_pos_weight", c.boundary_pos_weight},
         {"eval_every", c.eval_every},
         {"val_images", c.val_images},
         {"seed", c.seed}};
  if (!c.init.empty()) j["init"] = c.init.string();  // absent in runs from random weights
  return j;
}

bool is_object(int v) { return v > 0 && v < kInstanceHand; }

struct Image {
  fs::path depth, instance;
  Intrinsics k;
};

/// One training example at the working size: input [4,H,W] and targets.
struct Example {
  torch::Tensor x, fg, offset, has_offset, boundary;
};

/// An image without any return at the working size (a camera turned away from the shelf, a
/// range that cut everything) teaches nothing: nullopt, and another image is drawn.
std::optional<Example> load_example(const Image& im, const model::SegNetConfig& mc) {
  const cv::Mat depth = read_png(im.depth), instance = read_png(im.instance);
  if (depth.type() != CV_16UC1 || instance.type() != CV_8UC1 || depth.size() != instance.size())
    throw Error(im.depth.string() + ": not a 16-bit depth with an 8-bit instance map of its size");
  const std::optional<model::SegInput> in =
      model::segnet_input_if_any(depth, im.k, mc, im.depth.string());
  if (!in) return std::nullopt;
  const SegTargets t = seg_targets(*in, instance, mc);
  return Example{in->x[0], t.fg[0], t.offset[0], t.has_offset[0], t.boundary[0]};
}

/// A crop (or zero padding) of `e` to w x h at (x0, y0), mirrored left-right when asked.
Example crop(const Example& e, int x0, int y0, int w, int h, bool mirror) {
  const auto cut = [&](const torch::Tensor& t) {
    torch::Tensor out = torch::zeros({t.size(0), h, w});
    const int H = static_cast<int>(t.size(1)), W = static_cast<int>(t.size(2));
    const int cw = std::min(w, W - x0), ch = std::min(h, H - y0);
    out.narrow(1, 0, ch).narrow(2, 0, cw).copy_(t.narrow(1, y0, ch).narrow(2, x0, cw));
    return mirror ? out.flip({2}) : out;
  };
  Example c{cut(e.x), cut(e.fg), cut(e.offset), cut(e.has_offset), cut(e.boundary)};
  if (mirror) {  // x is negated in a mirror image, in the points and in the offsets
    c.x[0].neg_();
    c.offset[0].neg_();
  }
  return c;
}

struct Batch {
  torch::Tensor x, fg, offset, has_offset, boundary;
};

Batch stack(const std::vector<Example>& ex, const torch::Device& device) {
  std::vector<torch::Tensor> x, fg, off, has, b;
  for (const auto& e : ex) {
    x.push_back(e.x), fg.push_back(e.fg), off.push_back(e.offset);
    has.push_back(e.has_offset), b.push_back(e.boundary);
  }
  return {torch::stack(x).to(device), torch::stack(fg).to(device), torch::stack(off).to(device),
          torch::stack(has).to(device), torch::stack(b).to(device)};
}

struct Losses {
  torch::Tensor total;
  double fg = 0, offset = 0, boundary = 0;
};

Losses losses(const torch::Tensor& out_any, const Batch& b, const SegTrainConfig& c) {
  const torch::Tensor out = out_any.to(torch::kFloat);
  const torch::Tensor fg_logit = out.narrow(1, 0, 1), offset = out.narrow(1, 1, 3),
                      boundary = out.narrow(1, 4, 1);
  const torch::Tensor l_fg = torch::binary_cross_entropy_with_logits(fg_logit, b.fg);
  const torch::Tensor n = b.has_offset.sum().clamp_min(1);
  const torch::Tensor l_off =
      (torch::smooth_l1_loss(offset, b.offset, at::Reduction::None, 0.05) * b.has_offset).sum() /
      (3 * n);
  const torch::Tensor pos = torch::full({1}, c.boundary_pos_weight, out.options());
  // Boundaries are learned on object pixels only (elsewhere the foreground decides).
  const torch::Tensor on = b.fg;
  const torch::Tensor l_b =
      (torch::binary_cross_entropy_with_logits(boundary, b.boundary, {}, pos, at::Reduction::None) *
       on)
          .sum() /
      on.sum().clamp_min(1);
  Losses l;
  l.total = l_fg + c.offset_weight * l_off + c.boundary_weight * l_b;
  l.fg = l_fg.item<double>();
  l.offset = l_off.item<double>();
  l.boundary = l_b.item<double>();
  return l;
}

}  // namespace

SegTargets seg_targets(const model::SegInput& in, const cv::Mat& instance,
                       const model::SegNetConfig& c) {
  cv::Mat inst;
  cv::resize(instance, inst, in.scaled, 0, 0, cv::INTER_NEAREST);
  const int H = static_cast<int>(in.x.size(2)), W = static_cast<int>(in.x.size(3));
  SegTargets t;
  t.fg = torch::zeros({1, 1, H, W});
  t.offset = torch::zeros({1, 3, H, W});
  t.has_offset = torch::zeros({1, 1, H, W});
  t.boundary = torch::zeros({1, 1, H, W});
  // Each object's centre: the mean of its returns at the working size.
  std::map<int, std::pair<Vec3, int>> sums;
  for (int v = 0; v < inst.rows; ++v)
    for (int u = 0; u < inst.cols; ++u) {
      const int id = inst.at<std::uint8_t>(v, u);
      const cv::Vec3f& p = in.points.at<cv::Vec3f>(v, u);
      if (!is_object(id) || !std::isfinite(p[2])) continue;
      auto& [s, n] = sums[id];
      s = s + Vec3{p[0], p[1], p[2]};
      ++n;
    }
  auto fg = t.fg.accessor<float, 4>(), off = t.offset.accessor<float, 4>(),
       has = t.has_offset.accessor<float, 4>(), bd = t.boundary.accessor<float, 4>();
  const double s = 1.0 / c.scale_m;
  for (int v = 0; v < inst.rows; ++v)
    for (int u = 0; u < inst.cols; ++u) {
      const int id = inst.at<std::uint8_t>(v, u);
      if (!is_object(id)) continue;
      fg[0][0][v][u] = 1;
      for (int dv = -1; dv <= 1; ++dv)
        for (int du = -1; du <= 1; ++du) {
          const int vv = v + dv, uu = u + du;
          if (vv < 0 || uu < 0 || vv >= inst.rows || uu >= inst.cols) continue;
          const int other = inst.at<std::uint8_t>(vv, uu);
          if (is_object(other) && other != id) bd[0][0][v][u] = 1;
        }
      const cv::Vec3f& p = in.points.at<cv::Vec3f>(v, u);
      const auto it = sums.find(id);
      if (!std::isfinite(p[2]) || it == sums.end()) continue;
      const Vec3 centre = it->second.first * (1.0 / it->second.second);
      off[0][0][v][u] = static_cast<float>((centre.x - p[0]) * s);
      off[0][1][v][u] = static_cast<float>((centre.y - p[1]) * s);
      off[0][2][v][u] = static_cast<float>((centre.z - p[2]) * s);
      has[0][0][v][u] = 1;
    }
  return t;
}

SegTrainResult train_segmenter(const SegTrainConfig& c,
                               const std::function<void(const SegEval&)>& on_eval) {
  c.validate();
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<Image> train_set, val_set;
  for (const auto& folder : c.data)
    for (const SegImageRecord& r : read_segdata_manifest(folder)) {
      if (c.max_piles > 0 && r.pile >= c.max_piles) continue;
      (r.pile % 20 == 0 ? val_set : train_set)
          .push_back({folder / r.depth, folder / r.instance, r.camera.intrinsics});
    }
  if (train_set.empty()) throw Error(c.data.front().string() + ": no training images");
  if (val_set.empty())
    throw Error(c.data.front().string() + ": no validation images (piles 0, 20, ...)");
  if (static_cast<int>(val_set.size()) > c.val_images) {
    std::vector<Image> every;  // an even spread over the validation piles
    for (int i = 0; i < c.val_images; ++i)
      every.push_back(val_set[static_cast<std::size_t>(i) * val_set.size() / c.val_images]);
    val_set = every;
  }

  std::error_code ec;
  fs::create_directories(c.run, ec);
  if (ec) throw Error(c.run.string() + ": cannot create run folder (" + ec.message() + ")");
  const fs::path ckpt = c.run / "checkpoint.pt", config_path = c.run / "train.json";
  const Json key = config_json(c);
  if (fs::exists(config_path)) {
    if (read_json_file(config_path) != key)
      throw Error(c.run.string() +
                  ": holds a run with other settings; use another --run folder or the same ones");
  } else {
    write_file_atomic(config_path, key.dump(2) + "\n");
  }

  const torch::Device device = model::parse_device(c.device);
  model::set_threads(c.threads);
  torch::manual_seed(c.seed);
  const model::PrecisionChoice precision = model::choose_precision(c.precision, device);
  model::SegNet net(c.model);
  if (!c.init.empty()) {
    // The weights do not depend on the working focal length (the same convolutions on an
    // image scaled otherwise), so a run may start from a model of another --focal-px; the
    // channels and units must be the same.
    model::SegNet start = model::load_segnet(c.init);
    if (start->config().channels != c.model.channels || start->config().scale_m != c.model.scale_m)
      throw Error(c.init.string() + ": --init model has the config " +
                  model::to_json(start->config()).dump() + ", this run " +
                  model::to_json(c.model).dump() + " (channels and scale_m must be the same)");
    torch::NoGradGuard no_grad;
    const auto from = start->named_parameters(), from_buffers = start->named_buffers();
    for (auto& p : net->named_parameters()) p.value().copy_(from[p.key()]);
    for (auto& b : net->named_buffers()) b.value().copy_(from_buffers[b.key()]);
  }
  net->to(device);
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(c.lr));

  SegTrainResult result;
  result.precision = precision.reason;
  result.train_images = train_set.size();
  result.val_images = val_set.size();
  int step = 0;
  double seconds_before = 0, best = 1e300;
  if (fs::exists(ckpt)) {
    torch::serialize::InputArchive a, m, o;
    try {
      a.load_from(ckpt.string());
      a.read("net", m);
      a.read("optimizer", o);
    } catch (const c10::Error&) {
      throw Error(ckpt.string() + ": not a train-segmenter checkpoint");
    }
    net->load(m);
    opt.load(o);
    c10::IValue s, secs, b;
    a.read("step", s);
    a.read("seconds", secs);
    a.read("best", b);
    step = static_cast<int>(s.toInt());
    seconds_before = secs.toDouble();
    best = b.toDouble();
    net->to(device);
  }
  const auto seconds = [&] {
    return seconds_before +
           std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  const auto save_checkpoint = [&] {
    torch::serialize::OutputArchive a, m, o;
    net->save(m);
    opt.save(o);
    a.write("net", m);
    a.write("optimizer", o);
    a.write("step", c10::IValue(static_cast<std::int64_t>(step)));
    a.write("seconds", c10::IValue(seconds()));
    a.write("best", c10::IValue(best));
    std::ostringstream bytes;
    a.save_to(bytes);
    write_file_atomic(ckpt, bytes.str());
  };
  const fs::path log_path = c.run / "log.csv";
  if (!fs::exists(log_path))
    write_file_atomic(log_path, "step,train_loss,val_loss,fg_iou,offset_cm,boundary_f1,seconds\n");

  double train_sum = 0;
  int train_n = 0;
  const auto budget_over = [&] {
    return c.max_minutes > 0 &&
           std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() >
               c.max_minutes * 60;
  };
  while (step < c.steps && !budget_over()) {
    net->train();
    const double progress = double(step) / c.steps;
    const double lr =
        c.lr_final + 0.5 * (c.lr - c.lr_final) * (1 + std::cos(3.14159265358979 * progress));
    for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
    Rng rng(derive_seed(c.seed, static_cast<std::uint64_t>(step), 0x736567ull));
    std::vector<Example> ex;
    while (static_cast<int>(ex.size()) < c.batch) {
      const std::optional<Example> loaded =
          load_example(train_set[rng.below(train_set.size())], c.model);
      if (!loaded) continue;
      const Example& e = *loaded;
      const int H = static_cast<int>(e.x.size(1)), W = static_cast<int>(e.x.size(2));
      const int x0 = W > c.crop_width ? static_cast<int>(rng.below(W - c.crop_width + 1)) : 0;
      const int y0 = H > c.crop_height ? static_cast<int>(rng.below(H - c.crop_height + 1)) : 0;
      ex.push_back(crop(e, x0, y0, c.crop_width, c.crop_height, rng.uniform() < 0.5));
    }
    const Batch b = stack(ex, device);
    torch::Tensor out;
    {
      const model::PrecisionGuard autocast(precision.precision, device);
      out = net->forward(b.x);
    }
    const Losses l = losses(out, b, c);
    opt.zero_grad();
    l.total.backward();
    opt.step();
    train_sum += l.total.item<double>();
    ++train_n;
    ++step;
    if (step % c.eval_every == 0 || step == c.steps || budget_over()) {
      net->eval();
      torch::NoGradGuard no_grad;
      SegEval e;
      e.step = step;
      e.train_loss = train_n ? train_sum / train_n : 0;
      double inter = 0, uni = 0, off_sum = 0, off_n = 0, tp = 0, fp = 0, fn = 0;
      for (const Image& im : val_set) {
        const std::optional<Example> ve = load_example(im, c.model);
        if (!ve) continue;
        const Batch vb = stack({*ve}, device);
        torch::Tensor vo;
        {
          const model::PrecisionGuard autocast(precision.precision, device);
          vo = net->forward(vb.x);
        }
        vo = vo.to(torch::kFloat);
        e.val_loss += losses(vo, vb, c).total.item<double>() / val_set.size();
        const torch::Tensor pf = vo.narrow(1, 0, 1) > 0, tf = vb.fg > 0.5;
        inter += (pf & tf).sum().item<double>();
        uni += (pf | tf).sum().item<double>();
        off_sum += ((vo.narrow(1, 1, 3) - vb.offset).norm(2, 1, true) * vb.has_offset)
                       .sum()
                       .item<double>();
        off_n += vb.has_offset.sum().item<double>();
        const torch::Tensor pb = (vo.narrow(1, 4, 1) > 0) & tf, tb = vb.boundary > 0.5;
        tp += (pb & tb).sum().item<double>();
        fp += (pb & ~tb).sum().item<double>();
        fn += (~pb & tb).sum().item<double>();
      }
      e.fg_iou = uni > 0 ? inter / uni : 0;
      e.offset_cm = off_n > 0 ? off_sum / off_n * c.model.scale_m * 100 : 0;
      e.boundary_f1 = tp > 0 ? 2 * tp / (2 * tp + fp + fn) : 0;
      e.seconds = seconds();
      train_sum = 0, train_n = 0;
      result.history.push_back(e);
      if (e.val_loss < best) {
        best = e.val_loss;
        save_segnet(net, c.run / "best.segmenter");
        net->to(device);
      }
      save_segnet(net, c.run / "last.segmenter");
      net->to(device);
      save_checkpoint();
      char line[200];
      std::snprintf(line, sizeof line, "%d,%.5f,%.5f,%.4f,%.3f,%.4f,%.0f\n", e.step, e.train_loss,
                    e.val_loss, e.fg_iou, e.offset_cm, e.boundary_f1, e.seconds);
      write_file_atomic(log_path, read_file(log_path) + line);
      if (on_eval) on_eval(e);
    }
  }
  result.steps_done = step;
  result.complete = step >= c.steps;
  return result;
}

}  // namespace shelfpick::train
