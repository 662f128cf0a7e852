// Segmentation backends side by side (issue 33): for each backend, the fraction of objects
// matched one-to-one by a segment at IoU >= 0.5 and >= 0.75, and merges and splits counted
// separately, on three image sets:
//   photos  issue 18's real-like photos (1280 x 1024 8-bit/JPEG structured light, shadows,
//           labels, hands; tests/real_photo.cpp, seeds 400..), 6 boxes each;
//   sim     fresh renders by the simulator's own camera (256 x 256, default noise), every pile
//           style, same and various (seeds 9400000..);
//   poses   renders at real-sensor poses and intrinsics with the sensor artefacts (segdata's
//           camera and sensor model, seeds never used for training: 9500000..).
// The true camera pose is given to every backend (the comparison is of the segmenters). An
// object counts when it covers at least 0.25 % of the image. Match: its best segment's IoU
// (one-to-one above 0.5). Merge: an object with at least half its pixels in a segment that
// also holds at least half of another object. Split: an object of which two or more segments
// each hold at least 20 %. Last, the learned backend's inference time at 640 x 512.
//
// First (issue 40), the real development set (tests/data/real: 11 photos of the paper's
// authors, boxes marked by hand in marks.json): per photo and backend, planned as a user would
// (`plan --depth-range 600,800` with the intrinsics estimate, the pose estimated from the shelf),
// the boxes that are one segment of their own at IoU >= 0.75 with their polygon (its pixels with
// a return), merges, splits, the segment count against the box count, and segments on the hand.
//
// Usage: shelfpick_bench_segment [model (models/segmenter/best.segmenter)] [photos (16)]
//                                [sim piles per style and set (4)] [poses images (48)]
//                                [real: only the real development set [preview folder: each
//                                photo's segments with the marked boxes' outlines, PNG, or -
//                                [planner settings JSON applied after the 8-bit settings]]
//                                 | all - SETTINGS: every set with these settings
//                                 | sensor: the artefacts of the real photos and of `photos`
//                                 real-like photos of the sensor model, side by side
//                                 | folds CANDIDATES.json: honest folds on the real set,
//                                 {"candidates": [{"name", "settings"}]}, "MODEL" in them
//                                 the model argument: real_folds below]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "../tests/real_photo.hpp"
#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/json_util.hpp"
#include "common/rng.hpp"
#include "dataset/segdata.hpp"
#include "perception/input.hpp"
#include "perception/learned.hpp"
#include "perception/segment_count.hpp"
#include "perception/segmenter.hpp"
#include "planner/plan_config.hpp"
#include "planner/planner.hpp"
#include "scene/object_set.hpp"
#include "sim/pile.hpp"
#include "train/segtrain.hpp"
#include "trial/zero_scorer.hpp"

using namespace shelfpick;
namespace fs = std::filesystem;

