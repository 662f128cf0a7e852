// The network, its files, scoring, metrics and training.
#include <gtest/gtest.h>
#include <torch/script.h>
#include <torch/torch.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "dataset/generator.hpp"
#include "model/inference.hpp"
#include "model/input.hpp"
#include "model/model_file.hpp"
#include "model/net.hpp"
#include "model/precision.hpp"
#include "test_util.hpp"
#include "train/data.hpp"
#include "train/metrics.hpp"
#include "train/trainer.hpp"

namespace shelfpick {
namespace {
namespace fs = std::filesystem;
using model::CollapseNet;
using model::ModelConfig;

ModelConfig tiny_config(int h = 64, int w = 64) {
  ModelConfig c = model::preset_config("lite");
  c.preset = "custom";
  c.input_height = h, c.input_width = w;
  return c;
}

/// A tiny-config net whose batch-norm statistics moved away from their initial values (one
/// training-mode pass), so that eval-mode decoding tests see non-trivial statistics.
CollapseNet net_with_moved_statistics() {
  CollapseNet net(tiny_config());
  net->train();
  torch::NoGradGuard ng;
  net->forward(torch::randn({2, 3, 64, 64}), torch::rand({2, 1, 64, 64}).round(),
               torch::rand({2, 1, 64, 64}).round());
  return net;
}

// The set-up of the inference-path comparisons: seeded, one thread, batch-norm statistics
// moved away from their initial values (so folding them is tested), in eval mode.
CollapseNet eval_net_for_comparison(std::uint64_t seed) {
  torch::manual_seed(seed);
  torch::set_num_threads(1);
  CollapseNet net = net_with_moved_statistics();
  net->eval();
  return net;
}

std::int64_t vgg_params(CollapseNet& net) {
  std::int64_t n = 0;
  for (const auto& p : net->vgg()->parameters()) n += p.numel();
  return n;
}

TEST(Model, OutputShapeForBothPresetsAndNonSquareInput) {
  torch::manual_seed(0);
  for (const char* preset : {"lite", "paper"}) {
    const ModelConfig c = model::preset_config(preset);
    CollapseNet net(c);
    net->eval();
    torch::NoGradGuard ng;
    const auto out = net->forward(torch::randn({1, 3, c.input_height, c.input_width}),
                                  torch::zeros({1, 1, c.input_height, c.input_width}),
                                  torch::zeros({1, 1, c.input_height, c.input_width}));
    EXPECT_EQ(out.sizes(), (std::vector<std::int64_t>{1, 4, c.input_height, c.input_width}))
        << preset;
  }
  CollapseNet net(tiny_config(96, 160));
  net->eval();
  torch::NoGradGuard ng;
  const auto out = net->forward(torch::randn({2, 3, 96, 160}), torch::zeros({2, 1, 96, 160}),
                                torch::zeros({2, 1, 96, 160}));
  EXPECT_EQ(out.sizes(), (std::vector<std::int64_t>{2, 4, 96, 160}));
}

TEST(Model, ReferenceBlasIsRecognised) {
  // Debian's alternatives: the netlib build lives in .../blas/, OpenBLAS in .../openblas-*/.
  EXPECT_TRUE(model::is_reference_blas("/usr/lib/x86_64-linux-gnu/blas/libblas.so.3.11.0"));
  EXPECT_FALSE(model::is_reference_blas(
      "/usr/lib/x86_64-linux-gnu/openblas-openmp/libopenblasp-r0.3.21.so"));
  EXPECT_FALSE(model::is_reference_blas("/usr/lib/x86_64-linux-gnu/openblas-pthread/libblas.so.3"));
  EXPECT_FALSE(model::is_reference_blas(""));
}

TEST(Model, ParameterCounts) {
  CollapseNet paper(model::preset_config("paper"));
  // torchvision's vgg16().features: 13 convs, 14,714,688 parameters.
  EXPECT_EQ(vgg_params(paper), 14714688);
  const auto total = model::parameter_count(*paper);
  EXPECT_GT(total, 19'000'000);
  EXPECT_LT(total, 23'000'000);
  CollapseNet lite(model::preset_config("lite"));
  EXPECT_GT(model::parameter_count(*lite), 1'000'000);
  EXPECT_LT(model::parameter_count(*lite), 1'600'000);
}

TEST(Model, InvalidConfigIsRejected) {
  ModelConfig c = tiny_config();
  c.input_width = 100;
  EXPECT_THROW(c.validate("x"), Error);
  c = tiny_config();
  c.width = 0;
  EXPECT_THROW(c.validate("x"), Error);
  EXPECT_THROW(model::preset_config("huge"), Error);
}

/// Four fixed synthetic samples: E and S are rectangles, C is a band above E.
struct Toy {
  torch::Tensor depth, e, s, label;
};
Toy toy_samples(int n, int size) {
  Toy t;
  t.depth = torch::zeros({n, 3, size, size});
  t.e = torch::zeros({n, 1, size, size});
  t.s = torch::zeros({n, 1, size, size});
  t.label = torch::zeros({n, size, size}, torch::kLong);
  for (int i = 0; i < n; ++i) {
    const int x0 = 4 + 8 * i, y0 = 30;
    t.depth[i].narrow(1, 10, 40).narrow(2, 2, 60).fill_(1.0 + 0.2 * i);
    t.e[i][0].narrow(0, y0, 12).narrow(1, x0, 20).fill_(1);
    t.label[i].narrow(0, y0, 12).narrow(1, x0, 20).fill_(1);
    t.label[i].narrow(0, y0 - 12, 12).narrow(1, x0, 20).fill_(3);
    if (i % 2 == 0) {
      t.s[i][0].narrow(0, 50, 8).narrow(1, 40, 16).fill_(1);
      t.label[i].narrow(0, 50, 8).narrow(1, 40, 16).fill_(2);
    }
  }
  return t;
}

TEST(Model, LossFallsByNinetyPercentOnFourSamples) {
  torch::manual_seed(3);
  torch::set_num_threads(1);
  CollapseNet net(tiny_config());
  net->train();
  const Toy t = toy_samples(4, 64);
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(3e-3));
  double first = 0, last = 0;
  for (int step = 0; step < 300; ++step) {
    const auto loss =
        torch::nn::functional::cross_entropy(net->forward(t.depth, t.e, t.s), t.label);
    if (step == 0) first = loss.item<double>();
    last = loss.item<double>();
    opt.zero_grad();
    loss.backward();
    opt.step();
    if (last < 0.1 * first) break;
  }
  EXPECT_LT(last, 0.1 * first) << "first " << first << " last " << last;
}

TEST(Model, SaveLoadRoundTripGivesIdenticalOutputs) {
  torch::manual_seed(5);
  CollapseNet net(tiny_config(64, 96));
  {  // move the batch-norm statistics away from their initial values
    net->train();
    torch::NoGradGuard ng;
    net->forward(torch::randn({2, 3, 64, 96}), torch::rand({2, 1, 64, 96}).round(),
                 torch::rand({2, 1, 64, 96}).round());
  }
  const auto dir = test::fresh_dir("model_roundtrip");
  fs::create_directories(dir);
  model::save_model(net, dir / "m.model");
  CollapseNet back = model::load_model(dir / "m.model");
  EXPECT_EQ(back->config().input_width, 96);
  net->eval(), back->eval();
  torch::NoGradGuard ng;
  const auto x = torch::randn({1, 3, 64, 96});
  const auto e = torch::rand({1, 1, 64, 96}).round(), s = torch::zeros({1, 1, 64, 96});
  EXPECT_TRUE(torch::equal(net->forward(x, e, s), back->forward(x, e, s)));
}

TEST(Model, LoadingAMismatchedArchitectureFails) {
  CollapseNet net(tiny_config());
  const auto dir = test::fresh_dir("model_mismatch");
  fs::create_directories(dir);
  // A file whose config says width 0.5 but whose tensors are those of width 0.25.
  torch::serialize::OutputArchive ar;
  ModelConfig other = tiny_config();
  other.width = 0.5;
  ar.write("format", c10::IValue(std::string("shelfpick-model")));
  ar.write("version", c10::IValue(std::int64_t{1}));
  ar.write("config", c10::IValue(model::to_json(other).dump()));
  c10::List<std::string> names;
  std::vector<torch::Tensor> tensors;
  for (const auto& p : net->named_parameters())
    names.push_back(p.key()), tensors.push_back(p.value());
  for (const auto& b : net->named_buffers()) names.push_back(b.key()), tensors.push_back(b.value());
  ar.write("tensor_names", c10::IValue(names));
  for (std::size_t i = 0; i < tensors.size(); ++i)
    ar.write("t" + std::to_string(i), tensors[i].detach(), true);
  ar.save_to((dir / "bad.model").string());
  try {
    model::load_model(dir / "bad.model");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("has shape"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad.model"), std::string::npos) << e.what();
  }
  // Copying between two different architectures fails the same way.
  CollapseNet wide(other);
  EXPECT_THROW(model::copy_weights(net, wide, "copy"), Error);
  // Something that is not a model at all.
  write_file_atomic(dir / "junk.model", "definitely not a model");
  EXPECT_THROW(model::load_model(dir / "junk.model"), Error);
  EXPECT_THROW(model::load_model(dir / "missing.model"), Error);
}

TEST(Model, SharedEncoderScoringEqualsPlainForward) {
  CollapseNet net = eval_net_for_comparison(11);
  const auto depth = torch::randn({1, 3, 64, 64});
  const int n = 7;
  const auto e = (torch::rand({n, 1, 64, 64}) > 0.7).to(torch::kFloat32);
  auto s = (torch::rand({n, 1, 64, 64}) > 0.8).to(torch::kFloat32);
  s[3].zero_();  // "no support"
  const auto shared = model::score_candidates(model::InferenceNet(*net), depth, e, s, 3);
  torch::NoGradGuard ng;
  for (int i = 0; i < n; ++i) {
    const auto plain = torch::softmax(net->forward(depth, e[i].unsqueeze(0), s[i].unsqueeze(0)), 1);
    EXPECT_LE((plain[0] - shared[i]).abs().max().item<double>(), 1e-4) << "candidate " << i;
  }
}

TEST(Model, PredictEqualsSoftmaxOfForward) {
  // The inference form (folded batch norms, channels-last, matrix-product transposed
  // convolutions) on a batch of two different scenes, at a non-square size.
  CollapseNet net = eval_net_for_comparison(13);
  const auto depth = torch::randn({2, 3, 64, 96});
  const auto e = (torch::rand({2, 1, 64, 96}) > 0.7).to(torch::kFloat32);
  const auto s = (torch::rand({2, 1, 64, 96}) > 0.8).to(torch::kFloat32);
  const auto fast = model::InferenceNet(*net).predict(depth, e, s);
  torch::NoGradGuard ng;
  const auto plain = torch::softmax(net->forward(depth, e, s), 1);
  ASSERT_EQ(fast.sizes(), plain.sizes());
  EXPECT_LE((plain - fast).abs().max().item<double>(), 1e-4);
  // Scene 1 is not scene 0's answer: the batch is decoded per scene.
  EXPECT_GT((plain[0] - plain[1]).abs().max().item<double>(), 1e-3);
}

TEST(Model, PairScoringFromSegmentMasksEqualsPlainForward) {
  // Masks given once per segment, candidates index them (repeats, no support = -1).
  CollapseNet net = eval_net_for_comparison(12);
  const auto depth = torch::randn({1, 3, 64, 64});
  const auto masks = (torch::rand({3, 1, 64, 64}) > 0.7).to(torch::kFloat32);
  const std::vector<std::pair<int, int>> pairs = {{0, 1}, {0, 2}, {1, 0}, {2, -1}, {0, -1}};
  const auto p_c = model::score_pairs(model::InferenceNet(*net), depth, masks, pairs, 2, true);
  ASSERT_EQ(p_c.size(0), 5);
  torch::NoGradGuard ng;
  const auto none = torch::zeros({1, 1, 64, 64});
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const auto [e, s] = pairs[i];
    const auto plain = torch::softmax(
        net->forward(depth, masks[e].unsqueeze(0), s < 0 ? none : masks[s].unsqueeze(0)), 1);
    EXPECT_LE((plain[0][3] - p_c[i]).abs().max().item<double>(), 1e-4) << "candidate " << i;
  }
}

TEST(Model, OutcomeHeadsOfTheSharedEncodingEqualThePlainForward) {
  // The heads ride on the decoder's first stage: the inference form (split decoder, folded
  // batch norms) gives the sigmoid of forward_all's outcome logits, candidate by candidate.
  torch::manual_seed(14);
  torch::set_num_threads(1);
  ModelConfig mc = tiny_config();
  mc.outcomes = 3;
  CollapseNet net(mc);
  net->train();
  {
    torch::NoGradGuard ng;  // move the batch-norm statistics
    net->forward(torch::randn({2, 3, 64, 64}), torch::rand({2, 1, 64, 64}).round(),
                 torch::rand({2, 1, 64, 64}).round());
  }
  net->eval();
  const auto depth = torch::randn({1, 3, 64, 64});
  const auto masks = (torch::rand({3, 1, 64, 64}) > 0.7).to(torch::kFloat32);
  const std::vector<std::pair<int, int>> pairs = {{0, 1}, {1, 2}, {2, -1}, {0, -1}};
  torch::Tensor heads;
  model::score_pairs(model::InferenceNet(*net), depth, masks, pairs, 3, true, nullptr, nullptr,
                     &heads);
  ASSERT_TRUE(heads.defined());
  ASSERT_EQ(heads.sizes(), (std::vector<std::int64_t>{4, 3}));
  torch::NoGradGuard ng;
  const auto none = torch::zeros({1, 1, 64, 64});
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const auto [e, s] = pairs[i];
    const auto plain =
        net->forward_all(depth, masks[e].unsqueeze(0), s < 0 ? none : masks[s].unsqueeze(0))
            .outcome.sigmoid();
    EXPECT_LE((plain[0] - heads[i]).abs().max().item<double>(), 1e-4) << "candidate " << i;
  }
  // A model without heads gives none; one with heads starts from it keeping every other weight.
  CollapseNet plain_net(tiny_config());
  torch::Tensor no_heads;
  model::score_pairs(model::InferenceNet(*plain_net), depth, masks, pairs, 3, true, nullptr,
                     nullptr, &no_heads);
  EXPECT_FALSE(no_heads.defined());
  model::copy_weights(plain_net, net, "test");
  const auto a = plain_net->named_parameters(), b = net->named_parameters();
  for (const auto& p : a) EXPECT_TRUE(torch::equal(p.value(), b[p.key()])) << p.key();
  EXPECT_THROW(model::copy_weights(net, plain_net, "test"), Error);  // heads cannot be dropped
}

