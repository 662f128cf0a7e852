// Issue 18: the network was trained on the simulator's default camera (256 x 256, 37 degrees,
// 0.45 m before the opening). A real-like photo (1280 x 1024, 60 degrees, another pose) scored
// in its own pixels is outside that distribution; moved into the training camera's view first
// (camera/reproject.hpp), its candidates should be ranked as the training camera's own render
// of the same pile ranks them. The reference is that render, scored by the same network; both
// sides use the render's true object masks, so segmentation does not enter the comparison.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <numeric>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "perception/input.hpp"
#include "planner/planner.hpp"
#include "real_photo.hpp"

namespace shelfpick {
namespace {

using Key = std::pair<int, int>;  // extract, support (-1 none)

std::map<Key, double> risks(const planner::Plan& plan) {
  std::map<Key, double> out;
  for (const auto& c : plan.candidates)
    if (c.scored) out[{c.pair.extract, c.pair.support.value_or(-1)}] = c.risk;
  return out;
}

std::vector<double> ranks(const std::vector<double>& x) {
  std::vector<std::size_t> idx(x.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return x[a] < x[b]; });
  std::vector<double> r(x.size());
  for (std::size_t i = 0; i < idx.size();) {
    std::size_t j = i;
    while (j + 1 < idx.size() && x[idx[j + 1]] == x[idx[i]]) ++j;
    for (std::size_t k = i; k <= j; ++k) r[idx[k]] = (i + j) / 2.0;  // ties: mean rank
    i = j + 1;
  }
  return r;
}

double spearman(const std::vector<double>& a, const std::vector<double>& b) {
  const std::vector<double> ra = ranks(a), rb = ranks(b);
  const double ma = std::accumulate(ra.begin(), ra.end(), 0.0) / ra.size();
  const double mb = std::accumulate(rb.begin(), rb.end(), 0.0) / rb.size();
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < ra.size(); ++i)
    sab += (ra[i] - ma) * (rb[i] - mb), saa += (ra[i] - ma) * (ra[i] - ma),
        sbb += (rb[i] - mb) * (rb[i] - mb);
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0;
}

struct Agreement {
  double spearman = 0, abs_diff = 0;
  int same_best = 0, photos = 0;
};

void add(Agreement& g, const std::map<Key, double>& ref, const std::map<Key, double>& got) {
  std::vector<double> a, b;
  Key best_ref{}, best_got{};
  double lo_ref = 2, lo_got = 2;
  for (const auto& [k, r] : ref) {
    const auto it = got.find(k);
    if (it == got.end()) continue;
    a.push_back(r), b.push_back(it->second);
    if (r < lo_ref) lo_ref = r, best_ref = k;
    if (it->second < lo_got) lo_got = it->second, best_got = k;
  }
  if (a.size() < 3) return;
  double d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) d += std::abs(a[i] - b[i]);
  g.spearman += spearman(a, b), g.abs_diff += d / a.size();
  g.same_best += best_ref == best_got;
  ++g.photos;
}

cv::Mat objects_only(cv::Mat instance, int hand) {
  instance = instance.clone();
  instance.setTo(0, instance == kInstanceShelf);
  if (hand >= 0) instance.setTo(0, instance == hand);
  return instance;
}

// On 16 lit real-like photos (four pile styles, half JPEG, a quarter with a hand), with the true
// pose: the training-view scores agree with the training camera's (rank correlation of r_c over
// the candidates) better than the photo-view scores do, and well (>= 0.6 on average).
TEST(RealPhotos, ScoringInTheTrainingViewRanksAsTheTrainingCameraDoes) {
  const std::string model = std::string(SHELFPICK_SOURCE_DIR) + "/models/default/best.model";
  planner::PlannerConfig cfg;
  cfg.keep_probabilities = false;
  planner::PlannerConfig photo_cfg = cfg;
  photo_cfg.score_in_training_view = false;
  const planner::Planner training(planner::network_scorer(model), cfg);
  const planner::Planner photo(planner::network_scorer(model), photo_cfg);
  Agreement in_training, in_photo;
  for (std::uint64_t seed = 300; seed < 316; ++seed) {
    const test::Photo ph = test::real_like_photo("various", test::kStyles[seed % 4], seed, false,
                                                 seed % 2, seed % 4 == 1);
    const CameraConfig sim;
    const Observation o = render(ph.scene, sim);
    planner::PlanInput ref{o.depth, sim, true, objects_only(o.instance, -1), {}};
    planner::PlanInput in{ph.depth, ph.truth, true, objects_only(ph.instance, ph.hand), {}};
    const planner::Plan ref_plan = training.plan(ref);
    EXPECT_TRUE(ref_plan.scoring_view.identity);  // the training camera's own image: unmoved
    const auto r = risks(ref_plan);
    add(in_training, r, risks(training.plan(in)));
    add(in_photo, r, risks(photo.plan(in)));
  }
  ASSERT_GE(in_training.photos, 12);
  for (const auto* g : {&in_training, &in_photo})
    std::printf("[ scoring view ] %s: Spearman %.3f, |r_c diff| %.4f, same safest %d / %d\n",
                g == &in_training ? "training" : "photo   ", g->spearman / g->photos,
                g->abs_diff / g->photos, g->same_best, g->photos);
  EXPECT_GT(in_training.spearman / in_training.photos, in_photo.spearman / in_photo.photos);
  EXPECT_GE(in_training.spearman / in_training.photos, 0.6);
}

}  // namespace
}  // namespace shelfpick