namespace {

struct Image {
  cv::Mat depth, instance;  ///< instance: segdata's values (objects id + 1)
  CameraConfig camera;
  int objects = 0;
  std::vector<Vec3> sizes;       ///< the object set's
  perception::DepthRange range;  ///< 8-bit photos: their range (else 0)
};

struct Counts {
  int objects = 0, at50 = 0, at75 = 0, merged = 0, split = 0, segments = 0;
  double ms = 0;
  int images = 0;
};

void score(const Image& im, const std::vector<perception::Segment>& segs, Counts& c) {
  c.segments += static_cast<int>(segs.size());
  // Every object takes part (a merge with a small one counts); the small ones are not counted.
  std::vector<cv::Mat> truth;
  for (int id = 0; id < im.objects; ++id) truth.push_back(im.instance == instance_value(id));
  const std::vector<perception::BoxCount> boxes = perception::count_boxes(truth, segs);
  for (int id = 0; id < im.objects; ++id) {
    if (cv::countNonZero(truth[id]) < 0.0025 * im.depth.total()) continue;
    const perception::BoxCount& b = boxes[id];
    ++c.objects;
    c.at50 += b.best_iou >= 0.5;
    c.at75 += b.best_iou >= 0.75;
    c.merged += b.merged;
    c.split += b.split;
  }
}

std::vector<Vec3> sizes_of(const std::string& set) {
  std::vector<Vec3> out;
  for (const BoxType& b :
       load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects" / (set + ".json")).boxes)
    out.push_back(b.size);
  return out;
}

/// An instance map (0 none, k object k) as segments with masks only (what score reads).
std::vector<perception::Segment> mask_segments(const cv::Mat& instance) {
  std::vector<perception::Segment> out;
  for (int k = 1; k < 255; ++k) {
    perception::Segment s;
    s.mask = instance == k;
    if (cv::countNonZero(s.mask) > 0) out.push_back(std::move(s));
  }
  return out;
}

/// What a perfect network would output for `im`: the true foreground, boundaries and votes
/// (every return votes for its object's true centre), at the model's working size.
perception::LearnedOutputs true_outputs(const Image& im, const model::SegNetConfig& mc) {
  const model::SegInput in = model::segnet_input(im.depth, im.camera.intrinsics, mc, "truth");
  const train::SegTargets t = train::seg_targets(in, im.instance, mc);
  return perception::learned_outputs(in, im.depth.size(), t.fg[0][0], t.boundary[0][0], t.offset[0],
                                     mc.scale_m);
}

/// The real development set, per photo and backend (see the top).
void real_set(const std::shared_ptr<const perception::LearnedSegmenter>& learned,
              const fs::path& previews, const fs::path& settings) {
  const std::vector<test::MarkedPhoto> set = test::real_development_set();
  const Json tweak = settings.empty() ? Json() : read_json_file(settings);
  std::printf(
      "real development set (tests/data/real/marks.json): IoU >= 0.75 with the marked "
      "polygon\n");
  std::printf("%-13s %-15s | %5s %5s %5s %6s %5s %8s %5s %7s\n", "photo", "backend", "boxes", "own",
              "own.5", "merged", "split", "segments", "hand", "ms");
  for (const auto backend :
       {perception::SegmenterBackend::kRegionGrowing, perception::SegmenterBackend::kLccp,
        perception::SegmenterBackend::kLearned}) {
    if (backend == perception::SegmenterBackend::kLearned && !learned) continue;
    int boxes = 0, own = 0, exact = 0, photos = 0, own_50 = 0;
    for (const test::MarkedPhoto& photo : set) {
      std::vector<perception::Segment> segs;
      double ms = 0;
      try {
        segs = test::plan_segments(photo, backend, learned, tweak, &ms);
      } catch (const Error& e) {
        std::printf("%-13s %-15s | %s\n", photo.name.c_str(),
                    perception::segmenter_backend_name(backend), e.what());
      }
      if (!previews.empty()) {
        cv::Mat view = perception::segments_preview(photo.depth, segs);
        for (const cv::Mat& t : photo.boxes) {
          std::vector<std::vector<cv::Point>> contours;
          cv::findContours(t.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
          cv::drawContours(view, contours, -1, cv::Scalar(255, 255, 255), 1);
        }
        fs::create_directories(previews);
        cv::imwrite((previews / (fs::path(photo.name).stem().string() + "_" +
                                 perception::segmenter_backend_name(backend) + ".png"))
                        .string(),
                    view);
      }
      const perception::SegmentCounts c =
          perception::count_segments(photo.boxes, photo.not_boxes, segs);
      const int own50 = perception::count_segments(photo.boxes, photo.not_boxes, segs, 0.5).own;
      boxes += c.boxes, own += c.own, exact += c.count_exact(), ++photos, own_50 += own50;
      std::printf("%-13s %-15s | %5d %5d %5d %6d %5d %8d %5d %7.0f\n", photo.name.c_str(),
                  perception::segmenter_backend_name(backend), c.boxes, c.own, own50, c.merged,
                  c.split, c.segments, c.on_not_boxes, ms);
    }
    std::printf(
        "%-13s %-15s | %d of %d boxes one segment of their own (%.1f %%; at IoU >= 0.5: %d); "
        "segment count exact in %d of %d photos\n",
        "all", perception::segmenter_backend_name(backend), own, boxes,
        100.0 * own / std::max(1, boxes), own_50, exact, photos);
    std::fflush(stdout);
  }
}

/// Honest folds on the real development set: every candidate (a name and planner settings) is
/// scored on every photo; a choice among them is made on some photos and reported on the
/// others: leave one photo out (the candidate best on the other ten, by boxes own at IoU 0.75,
/// then exact counts, then the list's order, scored on the one left out) and two folds (the
/// photos at even and odd places of marks.json, each chosen on one and reported on the other).
void real_folds(const fs::path& candidates_file, const fs::path& model) {
  const Json file = read_json_file(candidates_file);
  if (!file.contains("candidates") || !file.at("candidates").is_array() ||
      file.at("candidates").empty())
    throw Error(candidates_file.string() + ": needs a non-empty 'candidates' list");
  std::vector<std::string> names;
  std::vector<Json> settings;
  for (const Json& c : file.at("candidates")) {
    names.push_back(c.at("name").get<std::string>());
    // "MODEL" in a candidate's settings is the bench's model argument.
    std::string text = c.value("settings", Json::object()).dump();
    for (std::size_t at; (at = text.find("\"MODEL\"")) != std::string::npos;)
      text.replace(at, 7, Json(model.string()).dump());
    settings.push_back(Json::parse(text));
  }
  const std::vector<test::MarkedPhoto> set = test::real_development_set();
  const std::size_t np = set.size(), nc = names.size();
  std::vector<std::vector<perception::SegmentCounts>> score(
      nc, std::vector<perception::SegmentCounts>(np));
  std::vector<double> ms(nc, 0);
  std::printf("real development set, folds: boxes own at IoU >= 0.75 (segments / boxes)\n");
  std::printf("%-4s %-36s |", "#", "candidate");
  for (const auto& p : set) std::printf(" %8.8s", fs::path(p.name).stem().string().c_str());
  std::printf(" | %5s %5s %6s\n", "own", "exact", "ms");
  for (std::size_t c = 0; c < nc; ++c) {
    int own = 0, exact = 0;
    std::printf("%-4zu %-36.36s |", c, names[c].c_str());
    for (std::size_t p = 0; p < np; ++p) {
      std::vector<perception::Segment> segs;
      double t = 0;
      try {
        segs = test::plan_segments(set[p], perception::SegmenterBackend::kRegionGrowing, nullptr,
                                   settings[c], &t);
      } catch (const Error& e) {
        std::fprintf(stderr, "%s on %s: %s\n", names[c].c_str(), set[p].name.c_str(), e.what());
      }
      ms[c] += t / np;
      score[c][p] = perception::count_segments(set[p].boxes, set[p].not_boxes, segs);
      own += score[c][p].own, exact += score[c][p].count_exact();
      std::printf(" %2d %2d/%-2d", score[c][p].own, score[c][p].segments, score[c][p].boxes);
    }
    std::printf(" | %5d %5d %6.0f\n", own, exact, ms[c]);
    std::fflush(stdout);
  }
  int boxes = 0;
  for (const auto& p : set) boxes += static_cast<int>(p.boxes.size());
  // The best candidate on the photos `on` (own, then exact, then the first listed).
  const auto choose = [&](const std::vector<std::size_t>& on) {
    std::size_t best = 0;
    std::pair<int, int> best_key{-1, -1};
    for (std::size_t c = 0; c < nc; ++c) {
      std::pair<int, int> key{0, 0};
      for (std::size_t p : on)
        key.first += score[c][p].own, key.second += score[c][p].count_exact();
      if (key > best_key) best_key = key, best = c;
    }
    return best;
  };
  int lopo_own = 0, lopo_exact = 0;
  std::printf("\nleave one photo out: the candidate chosen on the other photos, scored on it\n");
  for (std::size_t p = 0; p < np; ++p) {
    std::vector<std::size_t> rest;
    for (std::size_t q = 0; q < np; ++q)
      if (q != p) rest.push_back(q);
    const std::size_t c = choose(rest);
    lopo_own += score[c][p].own, lopo_exact += score[c][p].count_exact();
    std::printf("  %-13s chosen %-36s own %d of %d, segments %d\n", set[p].name.c_str(),
                names[c].c_str(), score[c][p].own, score[c][p].boxes, score[c][p].segments);
  }
  std::printf("  held out: %d of %d boxes own (%.1f %%), counts exact in %d of %zu photos\n",
              lopo_own, boxes, 100.0 * lopo_own / boxes, lopo_exact, np);
  std::vector<std::size_t> fold[2];
  for (std::size_t p = 0; p < np; ++p) fold[p % 2].push_back(p);
  int two_own = 0, two_exact = 0;
  std::printf("\ntwo folds (marks.json's even and odd places):\n");
  for (int f = 0; f < 2; ++f) {
    const std::size_t c = choose(fold[1 - f]);
    int own = 0, exact = 0, b = 0;
    for (std::size_t p : fold[f])
      own += score[c][p].own, exact += score[c][p].count_exact(), b += score[c][p].boxes;
    two_own += own, two_exact += exact;
    std::printf(
        "  fold %c (%zu photos, %d boxes): chosen on fold %c: %-30s own %d of %d (%.1f %%), exact "
        "%d\n",
        'A' + f, fold[f].size(), b, 'A' + (1 - f), names[c].c_str(), own, b,
        100.0 * own / std::max(1, b), exact);
  }
  std::printf("  held out: %d of %d boxes own (%.1f %%), counts exact in %d of %zu photos\n",
              two_own, boxes, 100.0 * two_own / boxes, two_exact, np);
  std::printf("\nper candidate on each fold (own of boxes): ");
  for (int f = 0; f < 2; ++f) std::printf("%s fold %c", f ? "," : "", 'A' + f);
  std::printf("\n");
  for (std::size_t c = 0; c < nc; ++c) {
    std::printf("  %-36s", names[c].c_str());
    for (int f = 0; f < 2; ++f) {
      int own = 0, b = 0;
      for (std::size_t p : fold[f]) own += score[c][p].own, b += score[c][p].boxes;
      std::printf(" %3d/%-3d", own, b);
    }
    std::printf("\n");
  }
}

/// The sensor's artefacts in one image, measured on its boxes (issue 40: the real photos
/// against the sensor model's), in % unless stated.
struct Artefacts {
  double interior_holes = 0;  ///< box pixels 10+ px inside the outline without a return
  double edge_dropouts = 0;   ///< box pixels within 3 px of the outline without a return
  double seams = 0;           ///< pixels within 3 px of two boxes without a return
  double saturated = 0;       ///< returns at the brightest 8-bit value (the near clip)
  double plane_noise_mm = 0;  ///< estimate_depth_noise_mm inside the boxes
  double step_mm = 0;         ///< the 8-bit depth step
  double blocking = 0;        ///< mean |difference| across 8 px block borders / within blocks
};

Artefacts artefacts(const cv::Mat& depth, const cv::Mat& grey, const std::vector<cv::Mat>& boxes,
                    const perception::DepthRange& range) {
  Artefacts a;
  const cv::Mat none = depth == 0;
  const cv::Mat k3 = cv::getStructuringElement(cv::MORPH_ELLIPSE, {7, 7});
  const cv::Mat k4 = cv::getStructuringElement(cv::MORPH_ELLIPSE, {21, 21});
  double in = 0, in_none = 0, ring = 0, ring_none = 0, seam = 0, seam_none = 0;
  cv::Mat any = cv::Mat::zeros(depth.size(), CV_8UC1), near_two = any.clone();
  cv::Mat grown_sum = cv::Mat::zeros(depth.size(), CV_8UC1);
  for (const cv::Mat& b : boxes) {
    cv::Mat inner, grown;
    cv::erode(b, inner, k4);
    cv::dilate(b, grown, k3);
    in += cv::countNonZero(inner), in_none += cv::countNonZero(inner & none);
    const cv::Mat edge = b & ~inner;
    cv::Mat edge3;
    cv::erode(b, edge3, k3);
    ring += cv::countNonZero(b & ~edge3), ring_none += cv::countNonZero(b & ~edge3 & none);
    near_two |= grown & any;  // within 3 px of this box and of an earlier one
    any |= grown;
  }
  seam = cv::countNonZero(near_two), seam_none = cv::countNonZero(near_two & none);
  a.interior_holes = 100 * in_none / std::max(1.0, in);
  a.edge_dropouts = 100 * ring_none / std::max(1.0, ring);
  a.seams = seam > 0 ? 100 * seam_none / seam : -1;
  cv::Mat inside = cv::Mat::zeros(depth.size(), CV_8UC1);
  for (const cv::Mat& b : boxes) inside |= b;
  cv::Mat boxed = cv::Mat::zeros(depth.size(), CV_16UC1);
  depth.copyTo(boxed, inside);
  a.plane_noise_mm = perception::estimate_depth_noise_mm(boxed);
  if (!grey.empty()) {
    a.step_mm = (range.far_mm - range.near_mm) / 254;
    a.saturated = 100.0 * cv::countNonZero(grey >= 250) / std::max(1, cv::countNonZero(grey));
    double across = 0, within = 0;
    int n_across = 0, n_within = 0;
    for (int v = 0; v < grey.rows; ++v)
      for (int u = 0; u + 1 < grey.cols; ++u) {
        const int g0 = grey.at<std::uint8_t>(v, u), g1 = grey.at<std::uint8_t>(v, u + 1);
        if (!g0 || !g1 || std::abs(g0 - g1) > 3 || !inside.at<std::uint8_t>(v, u)) continue;
        ((u % 8 == 7) ? across : within) += std::abs(g0 - g1);
        ++((u % 8 == 7) ? n_across : n_within);
      }
    a.blocking = (across / std::max(1, n_across)) / std::max(1e-9, within / std::max(1, n_within));
  }
  return a;
}

void print_artefacts(const char* set, const std::string& name, const Artefacts& a) {
  std::printf("%-8s %-16s | %6.1f %6.1f %6.1f %6.2f %6.2f %5.2f %5.2f\n", set, name.c_str(),
              a.interior_holes, a.edge_dropouts, a.seams, a.saturated, a.plane_noise_mm, a.step_mm,
              a.blocking);
}

/// The real photos' artefacts next to the sensor model's (issue 18's real-like photos).
void sensor_table(int model_photos) {
  std::printf(
      "sensor artefacts on the boxes: %% of pixels without a return inside (10+ px in), "
      "at the outline (3 px), at seams (within 3 px of two boxes); %% of returns at the "
      "near clip; plane noise (mm); 8-bit step (mm); JPEG blocking (1 = none)\n");
  std::printf("%-8s %-16s | %6s %6s %6s %6s %6s %5s %5s\n", "set", "image", "inside", "edge",
              "seams", "satur.", "noise", "step", "block");
  const fs::path dir = fs::path(SHELFPICK_SOURCE_DIR) / "tests/data/real";
  for (const test::MarkedPhoto& p : test::real_development_set()) {
    cv::Mat grey = cv::imread((dir / p.name).string(), cv::IMREAD_GRAYSCALE);
    print_artefacts("real", p.name, artefacts(p.depth, grey, p.outlines, p.range));
  }
  for (int i = 0; i < model_photos; ++i) {  // as the tests and the photos set make them
    const std::uint64_t seed = 400 + i;
    const std::string style = test::kStyles[seed % 4];
    const std::string set = style[0] == 'b' ? "same" : "various";
    const test::Photo ph = test::real_like_photo(set, style, seed, false, seed % 2, seed % 4 == 2);
    std::vector<cv::Mat> boxes;
    for (std::size_t id = 0; id < ph.scene.objects.size(); ++id) {
      cv::Mat b = ph.instance == instance_value(static_cast<int>(id));
      if (cv::countNonZero(b) > 0) boxes.push_back(b);
    }
    print_artefacts("model", "seed " + std::to_string(seed) + (seed % 2 ? " jpeg" : ""),
                    artefacts(ph.depth, ph.grey, boxes, ph.range));
  }
}

}  // namespace

int main(int argc, char** argv) {
  const fs::path model = argc > 1 ? fs::path(argv[1]) : perception::default_segmenter_path();
  const int photos = argc > 2 ? std::atoi(argv[2]) : 16;
  const int sim_piles = argc > 3 ? std::atoi(argv[3]) : 4;
  const int pose_images = argc > 4 ? std::atoi(argv[4]) : 48;
  std::shared_ptr<const perception::LearnedSegmenter> learned;
  if (fs::exists(model))
    learned = std::make_shared<const perception::LearnedSegmenter>(model);
  else
    std::printf("no model at %s: the learned backend is left out\n", model.string().c_str());
  if (argc > 5 && std::string(argv[5]) == "sensor") {
    sensor_table(photos);
    return 0;
  }
  if (argc > 6 && std::string(argv[5]) == "folds") {
    real_folds(argv[6], model);
    return 0;
  }
  const bool real_only = argc > 5 && std::string(argv[5]) == "real";
  const auto arg = [&](int i) {
    return argc > i && std::string(argv[i]) != "-" ? fs::path(argv[i]) : fs::path();
  };
  real_set(learned, arg(6), arg(7));
  // The settings file applies to every set ("all - FILE": the whole bench with them).
  const perception::SegmenterConfig base =
      arg(7).empty()
          ? perception::SegmenterConfig{}
          : planner::planner_config_from_json(read_json_file(arg(7)), arg(7).string()).segmenter;
  if (real_only) return 0;

  std::map<std::string, std::vector<Image>> sets;
  for (int i = 0; i < photos; ++i) {  // as tests/test_real_photos.cpp makes them
    const std::uint64_t seed = 400 + i;
    const std::string style = test::kStyles[seed % 4];
    const std::string set = style[0] == 'b' ? "same" : "various";
    const test::Photo ph = test::real_like_photo(set, style, seed, false, seed % 2, seed % 4 == 2);
    Image im{ph.depth,      ph.instance, ph.truth, static_cast<int>(ph.scene.objects.size()),
             sizes_of(set), ph.range};
    sets["photos"].push_back(im);
  }
  const char* names[] = {"same", "various"};
  for (int s = 0; s < 2; ++s)
    for (std::size_t st = 0; st < std::size(kPileStyles); ++st)
      for (int p = 0; p < sim_piles; ++p) {
        PileConfig pile;
        pile.style = kPileStyles[st];
        pile.num_objects = 6;
        const std::uint64_t seed = 9400000 + 1000 * s + 100 * st + p;
        const Scene scene =
            sim::make_pile(load_object_set(fs::path(SHELFPICK_SOURCE_DIR) / "configs/objects" /
                                           (std::string(names[s]) + ".json")),
                           Shelf{}, Material{}, pile, PhysicsSettings{}, sim::PileSettleConfig{},
                           seed)
                .scene;
        const CameraConfig cam;
        const Observation obs = render(scene, cam);
        Rng rng(seed);
        Image im{apply_noise(obs.depth, parse_noise("default", "noise"), rng),
                 obs.instance,
                 cam,
                 static_cast<int>(scene.objects.size()),
                 sizes_of(names[s]),
                 {}};
        sets["sim"].push_back(im);
      }
  {
    SegDataConfig c = default_segdata_config(SHELFPICK_SOURCE_DIR);
    c.seed = 9500000;
    c.views = 4;
    c.noise = parse_noise("default", "noise");  // issue 33's first set of poses, unchanged
    c.noise_from_zero = false;
    c.random_set_probability = 0;
    c.eight_bit_probability = 0;  // the 8-bit photos are the first set; these stay 16-bit
    for (int p = 0; p * c.views < pose_images; ++p) {
      const SegPile pile = make_seg_pile(c, p);
      for (std::size_t v = 0; v < pile.records.size(); ++v) {
        Image im{pile.depth[v], pile.instance[v],          pile.records[v].camera,
                 pile.objects,  sizes_of(pile.object_set), {}};
        sets["poses"].push_back(im);
      }
    }
  }

  std::printf("%-7s %-15s | %6s %7s %7s %7s %6s %8s %8s\n", "set", "backend", "images", "objects",
              "IoU>=.5", "IoU>=.75", "merged", "split", "ms");
  for (const char* set : {"photos", "sim", "poses"}) {
    for (const auto backend :
         {perception::SegmenterBackend::kRegionGrowing, perception::SegmenterBackend::kLccp,
          perception::SegmenterBackend::kLearned}) {
      if (backend == perception::SegmenterBackend::kLearned && !learned) continue;
      Counts c;
      for (const Image& im : sets[set]) {
        perception::SegmenterConfig cfg = base;
        if (im.range.far_mm > 0) {
          cfg = perception::settings_for_8bit(cfg, im.range);
          cfg.projector = perception::ProjectorSide::kRight;
        }
        cfg.box_sizes = im.sizes;
        cfg.backend = backend;
        cfg.learned = learned;
        const auto t0 = std::chrono::steady_clock::now();
        const auto segs = perception::segment_depth(im.depth, im.camera, cfg, set);
        c.ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                    .count();
        ++c.images;
        score(im, segs, c);
      }
      const double n = std::max(1, c.objects);
      std::printf("%-7s %-15s | %6d %7d %6.1f%% %7.1f%% %6d %8d %8.1f\n", set,
                  perception::segmenter_backend_name(backend), c.images, c.objects,
                  100 * c.at50 / n, 100 * c.at75 / n, c.merged, c.split, c.ms / c.images);
      std::fflush(stdout);
    }
    if (!learned) continue;
    // Where the learned backend loses: its network and grouping alone (no face analysis, fills
    // or size splits), and the same grouping on a perfect network's outputs.
    for (const bool truth : {false, true}) {
      Counts c;
      for (const Image& im : sets[set]) {
        const auto t0 = std::chrono::steady_clock::now();
        cv::Mat inst;
        if (truth) {
          const perception::LearnedOutputs o = true_outputs(im, learned->config());
          inst = perception::labels_at_input(perception::group_instances(o, {}), o, im.depth);
        } else {
          inst = learned->instances(im.depth, im.camera.intrinsics, {}, set);
        }
        c.ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                    .count();
        ++c.images;
        score(im, mask_segments(inst), c);
      }
      const double n = std::max(1, c.objects);
      std::printf("%-7s %-15s | %6d %7d %6.1f%% %7.1f%% %6d %8d %8.1f\n", set,
                  truth ? "true heads, raw" : "learned, raw", c.images, c.objects, 100 * c.at50 / n,
                  100 * c.at75 / n, c.merged, c.split, c.ms / c.images);
      std::fflush(stdout);
    }
  }
  if (learned) {  // the network and its grouping alone, at 640 x 512
    const test::Photo ph = test::real_like_photo("various", "flat", 500, false, false, false);
    cv::Mat depth;
    cv::resize(ph.depth, depth, {640, 512}, 0, 0, cv::INTER_NEAREST);
    Intrinsics k = ph.truth.intrinsics;
    k.width = 640, k.height = 512, k.fx /= 2, k.fy /= 2, k.cx = (k.cx + 0.5) / 2 - 0.5,
    k.cy = (k.cy + 0.5) / 2 - 0.5;
    learned->instances(depth, k, {}, "warm-up");
    std::vector<double> ms;
    for (int i = 0; i < 20; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      learned->instances(depth, k, {}, "timing");
      ms.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(ms.begin(), ms.end());
    std::printf("learned inference + grouping at 640 x 512: %.1f ms median, %.1f ms p95 (%s)\n",
                ms[ms.size() / 2], ms[ms.size() * 95 / 100], model.string().c_str());
  }
  return 0;
}