TEST(Metrics, HandMadeMasks) {
  // 10 x 10 image. Truth C: rows 0-3, cols 0-3 (16 px). Predicted C: rows 2-4, cols 0-3
  // (12 px): 8 true positives, 4 false positives, 8 false negatives.
  std::vector<std::uint8_t> truth(100, 0), pred(100, 0);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) truth[r * 10 + c] = 3;
  for (int r = 2; r < 5; ++r)
    for (int c = 0; c < 4; ++c) pred[r * 10 + c] = 3;
  truth[99] = 1, pred[99] = 1;  // an E pixel, predicted right
  train::CollapseMetrics m;
  m.add(truth.data(), pred.data(), 100);
  EXPECT_NEAR(m.mean_precision(), 8.0 / 12, 1e-12);
  EXPECT_NEAR(m.mean_recall(), 8.0 / 16, 1e-12);
  EXPECT_NEAR(m.mean_iou(), 8.0 / 20, 1e-12);
  EXPECT_EQ(m.confusion()[3][0], 8);  // missed C predicted as B
  EXPECT_EQ(m.confusion()[0][3], 4);
  EXPECT_EQ(m.confusion()[1][1], 1);
  EXPECT_EQ(m.empty_truth(), 0);

  // Empty ground truth, nothing predicted: every metric undefined, not counted in the means.
  std::vector<std::uint8_t> none(100, 0);
  m.add(none.data(), none.data(), 100);
  EXPECT_EQ(m.iou_samples(), 1);
  EXPECT_EQ(m.empty_truth(), 1);
  EXPECT_EQ(m.empty_truth_false_alarms(), 0);
  EXPECT_NEAR(m.mean_iou(), 0.4, 1e-12);

  // Empty ground truth with a false alarm: precision 0 and IoU 0 count, recall undefined.
  m.add(none.data(), pred.data(), 100);
  EXPECT_EQ(m.empty_truth_false_alarms(), 1);
  EXPECT_EQ(m.recall_samples(), 1);
  EXPECT_EQ(m.precision_samples(), 2);
  EXPECT_NEAR(m.mean_precision(), (8.0 / 12 + 0) / 2, 1e-12);
  EXPECT_NEAR(m.mean_iou(), (0.4 + 0) / 2, 1e-12);
  // Pooled: tp 8, fp 4 + 12, fn 8.
  EXPECT_NEAR(*m.pooled().iou(), 8.0 / (8 + 16 + 8), 1e-12);
}

