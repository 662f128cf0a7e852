#include <unistd.h>

#include <cstdio>
#include <memory>
#include <optional>

#include "cli/commands.hpp"
#include "common/error.hpp"
#include "train/segtrain.hpp"
#include "train/trainer.hpp"

namespace shelfpick::cli {

Command add_train(CLI::App& root) {
  struct Args {
    train::TrainConfig c;
    std::vector<std::string> data;
    std::string run, preset = "lite", noise = "none";
    std::optional<double> width;  // given: overrides the preset (and is validated)
    std::optional<int> input;
    int outcomes = 3;
    bool resume = false, no_flip = false, quiet = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand("train", "train the collapse-prediction network");
  app->add_option("--data", a->data,
                  "generated dataset folder, DIR or DIR:WEIGHT; repeat to train on several "
                  "(a weight-W dataset's samples are drawn W times as often)")
      ->required();
  app->add_option("--precision", a->c.precision,
                  "auto (bf16 where the CPU has native bf16, or CUDA), fp32 or bf16");
  app->add_option("--cache-mb", a->c.cache_mb, "scene images held in memory at most (256 MiB)");
  app->add_option("--max-minutes", a->c.max_minutes,
                  "wall-clock budget: no epoch starts after this many minutes of training (0: "
                  "none; counts resumed runs' epochs too)");
  app->add_option("--blocked", a->c.blocked,
                  "blocked pulls: failure (train on them, C on E and S) or skip (failure)");
  app->add_option("--lr-drop-fraction", a->c.lr_drop_fraction,
                  "with --max-minutes: --lr-late also from the first epoch after this fraction "
                  "of the budget");
  app->add_option("--run", a->run, "run folder (checkpoint, best.model, metrics.csv, curves.png)")
      ->required();
  app->add_option("--preset", a->preset, "architecture: lite (128 x 128, width 1/4) or paper");
  app->add_option("--width", a->width, "channel width multiplier (overrides the preset)");
  app->add_option("--input-size", a->input,
                  "square input size, a multiple of 32 (overrides the preset)");
  app->add_option("--epochs", a->c.epochs, "epochs (paper: 50)");
  app->add_option("--lr", a->c.lr, "learning rate (paper: 1e-4)");
  app->add_option("--lr-late", a->c.lr_late, "learning rate from --lr-drop-epoch on (paper: 1e-5)");
  app->add_option("--lr-drop-epoch", a->c.lr_drop_epoch,
                  "epoch (0-based) where --lr-late starts (paper: 30)");
  app->add_option("--batch", a->c.batch, "batch size (paper: 1)");
  app->add_flag("--no-flip", a->no_flip, "no random left-right flips");
  app->add_option("--val-fraction", a->c.val_fraction, "fraction of scenes for validation (0.1)");
  app->add_option("--seed", a->c.seed, "random seed (weights, order, augmentation)");
  app->add_option("--threads", a->c.threads, "CPU threads (0 = all)");
  app->add_option("--device", a->c.device, "cpu, cuda or cuda:N");
  app->add_option("--noise", a->noise,
                  "depth augmentation: none, default or dropout=P,gaussian=MM,scale=S,edge=PX");
  app->add_flag("--noise-from-zero", a->c.noise_from_zero,
                "each image (each pile with --pile-batch) draws every --noise term from zero up "
                "to the value given, so exact and rough depth are both trained on");
  app->add_option("--outcomes", a->outcomes,
                  "outcome heads: 3 (collapse, blocked, unreachable), 2, 1 or 0 (C alone, the "
                  "models before issue 38)")
      ->check(CLI::Range(0, 3));
  app->add_option("--outcome-weight", a->c.outcome_weight,
                  "weight of the outcome heads' cross-entropy beside the pixels' (1)");
  app->add_flag("--pile-batch", a->c.pile_batch,
                "pile-batched steps: up to --batch candidates of whole piles, each pile's depth "
                "and each object's mask encoded once");
  app->add_option("--collapse-weight", a->c.collapse_weight, "cross-entropy weight of class C (1)");
  app->add_option("--threshold", a->c.threshold, "p_C threshold for validation metrics (0.4)");
  app->add_option("--samples-per-epoch", a->c.samples_per_epoch,
                  "train on a random subset of this size each epoch (0 = all)");
  app->add_option(
      "--vgg-weights", a->c.vgg_weights,
      "TorchScript file of torchvision vgg16().features (docs/network.md), width 1 only");
  app->add_option("--init", a->c.init,
                  "start from this model's weights (a .model file or a model folder; same "
                  "architecture): continue training a trained model");
  app->add_option("--freeze-vgg", a->c.freeze_vgg, "freeze the first N VGG layers (authors: 15)");
  app->add_flag("--resume", a->resume, "continue the run in --run from its checkpoint");
  app->add_flag("--quiet", a->quiet, "no progress line");
  return {app, [a] {
            train::TrainConfig c = a->c;
            for (const auto& d : a->data) c.data.push_back(train::parse_data_source(d, "--data"));
            c.run = a->run;
            c.model = model::preset_config(a->preset);
            if (a->width) c.model.width = *a->width, c.model.preset = "custom";
            if (a->input)
              c.model.input_height = c.model.input_width = *a->input, c.model.preset = "custom";
            c.model.outcomes = a->outcomes;
            c.model.validate("--preset/--width/--input-size");
            c.flip = !a->no_flip;
            c.noise = parse_noise(a->noise, "--noise");
            const bool tty = !a->quiet && isatty(fileno(stderr));
            auto progress = [tty](const train::TrainProgress& p) {
              if (!tty || (p.step % 10 != 0 && p.step != p.steps)) return;
              std::fprintf(
                  stderr, "\repoch %d/%d  step %zu/%zu  loss %.4f  %.1f it/s  ETA %.0f min   ",
                  p.epoch, p.epochs, p.step, p.steps, p.loss, p.iterations_per_s, p.eta_s / 60);
            };
            const train::TrainResult r = train::train(c, a->resume, progress);
            if (tty) std::fprintf(stderr, "\n");
            std::printf("precision %s\n", r.precision.c_str());
            std::printf("samples   %zu training, %zu validation (%zu piles held out)\n",
                        r.train_samples, r.val_samples, r.val_piles);
            for (const auto& e : r.history)
              std::printf(
                  "epoch %3d  lr %.0e  train loss %.4f  val loss %.4f  C precision %.3f  "
                  "recall %.3f  IoU %.3f  %.0f s\n",
                  e.epoch, e.lr, e.train_loss, e.val_loss, e.precision, e.recall, e.iou, e.seconds);
            std::printf("best epoch %d -> %s/best.model\n", r.best_epoch, c.run.string().c_str());
            return 0;
          }};
}

Command add_train_segmenter(CLI::App& root) {
  struct Args {
    train::SegTrainConfig c;
    std::vector<std::string> data;
    std::string run;
    bool quiet = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* app = root.add_subcommand(
      "train-segmenter", "train the learned depth-only segmenter on segdata folders (resumable)");
  app->add_option("--data", a->data, "segdata folder; repeat for several")->required();
  app->add_option("--run", a->run, "run folder (created; an existing one is resumed)")->required();
  app->add_option("--max-piles", a->c.max_piles,
                  "use only the piles with an index below this (0: every pile in the manifests)")
      ->check(at_least(0));
  app->add_option("--steps", a->c.steps, "training steps (batches)")->check(at_least(1));
  app->add_option("--batch", a->c.batch, "images per step")->check(at_least(1));
  app->add_option("--lr", a->c.lr, "first learning rate (cosine decay to --lr-final)");
  app->add_option("--lr-final", a->c.lr_final, "last learning rate");
  app->add_option("--channels", a->c.model.channels, "first level's channels (16)");
  app->add_option("--focal-px", a->c.model.focal_px, "working focal length, px (250)");
  app->add_option("--init", a->c.init,
                  "start from this .segmenter model's weights (same --channels; any --focal-px)");
  app->add_option("--eval-every", a->c.eval_every, "steps between validation and checkpoints")
      ->check(at_least(1));
  app->add_option("--val-images", a->c.val_images, "validation images")->check(at_least(1));
  app->add_option("--seed", a->c.seed, "random seed");
  app->add_option("--device", a->c.device, "cpu, cuda or cuda:N");
  app->add_option("--precision", a->c.precision, "auto, fp32 or bf16");
  app->add_option("--threads", a->c.threads, "LibTorch threads (0: all cores)")->check(at_least(0));
  app->add_option("--minutes", a->c.max_minutes,
                  "stop (checkpointed) after this many minutes; run again to continue");
  app->add_flag("--quiet", a->quiet, "no line per validation");
  return {app, [a] {
            for (const auto& d : a->data) a->c.data.emplace_back(d);
            a->c.run = a->run;
            const bool quiet = a->quiet;
            const train::SegTrainResult r =
                train::train_segmenter(a->c, [quiet](const train::SegEval& e) {
                  if (quiet) return;
                  std::printf(
                      "step %6d  train %.4f  val %.4f  fg IoU %.3f  offset %.2f cm  boundary F1 "
                      "%.3f  %.0f s\n",
                      e.step, e.train_loss, e.val_loss, e.fg_iou, e.offset_cm, e.boundary_f1,
                      e.seconds);
                  std::fflush(stdout);
                });
            std::printf("precision    %s\n", r.precision.c_str());
            std::printf("images       %zu training, %zu validation\n", r.train_images,
                        r.val_images);
            std::printf("steps        %d of %d\n", r.steps_done, a->c.steps);
            std::printf("model        %s/best.segmenter\n", a->run.c_str());
            if (!r.complete) {
              std::printf("stopped before the end: run the same command again to continue\n");
              return 3;
            }
            return 0;
          }};
}

}  // namespace shelfpick::cli
