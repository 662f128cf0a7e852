#include "train/trainer.hpp"

#include <chrono>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"
#include "dataset/reader.hpp"
#include "model/input.hpp"
#include "model/model_file.hpp"
#include "model/precision.hpp"
#include "train/data.hpp"
#include "train/plot.hpp"

namespace shelfpick::train {

namespace fs = std::filesystem;

namespace {

constexpr const char* kCheckpointFormat = "shelfpick-checkpoint";
constexpr std::size_t kEvalBatch = 8;

Json history_json(const std::vector<EpochResult>& h) {
  Json a = Json::array();
  for (const auto& e : h)
    a.push_back({{"epoch", e.epoch},
                 {"lr", e.lr},
                 {"train_loss", e.train_loss},
                 {"val_loss", e.val_loss},
                 {"precision", e.precision},
                 {"recall", e.recall},
                 {"iou", e.iou},
                 {"seconds", e.seconds}});
  return a;
}

double num(const Json& j, const char* k) {
  return j.at(k).is_null() ? std::nan("") : j.at(k).get<double>();
}

std::vector<EpochResult> history_from_json(const Json& a) {
  std::vector<EpochResult> h;
  for (const auto& j : a)
    h.push_back({j.at("epoch").get<int>(), num(j, "lr"), num(j, "train_loss"), num(j, "val_loss"),
                 num(j, "precision"), num(j, "recall"), num(j, "iou"), num(j, "seconds")});
  return h;
}

/// The settings that must be equal for `--resume` to continue the same run.
Json resume_key(const TrainConfig& c) {
  Json j = to_json(c);
  j.erase("run");
  j.erase("epochs");  // a finished run may be extended
  j.erase("threads");
  j.erase("cache_mb");
  j.erase("max_minutes");  // a budget may be extended like the epochs
  j.erase("lr_drop_fraction");
  return j;
}

struct Checkpoint {
  int epochs_done = 0;
  int best_epoch = 0;
  double best_score = -1;
  std::vector<EpochResult> history;
  Json config;
};

void save_checkpoint(const fs::path& path, const Checkpoint& c, model::CollapseNet& net,
                     torch::optim::Adam& opt) {
  torch::serialize::OutputArchive archive, model_archive, opt_archive;
  archive.write("format", c10::IValue(std::string(kCheckpointFormat)));
  const Json state = {{"epochs_done", c.epochs_done},
                      {"best_epoch", c.best_epoch},
                      {"best_score", c.best_score},
                      {"history", history_json(c.history)},
                      {"config", c.config}};
  archive.write("state", c10::IValue(state.dump()));
  model::write_model(net, model_archive);
  archive.write("model", model_archive);
  opt.save(opt_archive);
  archive.write("optimizer", opt_archive);
  std::ostringstream bytes;
  archive.save_to(bytes);
  write_file_atomic(path, bytes.str());
}

}  // namespace

void TrainConfig::validate() const {
  model.validate("model");
  if (epochs < 1) throw Error("--epochs: must be >= 1, got " + std::to_string(epochs));
  if (!(lr > 0) || !(lr_late > 0)) throw Error("--lr/--lr-late: learning rates must be > 0");
  if (lr_drop_epoch < 0) throw Error("--lr-drop-epoch: must be >= 0");
  if (batch < 1) throw Error("--batch: must be >= 1, got " + std::to_string(batch));
  if (!(val_fraction >= 0 && val_fraction < 1)) throw Error("--val-fraction: must be in [0, 1)");
  if (threads < 0) throw Error("--threads: must be >= 0");
  if (!(collapse_weight > 0)) throw Error("--collapse-weight: must be > 0");
  if (!(threshold > 0 && threshold < 1)) throw Error("--threshold: must be in (0, 1)");
  if (freeze_vgg < 0 || freeze_vgg > 31) throw Error("--freeze-vgg: must be in [0, 31]");
  if (data.empty()) throw Error("--data: at least one dataset folder is needed");
  for (const auto& d : data)
    if (!(d.weight > 0)) throw Error("--data " + d.folder.string() + ": weight must be > 0");
  if (cache_mb < 1) throw Error("--cache-mb: must be >= 1");
  if (!(max_minutes >= 0)) throw Error("--max-minutes: must be >= 0");
  if (!(lr_drop_fraction >= 0 && lr_drop_fraction < 1))
    throw Error("--lr-drop-fraction: must be in [0, 1)");
  if (blocked != "failure" && blocked != "skip")
    throw Error("--blocked: must be failure or skip, got '" + blocked + "'");
  if (lr_drop_fraction > 0 && max_minutes == 0)
    throw Error("--lr-drop-fraction: needs --max-minutes (a fraction of the budget)");
  if (!(outcome_weight >= 0 && std::isfinite(outcome_weight)))
    throw Error("--outcome-weight: must be >= 0");
  if (noise_from_zero && !noise.enabled())
    throw Error("--noise-from-zero: needs --noise (the largest noise to draw up to)");
  if (precision != "auto" && precision != "fp32" && precision != "bf16")
    throw Error("--precision: must be auto, fp32 or bf16, got '" + precision + "'");
  if (!init.empty() && !vgg_weights.empty())
    throw Error("--init: give either --init or --vgg-weights (both set the weights)");
  if (freeze_vgg > 0 && vgg_weights.empty())
    throw Error("--freeze-vgg: needs --vgg-weights (frozen random layers would not learn)");
}

Json to_json(const TrainConfig& c) {
  Json data = Json::array();
  for (const auto& d : c.data)
    data.push_back({{"folder", d.folder.string()}, {"weight", d.weight}});
  return {{"data", data},
          {"precision", c.precision},
          {"cache_mb", c.cache_mb},
          {"run", c.run.string()},
          {"model", model::to_json(c.model)},
          {"epochs", c.epochs},
          {"lr", c.lr},
          {"lr_late", c.lr_late},
          {"lr_drop_epoch", c.lr_drop_epoch},
          {"batch", c.batch},
          {"flip", c.flip},
          {"val_fraction", c.val_fraction},
          {"seed", c.seed},
          {"threads", c.threads},
          {"device", c.device},
          {"noise", to_string(c.noise)},
          {"collapse_weight", c.collapse_weight},
          {"threshold", c.threshold},
          {"samples_per_epoch", c.samples_per_epoch},
          {"vgg_weights", c.vgg_weights},
          {"freeze_vgg", c.freeze_vgg},
          {"init", c.init},
          {"max_minutes", c.max_minutes},
          {"lr_drop_fraction", c.lr_drop_fraction},
          {"blocked", c.blocked},
          {"pile_batch", c.pile_batch},
          {"outcome_weight", c.outcome_weight},
          {"noise_from_zero", c.noise_from_zero}};
}

torch::Tensor predict_classes(const torch::Tensor& logits, double threshold) {
  const torch::Tensor p = torch::softmax(logits.detach().to(torch::kFloat32), 1);
  const torch::Tensor rest = p.narrow(1, 0, 3).argmax(1);
  const torch::Tensor is_c = p.select(1, 3) > threshold;
  return torch::where(is_c, torch::full_like(rest, 3), rest).to(torch::kCPU, torch::kUInt8);
}

void write_history(const std::vector<EpochResult>& history, const fs::path& run) {
  std::ostringstream csv;
  csv << "epoch,lr,train_loss,val_loss,c_precision,c_recall,c_iou,seconds\n";
  for (const auto& e : history)
    csv << e.epoch << ',' << e.lr << ',' << e.train_loss << ',' << e.val_loss << ',' << e.precision
        << ',' << e.recall << ',' << e.iou << ',' << e.seconds << '\n';
  write_file_atomic(run / "metrics.csv", csv.str());
  Series train_loss{"train loss", {}, {200, 120, 0}}, val_loss{"val loss", {}, {0, 120, 230}};
  Series p{"C precision", {}, {200, 120, 0}}, r{"C recall", {}, {0, 160, 0}},
      iou{"C IoU", {}, {0, 0, 220}};
  for (const auto& e : history) {
    train_loss.values.push_back(e.train_loss), val_loss.values.push_back(e.val_loss);
    p.values.push_back(e.precision), r.values.push_back(e.recall), iou.values.push_back(e.iou);
  }
  cv::Mat top = line_plot("loss (cross-entropy)", {train_loss, val_loss}, "epoch");
  cv::Mat bottom = line_plot("validation, class C (p_C > threshold)", {p, r, iou}, "epoch");
  cv::Mat both;
  cv::vconcat(top, bottom, both);
  write_png_atomic(run / "curves.png", both);
}

TrainResult train(const TrainConfig& config, bool resume,
                  const std::function<void(const TrainProgress&)>& progress,
                  int stop_after_epochs) {
  config.validate();
  const fs::path ckpt_path = config.run / "checkpoint.pt";
  if (!resume && fs::exists(ckpt_path))
    throw Error(config.run.string() +
                ": already holds a training run (checkpoint.pt); pass --resume or use another "
                "folder");
  if (resume && !fs::exists(ckpt_path))
    throw Error(config.run.string() + ": --resume, but there is no checkpoint.pt to resume");
  std::error_code ec;
  fs::create_directories(config.run, ec);
  if (ec || !fs::is_directory(config.run))
    throw Error(config.run.string() + ": cannot create the run folder (" + ec.message() + ")");
  {  // fail early on an unwritable folder, before the long data loading
    const fs::path probe = config.run / ".write-test";
    std::ofstream f(probe);
    if (!f) throw Error(config.run.string() + ": run folder is not writable");
    f.close();
    fs::remove(probe, ec);
  }

  const torch::Device device = model::parse_device(config.device);
  model::set_threads(config.threads);
  torch::manual_seed(config.seed);

  const model::PrecisionChoice precision = model::choose_precision(config.precision, device);
  const SampleCache cache(config.data, config.model, config.cache_mb << 20,
                          config.blocked == "failure");
  const Split split = split_by_scene(cache, config.val_fraction, config.seed);
  if (split.train.empty())
    throw Error(config.data.front().folder.string() + ": no training samples after the split");
  std::set<std::pair<std::size_t, int>> val_piles;
  for (std::size_t i : split.val) val_piles.insert({cache.source_of(i), cache.record(i).scene});

  model::CollapseNet net(config.model);
  if (!config.vgg_weights.empty()) model::load_vgg_weights(net, config.vgg_weights);
  if (!config.init.empty()) {
    model::CollapseNet from = model::load_model(config.init);
    model::copy_weights(from, net, "--init " + config.init);
  }
  model::freeze_vgg_layers(net, config.freeze_vgg);
  net->to(device);
  std::vector<torch::Tensor> trainable;
  for (auto& p : net->parameters())
    if (p.requires_grad()) trainable.push_back(p);
  torch::optim::Adam opt(trainable, torch::optim::AdamOptions(config.lr));

  Checkpoint ck;
  ck.config = resume_key(config);
  if (resume) {
    const std::string where = "checkpoint " + ckpt_path.string();
    torch::serialize::InputArchive archive, model_archive, opt_archive;
    c10::IValue format, state_text;
    try {
      std::istringstream in(read_file(ckpt_path));
      archive.load_from(in);
    } catch (const c10::Error&) {
      throw Error(where + ": corrupt (not a LibTorch archive)");
    }
    if (!archive.try_read("format", format) || !format.isString() ||
        format.toStringRef() != kCheckpointFormat || !archive.try_read("state", state_text) ||
        !state_text.isString() || !archive.try_read("model", model_archive) ||
        !archive.try_read("optimizer", opt_archive))
      throw Error(where + ": not a shelfpick training checkpoint");
    const Json state = parse_json(state_text.toStringRef(), where);
    if (state.at("config") != ck.config)
      throw Error(where + ": was made with different settings; resume with the same flags (" +
                  state.at("config").dump() + ")");
    model::CollapseNet stored = model::read_model(model_archive, where);
    model::copy_weights(stored, net, where);
    try {
      opt.load(opt_archive);
    } catch (const c10::Error&) {
      throw Error(where + ": optimizer state does not match the model");
    }
    ck.epochs_done = state.at("epochs_done").get<int>();
    ck.best_epoch = state.at("best_epoch").get<int>();
    ck.best_score = state.at("best_score").get<double>();
    ck.history = history_from_json(state.at("history"));
  }
  write_file_atomic(config.run / "train.json", to_json(config).dump(2) + "\n");

  std::vector<double> class_weights = {1, 1, 1, config.collapse_weight};
  const torch::Tensor weight = torch::tensor(class_weights, torch::kFloat32).to(device);
  const Augmentation aug{config.flip, config.noise, config.noise_from_zero};
  const Augmentation none{};
  const bool heads = config.model.outcomes > 0;
  // The network's outputs for a batch, in the run's precision (the loss is taken in fp32).
  auto fp32 = [](model::NetOutput o) {
    o.logits = o.logits.to(torch::kFloat32);
    if (o.outcome.defined()) o.outcome = o.outcome.to(torch::kFloat32);
    return o;
  };
  auto forward = [&](const Batch& b) {
    const model::PrecisionGuard autocast(precision.precision, device);
    return fp32(net->forward_all(b.depth.to(device), b.extract.to(device), b.support.to(device)));
  };
  auto forward_piles = [&](const PileBatch& b) {
    const model::PrecisionGuard autocast(precision.precision, device);
    model::PairBatch p = b.pairs;
    p.depth3 = p.depth3.to(device), p.masks = p.masks.to(device);
    return fp32(net->forward_pairs(p));
  };
  // The training loss: the pixels' weighted cross-entropy (mean), plus the outcome heads'
  // binary cross-entropy (mean over candidates and heads) times outcome_weight.
  auto loss_of = [&](const model::NetOutput& o, const torch::Tensor& label,
                     const torch::Tensor& outcome) {
    torch::Tensor loss = torch::nn::functional::cross_entropy(
        o.logits, label.to(device),
        torch::nn::functional::CrossEntropyFuncOptions().weight(weight));
    if (heads)
      loss = loss + config.outcome_weight *
                        torch::binary_cross_entropy_with_logits(
                            o.outcome, outcome.narrow(1, 0, config.model.outcomes).to(device));
    return loss;
  };
  int epochs_run = 0;
  auto spent_s = [&] {
    double s = 0;
    for (const auto& e : ck.history) s += e.seconds;
    return s;
  };
  for (int epoch = ck.epochs_done; epoch < config.epochs; ++epoch) {
    if (config.max_minutes > 0 && spent_s() >= 60 * config.max_minutes) break;
    const auto t0 = std::chrono::steady_clock::now();
    const bool late_by_time = config.lr_drop_fraction > 0 &&
                              spent_s() >= 60 * config.max_minutes * config.lr_drop_fraction;
    const double lr = epoch < config.lr_drop_epoch && !late_by_time ? config.lr : config.lr_late;
    for (auto& group : opt.param_groups())
      static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);

    // Pile-batched: the epoch's steps come from a whole shuffled pass (so each pile's samples
    // stay together), then stop once samples_per_epoch samples are in them.
    const std::vector<std::size_t> order =
        epoch_order(cache, split.train, config.pile_batch ? 0 : config.samples_per_epoch,
                    derive_seed(config.seed, 0x0ade, static_cast<std::uint64_t>(epoch)));

    net->train();
    std::vector<std::vector<std::size_t>> batches;
    if (config.pile_batch) {
      batches = pile_steps(cache, order, static_cast<std::size_t>(config.batch));
      std::size_t taken = 0, keep = 0;
      while (keep < batches.size() &&
             (config.samples_per_epoch == 0 || taken < config.samples_per_epoch))
        taken += batches[keep++].size();
      batches.resize(keep);
    } else {
      for (std::size_t a = 0; a < order.size(); a += config.batch)
        batches.emplace_back(
            order.begin() + static_cast<long>(a),
            order.begin() + static_cast<long>(std::min(order.size(), a + config.batch)));
    }
    const std::size_t steps = batches.size();
    double loss_sum = 0;
    for (std::size_t step = 0; step < steps; ++step) {
      const std::vector<std::size_t>& idx = batches[step];
      const std::uint64_t step_seed = derive_seed(config.seed, epoch, step);
      torch::Tensor loss;
      if (config.pile_batch) {
        const PileBatch b = cache.pile_batch(idx, aug, step_seed);
        loss = loss_of(forward_piles(b), b.label, b.outcome);
      } else {
        const Batch b = cache.batch(idx, aug, step_seed);
        loss = loss_of(forward(b), b.label, b.outcome);
      }
      opt.zero_grad();
      loss.backward();
      opt.step();
      const double l = loss.item<double>();
      if (!std::isfinite(l))
        throw Error("training diverged (loss " + std::to_string(l) + ") at epoch " +
                    std::to_string(epoch + 1) + "; lower --lr");
      loss_sum += l;
      if (progress) {
        const double secs =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const double ips = (step + 1) / std::max(secs, 1e-9);
        const double remaining = (steps - step - 1) + double(steps) * (config.epochs - epoch - 1);
        progress({epoch + 1, config.epochs, step + 1, steps, ips, remaining / ips,
                  loss_sum / (step + 1)});
      }
    }

    EpochResult r;
    r.epoch = epoch + 1;
    r.lr = lr;
    r.train_loss = loss_sum / static_cast<double>(steps);
    r.val_loss = r.precision = r.recall = r.iou = std::nan("");
    if (!split.val.empty()) {
      net->eval();
      torch::NoGradGuard no_grad;
      CollapseMetrics m;
      double val_sum = 0;
      for (std::size_t s = 0; s < split.val.size(); s += kEvalBatch) {
        const std::vector<std::size_t> idx(
            split.val.begin() + static_cast<long>(s),
            split.val.begin() + static_cast<long>(std::min(split.val.size(), s + kEvalBatch)));
        const Batch b = cache.batch(idx, none, 0);
        const model::NetOutput o = forward(b);
        const torch::Tensor& logits = o.logits;
        const torch::Tensor label = b.label.to(device);
        val_sum += torch::nn::functional::cross_entropy(
                       logits, label,
                       torch::nn::functional::CrossEntropyFuncOptions().weight(weight).reduction(
                           torch::kSum))
                       .item<double>() /
                   double(label[0].numel());
        if (heads)  // the same sum as the training loss's outcome term, per sample
          val_sum += config.outcome_weight *
                     torch::binary_cross_entropy_with_logits(
                         o.outcome, b.outcome.narrow(1, 0, config.model.outcomes).to(device), {},
                         {}, at::Reduction::Sum)
                         .item<double>() /
                     config.model.outcomes;
        const torch::Tensor pred = predict_classes(logits, config.threshold).contiguous();
        const torch::Tensor truth = b.label.to(torch::kUInt8).contiguous();
        const std::int64_t n = truth[0].numel();
        for (std::int64_t k = 0; k < truth.size(0); ++k)
          m.add(truth[k].data_ptr<std::uint8_t>(), pred[k].data_ptr<std::uint8_t>(), n);
      }
      r.val_loss = val_sum / double(split.val.size());
      r.precision = m.mean_precision(), r.recall = m.mean_recall(), r.iou = m.mean_iou();
    }
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ck.history.push_back(r);
    ck.epochs_done = epoch + 1;
    // Best by validation C IoU (the paper's headline metric); without validation, the latest.
    const double score = split.val.empty() ? double(epoch) : r.iou;
    if (ck.best_epoch == 0 || score > ck.best_score) {
      ck.best_epoch = r.epoch, ck.best_score = score;
      model::save_model(net, config.run / "best.model");
    }
    model::save_model(net, config.run / "last.model");
    save_checkpoint(ckpt_path, ck, net, opt);
    write_history(ck.history, config.run);
    ++epochs_run;
    if (stop_after_epochs > 0 && epochs_run >= stop_after_epochs) break;
  }
  TrainResult result{ck.history,         ck.best_epoch,    precision.reason,
                     split.train.size(), split.val.size(), val_piles.size()};
  return result;
}

}  // namespace shelfpick::train