TEST(Metrics, PredictClassesAppliesTheThreshold) {
  // One pixel with p = (0.3, 0.25, 0, 0.45) -> C at threshold 0.4, B at 0.5.
  auto p = torch::tensor({0.3, 0.25, 1e-9, 0.45}, torch::kFloat64).view({1, 4, 1, 1});
  const auto logits = p.log();
  EXPECT_EQ(train::predict_classes(logits, 0.4).item<int>(), 3);
  EXPECT_EQ(train::predict_classes(logits, 0.5).item<int>(), 0);
}

/// A tiny generated dataset (3 scenes of 3 boxes, 64 x 64 images), made once per process;
/// `second` gives another one (other seed, the same set) for multi-dataset training.
fs::path tiny_dataset(bool second = false) {
  auto make = [](std::uint64_t seed, const std::string& name) {
    // Per process: ctest runs tests in parallel, each in its own process.
    const auto d = test::fresh_dir(name + std::to_string(::getpid()));
    GeneratorConfig c;
    c.objects = load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects/various.json");
    c.pile.num_objects = 3;
    c.camera = camera_from_json({{"width", 64}, {"height", 64}}, "camera");
    c.scenes = 3;
    c.seed = seed;
    GenerateOptions o;
    o.workers = 2;
    generate_dataset(c, d, o);
    return d;
  };
  if (second) {
    static const fs::path dir = make(10, "model_tiny_data_b_");
    return dir;
  }
  static const fs::path dir = make(9, "model_tiny_data_");
  return dir;
}

train::TrainConfig tiny_train(const fs::path& run) {
  train::TrainConfig t;
  t.data = {{tiny_dataset(), 1}};
  t.precision = "fp32";
  t.run = run;
  t.model = tiny_config(32, 32);
  t.epochs = 2;
  t.batch = 2;
  t.lr = 1e-3;
  t.val_fraction = 0.34;
  t.threads = 1;
  t.noise.dropout = 0.01;
  return t;
}

TEST(Training, TwoEpochsWriteCheckpointCsvAndPlotAndResumeIsExact) {
  const auto full = test::fresh_dir("train_full"), part = test::fresh_dir("train_part");
  const auto r = train::train(tiny_train(full), false);
  ASSERT_EQ(r.history.size(), 2u);
  for (const char* f : {"checkpoint.pt", "best.model", "last.model", "metrics.csv", "curves.png"})
    EXPECT_TRUE(fs::is_regular_file(full / f)) << f;
  std::istringstream csv(read_file(full / "metrics.csv"));
  std::string line;
  int lines = 0;
  while (std::getline(csv, line)) ++lines;
  EXPECT_EQ(lines, 3);  // header + 2 epochs

  train::train(tiny_train(part), false, {}, 1);  // "killed" after epoch 1
  const auto resumed = train::train(tiny_train(part), true);
  ASSERT_EQ(resumed.history.size(), 2u);
  CollapseNet a = model::load_model(full / "last.model"),
              b = model::load_model(part / "last.model");
  const auto pa = a->named_parameters(), pb = b->named_parameters();
  ASSERT_EQ(pa.size(), pb.size());
  for (std::size_t i = 0; i < pa.size(); ++i)
    EXPECT_TRUE(torch::equal(pa[i].value(), pb[i].value())) << pa[i].key();
  EXPECT_DOUBLE_EQ(r.history[1].train_loss, resumed.history[1].train_loss);
}

TEST(Training, RefusesToOverwriteARunAndChecksResumeSettings) {
  const auto run = test::fresh_dir("train_refuse");
  train::TrainConfig t = tiny_train(run);
  t.epochs = 1;
  train::train(t, false);
  const std::string before = read_file(run / "checkpoint.pt");
  EXPECT_THROW(train::train(t, false), Error);
  train::TrainConfig other = t;
  other.lr = 5e-4;
  EXPECT_THROW(train::train(other, true), Error);
  EXPECT_EQ(read_file(run / "checkpoint.pt"), before);
}

TEST(TrainingData, ABoundedCacheGivesTheSameBatchesAsAnUnboundedOne) {
  const auto m = tiny_config(32, 32);
  const std::vector<train::DataSource> both = {{tiny_dataset(), 1}, {tiny_dataset(true), 1}};
  const train::SampleCache big(both, m), small(both, m, 1);  // 1 byte: one scene at a time
  ASSERT_EQ(big.size(), small.size());
  std::vector<std::size_t> all(big.size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = all.size() - 1 - i;
  for (int pass = 0; pass < 2; ++pass) {
    const train::Batch a = big.batch(all, {}, 5), b = small.batch(all, {}, 5);
    EXPECT_TRUE(torch::equal(a.depth, b.depth));
    EXPECT_TRUE(torch::equal(a.label, b.label));
    EXPECT_TRUE(torch::equal(a.support, b.support));
  }
  EXPECT_EQ(small.peak_scenes(), 1u);
  EXPECT_EQ(big.loads(), 6u);    // 2 datasets x 3 scenes, each read once
  EXPECT_GT(small.loads(), 6u);  // re-read after eviction
  EXPECT_EQ(small.source_of(0), 0u);
  EXPECT_EQ(small.source_of(small.size() - 1), 1u);
}

TEST(TrainingData, SplitByPileKeepsEveryPileOnOneSideInEachDataset) {
  const std::vector<train::DataSource> both = {{tiny_dataset(), 1}, {tiny_dataset(true), 1}};
  const train::SampleCache c(both, tiny_config(32, 32));
  const train::Split s = train::split_by_scene(c, 0.34, 1);
  std::set<std::pair<std::size_t, int>> tr, va;
  for (std::size_t i : s.train) tr.insert({c.source_of(i), c.record(i).scene});
  for (std::size_t i : s.val) va.insert({c.source_of(i), c.record(i).scene});
  for (const auto& p : va) EXPECT_FALSE(tr.count(p));
  EXPECT_EQ(s.train.size() + s.val.size(), c.size());
  std::set<std::size_t> val_sources;
  for (const auto& p : va) val_sources.insert(p.first);
  EXPECT_EQ(val_sources.size(), 2u);  // each dataset gives validation piles (1 of 3 each)
  EXPECT_EQ(va.size(), 2u);
}

TEST(TrainingData, WeightsSetEachDatasetsShareOfAnEpoch) {
  const std::vector<train::DataSource> mix = {{tiny_dataset(), 1}, {tiny_dataset(true), 3}};
  const train::SampleCache c(mix, tiny_config(32, 32));
  std::vector<std::size_t> all(c.size());
  std::size_t n0 = 0;
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = i, n0 += c.source_of(i) == 0;
  const std::size_t n1 = c.size() - n0;
  const auto order = train::epoch_order(c, all, 4000, 7);
  ASSERT_EQ(order.size(), 4000u);
  std::size_t from1 = 0;
  std::map<std::size_t, int> times;
  for (std::size_t i : order) from1 += c.source_of(i) == 1, ++times[i];
  // Expected share of dataset 1: 3 n1 / (n0 + 3 n1).
  EXPECT_NEAR(double(from1) / 4000, 3.0 * n1 / (n0 + 3.0 * n1), 1e-3);
  // Shuffled passes: within a dataset no sample is drawn twice more often than another.
  for (std::size_t i = 0; i < c.size(); ++i) {
    const std::size_t same = c.source_of(i) == 0 ? n0 : n1;
    const double expect = (c.source_of(i) == 0 ? 4000.0 - from1 : double(from1)) / same;
    EXPECT_LE(std::abs(times[i] - expect), 1.0) << i;
  }
  // Equal weights: every training sample once, as with one dataset.
  const std::vector<train::DataSource> even = {{tiny_dataset(), 2}, {tiny_dataset(true), 2}};
  const train::SampleCache e(even, tiny_config(32, 32));
  auto once = train::epoch_order(e, all, 0, 7);
  std::sort(once.begin(), once.end());
  EXPECT_EQ(once, all);
}

TEST(TrainingData, DataFlagTakesAnOptionalWeight) {
  const auto a = train::parse_data_source("data/corpus-flat", "--data");
  EXPECT_EQ(a.folder, "data/corpus-flat");
  EXPECT_EQ(a.weight, 1);
  const auto b = train::parse_data_source("data/books:2.5", "--data");
  EXPECT_EQ(b.folder, "data/books");
  EXPECT_EQ(b.weight, 2.5);
  EXPECT_EQ(train::parse_data_source("c:/x", "--data").folder, "c:/x");  // not a number
  EXPECT_THROW(train::parse_data_source("data/x:0", "--data"), Error);
  EXPECT_THROW(train::parse_data_source("data/x:-1", "--data"), Error);
}

TEST(Precision, AutoPicksBf16ExactlyWhereTheCpuSaysItHasIt) {
  // Independent of the cpuid code: the kernel's flags for this CPU.
  const std::string info = read_file("/proc/cpuinfo");
  const bool listed =
      info.find(" avx512_bf16") != std::string::npos || info.find(" amx_bf16") != std::string::npos;
  EXPECT_EQ(model::cpu_has_bf16(), listed);
  const auto a = model::choose_precision("auto", torch::kCPU);
  EXPECT_EQ(a.precision, listed ? model::Precision::bf16 : model::Precision::fp32);
  EXPECT_NE(a.reason.find("auto"), std::string::npos);
  EXPECT_EQ(model::choose_precision("fp32", torch::kCPU).precision, model::Precision::fp32);
  EXPECT_EQ(model::choose_precision("bf16", torch::kCPU).precision, model::Precision::bf16);
  EXPECT_THROW(model::choose_precision("fp16", torch::kCPU), Error);
}

TEST(Precision, TheGuardRunsConvolutionsInBf16AndRestoresFp32) {
  const auto x = torch::randn({1, 3, 8, 8}), w = torch::randn({4, 3, 3, 3});
  {
    const model::PrecisionGuard g(model::Precision::bf16, torch::kCPU);
    EXPECT_EQ(torch::conv2d(x, w).scalar_type(), torch::kBFloat16);
    const model::PrecisionGuard inner(model::Precision::fp32, torch::kCPU);  // no change
    EXPECT_EQ(torch::conv2d(x, w).scalar_type(), torch::kBFloat16);
  }
  EXPECT_EQ(torch::conv2d(x, w).scalar_type(), torch::kFloat32);
  const auto ref = torch::conv2d(x, w);
  torch::Tensor low;
  {
    const model::PrecisionGuard g(model::Precision::bf16, torch::kCPU);
    low = torch::conv2d(x, w).to(torch::kFloat32);
  }
  // bf16 keeps 8 significant bits: relative error of a 27-term dot product well under 5 %.
  EXPECT_LT((low - ref).abs().max().item<double>(), 0.05 * ref.abs().max().item<double>());
}

TEST(Training, InitStartsFromATrainedModelsWeights) {
  const auto a = test::fresh_dir("train_init_a"), b = test::fresh_dir("train_init_b");
  train::TrainConfig t = tiny_train(a);
  t.epochs = 1;
  train::train(t, false);
  // Warm start from the model folder (its best.model) with a step too small to move anything:
  // Adam moves each weight by about lr per step, so after one epoch the weights are the start's.
  train::TrainConfig u = tiny_train(b);
  u.epochs = 1;
  u.init = a.string();
  u.lr = u.lr_late = 1e-12;
  u.seed = 7;  // another seed would draw other initial weights without --init
  train::train(u, false);
  CollapseNet from = model::load_model(a / "best.model"), to = model::load_model(b / "last.model");
  const auto pa = from->named_parameters(), pb = to->named_parameters();
  ASSERT_EQ(pa.size(), pb.size());
  for (std::size_t i = 0; i < pa.size(); ++i)
    EXPECT_TRUE(torch::allclose(pa[i].value(), pb[i].value(), 0, 1e-6)) << pa[i].key();

  // Another architecture is refused, naming the flag; so is a folder without best.model.
  train::TrainConfig wide = tiny_train(test::fresh_dir("train_init_wide"));
  wide.model.width = 0.5;
  wide.init = (a / "best.model").string();
  try {
    train::train(wide, false);
    ADD_FAILURE() << "a width-1/2 run started from a width-1/4 model";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--init"), std::string::npos) << e.what();
  }
  EXPECT_THROW(model::load_model(test::fresh_dir("train_init_empty")), Error);
}

// Pile batching is a regrouping of the same sums: each pile's depth encoded once and each mask
// once, then gathered per candidate, gives the gradients of the per-candidate forward passes.
// (Batch norm in eval mode, where it is a fixed affine map: in training mode its statistics
// are the batch's, which no regrouping can keep.) fp32 to float rounding; bf16 autocast to its
// 8-bit mantissa.
TEST(Training, APileBatchedStepGivesThePerSampleGradients) {
  ModelConfig mc = tiny_config(32, 32);
  mc.outcomes = 3;
  torch::manual_seed(21);
  torch::set_num_threads(1);
  CollapseNet net(mc);
  const train::SampleCache cache(Dataset(tiny_dataset()), mc);
  // The first two piles' samples, contiguous by pile (the manifest's order).
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < cache.size(); ++i)
    if (cache.record(i).scene <= 1) idx.push_back(i);
  ASSERT_GE(idx.size(), 6u);
  const train::PileBatch pb = cache.pile_batch(idx, {}, 0);
  EXPECT_EQ(pb.pairs.depth3.size(0), 2);                        // one depth per pile
  EXPECT_LT(pb.pairs.masks.size(0), std::int64_t(idx.size()));  // a mask per object
  // The training loss with class weight 1 (a weighted mean over a batch is not the mean of
  // the samples' weighted means).
  auto loss_of = [&](const model::NetOutput& o, const torch::Tensor& label,
                     const torch::Tensor& outcome) {
    return torch::nn::functional::cross_entropy(o.logits.to(torch::kFloat32), label) +
           torch::binary_cross_entropy_with_logits(o.outcome.to(torch::kFloat32), outcome);
  };
  auto grads = [&]() {
    std::vector<torch::Tensor> g;
    for (auto& p : net->parameters()) {
      g.push_back(p.grad().defined() ? p.grad().clone() : torch::zeros_like(p));
      p.mutable_grad() = torch::Tensor();
    }
    return g;
  };
  for (const model::Precision precision : {model::Precision::fp32, model::Precision::bf16}) {
    net->eval();
    {
      const model::PrecisionGuard autocast(precision, torch::Device(torch::kCPU));
      loss_of(net->forward_pairs(pb.pairs), pb.label, pb.outcome).backward();
    }
    const std::vector<torch::Tensor> piled = grads();
    // Per sample: one forward pass each; the batch's mean loss is the mean of theirs.
    const train::Batch b = cache.batch(idx, {}, 0);
    const auto n = static_cast<double>(idx.size());
    for (std::int64_t k = 0; k < b.depth.size(0); ++k) {
      const model::PrecisionGuard autocast(precision, torch::Device(torch::kCPU));
      const auto one = [&](const torch::Tensor& t) { return t.narrow(0, k, 1); };
      (loss_of(net->forward_all(one(b.depth), one(b.extract), one(b.support)), one(b.label),
               one(b.outcome)) /
       n)
          .backward();
    }
    const std::vector<torch::Tensor> single = grads();
    ASSERT_EQ(piled.size(), single.size());
    // Each tensor's difference relative to its size: float rounding in fp32, bf16's 2^-8
    // per operation (accumulated over the layers) under autocast.
    const bool fp32 = precision == model::Precision::fp32;
    double worst = 0;
    for (std::size_t i = 0; i < piled.size(); ++i) {
      const double size = single[i].norm().item<double>();
      if (size < 1e-8) continue;
      worst = std::max(worst, (piled[i] - single[i]).norm().item<double>() / size);
    }
    EXPECT_LT(worst, fp32 ? 1e-4 : 5e-2) << (fp32 ? "fp32" : "bf16");
  }
}

TEST(Training, Bf16TrainingKeepsFp32WeightsAndLearns) {
  const auto run = test::fresh_dir("train_bf16");
  train::TrainConfig t = tiny_train(run);
  t.precision = "bf16";
  t.epochs = 3;
  const auto r = train::train(t, false);
  ASSERT_EQ(r.history.size(), 3u);
  EXPECT_NE(r.precision.find("bf16"), std::string::npos);
  for (const auto& e : r.history) EXPECT_TRUE(std::isfinite(e.train_loss));
  EXPECT_LT(r.history[2].train_loss, r.history[0].train_loss);  // lr 1e-3 on 3 scenes
  CollapseNet net = model::load_model(run / "last.model");
  for (const auto& p : net->parameters()) EXPECT_EQ(p.scalar_type(), torch::kFloat32);
}

TEST(Training, AWallClockBudgetStopsBeforeTheNextEpoch) {
  const auto run = test::fresh_dir("train_budget");
  train::TrainConfig t = tiny_train(run);
  t.epochs = 5;
  t.max_minutes = 1e-9;  // spent after the first epoch, which always runs
  EXPECT_EQ(train::train(t, false).history.size(), 1u);
  t.max_minutes = 0;  // extending the budget resumes the same run
  EXPECT_EQ(train::train(t, true).history.size(), 5u);
  // The late rate by time: from the first epoch after 1e-12 of a 1e6-minute budget (60 us).
  const auto run2 = test::fresh_dir("train_budget_lr");
  train::TrainConfig u = tiny_train(run2);
  u.epochs = 2;
  u.max_minutes = 1e6;
  u.lr_drop_fraction = 1e-12;
  const auto h = train::train(u, false).history;
  ASSERT_EQ(h.size(), 2u);
  EXPECT_EQ(h[0].lr, u.lr);
  EXPECT_EQ(h[1].lr, u.lr_late);
}

TEST(Model, VggWeightImportLandsEveryTensorInItsLayer) {
  // A synthetic file in the documented format: a TorchScript module with children "0", "2",
  // ... "28" (torchvision's conv indices), each holding weight and bias.
  CollapseNet net(model::preset_config("paper"));
  torch::jit::Module features("features");
  std::map<std::string, torch::Tensor> expected;
  int k = 0;
  for (const auto& p : net->vgg()->named_parameters(true)) {
    const std::string child = p.key().substr(0, p.key().find('.'));
    const std::string leaf = p.key().substr(p.key().find('.') + 1);
    (void)leaf;
    expected[p.key()] = torch::full(p.value().sizes(), 0.001 * (++k));
  }
  std::map<std::string, torch::jit::Module> children;
  for (const auto& [key, t] : expected) {
    const std::string child = key.substr(0, key.find('.'));
    if (!children.count(child)) children.emplace(child, torch::jit::Module("conv" + child));
    children.at(child).register_parameter(key.substr(key.find('.') + 1), t, false);
  }
  for (auto& [name, m] : children) features.register_module(name, m);
  const auto dir = test::fresh_dir("vgg_import");
  fs::create_directories(dir);
  features.save((dir / "vgg16_features.pt").string());
  EXPECT_EQ(model::load_vgg_weights(net, dir / "vgg16_features.pt"), 26);
  for (const auto& p : net->vgg()->named_parameters(true))
    EXPECT_TRUE(torch::equal(p.value(), expected.at(p.key()))) << p.key();
  // A lite (width 1/4) model cannot take them.
  CollapseNet lite(model::preset_config("lite"));
  EXPECT_THROW(model::load_vgg_weights(lite, dir / "vgg16_features.pt"), Error);
  // Freezing the first 15 layers stops their gradients only.
  model::freeze_vgg_layers(net, 15);
  EXPECT_FALSE(net->vgg()[0]->parameters()[0].requires_grad());
  EXPECT_FALSE(net->vgg()[12]->parameters()[0].requires_grad());
  EXPECT_TRUE(net->vgg()[17]->parameters()[0].requires_grad());
}

}  // namespace
}  // namespace shelfpick
