// The segmentation pipeline: depth -> points -> crop -> faces -> joins -> recovery -> segments.
// Each stage lives in its own file (see stages.hpp); this file runs them in order.
#include "perception/segmenter.hpp"

#include <algorithm>
#include <opencv2/imgproc.hpp>

#include "common/error.hpp"
#include "dataset/labels.hpp"
#include "perception/learned.hpp"
#include "perception/stages.hpp"

namespace shelfpick::perception {

using namespace stages;

namespace {

/// Builds segments from groups of faces; drops small ones; orders left to right.
/// `object` holds each pixel's group (-1 none); a face belongs to its host's group.
std::vector<Segment> build_segments(const std::vector<Face>& faces, const std::vector<int>& host,
                                    const std::vector<int>& group, const cv::Mat& object,
                                    int groups, const cv::Mat& points, const CameraConfig& camera,
                                    const SegmenterConfig& cfg) {
  const CameraPose pose = camera_pose(camera);
  std::vector<Segment> out;
  for (int g = 0; g < groups; ++g) {
    Segment s;
    s.mask = object == g;
    for (std::size_t f = 0; f < faces.size(); ++f)
      if (group[f] == g && faces[f].pixels > 0 && host[f] == static_cast<int>(f))
        s.faces.push_back(faces[f]);  // hosted faces: in the mask, not a plane of their own
    s.area = cv::countNonZero(s.mask);
    if (s.area < cfg.min_segment_pixels || s.faces.empty()) continue;
    s.front_face = front_face_of(s.faces, pose);
    mean_point(points, s.mask, s.centroid);  // stays 0 without a finite point
    s.front_normal = s.faces[s.front_face].normal;
    out.push_back(std::move(s));
  }
  order_left_to_right(out);
  return out;
}

}  // namespace

ProjectorSide parse_projector_side(const std::string& text, const std::string& what) {
  for (const ProjectorSide s : {ProjectorSide::kNone, ProjectorSide::kLeft, ProjectorSide::kRight,
                                ProjectorSide::kAbove, ProjectorSide::kBelow})
    if (text == projector_side_name(s)) return s;
  throw Error(what + ": must be none, left, right, above or below, got '" + text + "'");
}

const char* projector_side_name(ProjectorSide side) {
  switch (side) {
    case ProjectorSide::kLeft:
      return "left";
    case ProjectorSide::kRight:
      return "right";
    case ProjectorSide::kAbove:
      return "above";
    case ProjectorSide::kBelow:
      return "below";
    default:
      return "none";
  }
}

SegmenterBackend parse_segmenter_backend(const std::string& text, const std::string& what) {
  for (const SegmenterBackend b :
       {SegmenterBackend::kRegionGrowing, SegmenterBackend::kLccp, SegmenterBackend::kLearned})
    if (text == segmenter_backend_name(b)) return b;
  throw Error(what + ": must be region-growing, lccp or learned, got '" + text + "'");
}

const char* segmenter_backend_name(SegmenterBackend backend) {
  switch (backend) {
    case SegmenterBackend::kLccp:
      return "lccp";
    case SegmenterBackend::kLearned:
      return "learned";
    default:
      return "region-growing";
  }
}

void SegmenterConfig::validate(const std::string& context) const {
  if (!(lccp_voxel_mm > 0 && lccp_seed_mm > lccp_voxel_mm && lccp_concavity_deg > 0 &&
        lccp_concavity_deg < 90))
    throw Error(context +
                ": lccp_voxel_mm must be > 0, lccp_seed_mm > lccp_voxel_mm and "
                "lccp_concavity_deg in (0, 90)");
  if (!(workspace.max.x > workspace.min.x && workspace.max.y > workspace.min.y &&
        workspace.max.z > workspace.min.z))
    throw Error(context + ": workspace box must have max > min on every axis");
  if (!(smoothness_deg > 0 && smoothness_deg < 90))
    throw Error(context + ": smoothness_deg must be in (0, 90)");
  if (!(curvature > 0)) throw Error(context + ": curvature must be > 0");
  if (neighbours < 3) throw Error(context + ": neighbours must be >= 3");
  if (min_cluster < 1 || min_segment_pixels < 1) throw Error(context + ": min sizes must be >= 1");
  if (threads < 0) throw Error(context + ": threads must be >= 0");
  if (!(jump_mm > 0)) throw Error(context + ": jump_mm must be > 0");
  if (!(adjacency_mm > 0 && coplanar_mm > 0 && planarity_mm > 0 && split_rms_mm > 0))
    throw Error(context + ": adjacency_mm, coplanar_mm, planarity_mm and split_rms_mm must be > 0");
  if (!(recover_mm >= 0)) throw Error(context + ": recover_mm must be >= 0");
  if (!(fill_no_return_px >= 0)) throw Error(context + ": fill_no_return_px must be >= 0");
  if (!(box_edge_tolerance_deg > 0 && box_edge_tolerance_deg < 45))
    throw Error(context + ": box_edge_tolerance_deg must be in (0, 45)");
  if (min_face_pixels < 1) throw Error(context + ": min_face_pixels must be >= 1");
  if (max_gap_px < 1 || max_gap_px > 20) throw Error(context + ": max_gap_px must be in 1..20");
  if (!(hole_rim_mm >= 0) || !(max_hole_fraction >= 0 && max_hole_fraction <= 1))
    throw Error(context + ": hole_rim_mm must be >= 0 and max_hole_fraction in [0, 1]");
  if (shadow_fill_px < 0) throw Error(context + ": shadow_fill_px must be >= 0 (0 = off)");
  if (!(box_size_tolerance_mm > 0)) throw Error(context + ": box_size_tolerance_mm must be > 0");
  if (!(band_join_fraction >= 0 && band_join_fraction <= 1))
    throw Error(context + ": band_join_fraction must be in [0, 1] (0 = off)");
  if (!(counts_focal_px >= 0)) throw Error(context + ": counts_focal_px must be >= 0 (0 = off)");
  if (max_width_px < 0 || max_height_px < 0)
    throw Error(context + ": max_width_px and max_height_px must be >= 0 (0 = off)");
  if (!(working_focal_px >= 0 || working_focal_px == -1))
    throw Error(context + ": working_focal_px must be >= 0 (0 = off) or -1 (auto)");
  if (!(shelf_remnant_mm >= 0)) throw Error(context + ": shelf_remnant_mm must be >= 0 (0 = off)");
  if (!(boundary_cut > 0 && boundary_cut < 1) || !(boundary_join >= 0 && boundary_join < 1) ||
      !(box_fill >= 0 && box_fill <= 1))
    throw Error(context +
                ": boundary_cut must be in (0, 1), boundary_join in [0, 1) and "
                "box_fill in [0, 1]");
  if (!(seam_mm >= 0) || !(seam_fraction > 0 && seam_fraction <= 1) || !(seam_min_width_mm > 0))
    throw Error(context +
                ": seam_mm must be >= 0 (0 = off), seam_fraction in (0, 1] and "
                "seam_min_width_mm > 0");
  if (learned_boundaries && !learned)
    throw Error(context +
                ": learned_boundaries needs the learned segmenter's model loaded "
                "(segmentation.model)");
  if (smooth_radius_px < -1 || smooth_radius_px > 10 || !(smooth_range_mm > 0))
    throw Error(context +
                ": smooth_radius_px must be -1 (auto) or in 0..10 and smooth_range_mm > 0");
}

namespace {
std::vector<Segment> segments_from_mask_working(const cv::Mat& depth_mm, const cv::Mat& instance,
                                                const CameraConfig& camera,
                                                const SegmenterConfig& cfg, Smoothing* applied);

/// segment_depth at the working size (depth_mm is already that small).
std::vector<Segment> segment_working(const cv::Mat& depth_mm, const CameraConfig& camera,
                                     const SegmenterConfig& cfg, Smoothing* applied) {
  cv::Mat depth = smoothed(depth_mm, cfg, applied);
  if (cfg.hole_rim_mm > 0)
    fill_planar_holes(depth, camera.intrinsics, cfg.hole_rim_mm,
                      static_cast<int>(cfg.max_hole_fraction * static_cast<double>(depth.total())));
  const cv::Mat points = depth_to_points(depth, camera.intrinsics);
  const cv::Mat inside = inside_workspace(points, camera, cfg.workspace);
  if (cfg.backend == SegmenterBackend::kLccp || cfg.backend == SegmenterBackend::kLearned) {
    // The objects from LCCP or the network, their faces as for an external mask.
    if (cfg.backend == SegmenterBackend::kLearned && !cfg.learned)
      throw Error("segmentation: backend learned has no model loaded (segmentation.model)");
    const cv::Mat instance = cfg.backend == SegmenterBackend::kLccp
                                 ? lccp_instances(points, inside, cfg)
                                 : cfg.learned->instances(depth_mm, camera.intrinsics,
                                                          cfg.learned_grouping, "segmentation");
    std::vector<Segment> segments =
        segments_from_mask_working(depth_mm, instance, camera, cfg, nullptr);
    if (cfg.backend == SegmenterBackend::kLearned)
      for (Segment& seg : segments) {
        // The network labels pixels without a return too (edge dropouts, labels, shadows):
        // its mask is the object's, as the rules' fills make theirs.
        seg.mask = instance == seg.id + 1;
        seg.area = cv::countNonZero(seg.mask);
      }
    segments.erase(
        std::remove_if(segments.begin(), segments.end(),
                       [&](const Segment& seg) { return seg.area < cfg.min_segment_pixels; }),
        segments.end());
    order_left_to_right(segments);
    split_by_box_sizes(segments, points, camera, cfg.box_sizes, cfg.box_size_tolerance_mm / 1000.0,
                       cfg.min_segment_pixels);
    return segments;
  }
  cv::Mat label = grow_faces(depth, points, inside, cfg);
  split_nonplanar_faces(label, points, cfg);
  const int count = max_label(label);
  std::vector<Face> faces = faces_of(label, points, count);
  std::vector<int> host =
      small_face_hosts(label, faces, points, cfg.min_face_pixels, 2 * cfg.planarity_mm / 1000.0);
  const FaceGroups groups = group_faces(label, faces, host, points, cfg);
  const std::vector<int>& group = groups.group;
  // Each pixel's object; pixels left without a face (creases, split leftovers) join the
  // neighbouring object nearest in 3-D.
  cv::Mat object(label.size(), CV_32SC1, cv::Scalar(-1));
  for (int v = 0; v < label.rows; ++v)
    for (int u = 0; u < label.cols; ++u)
      if (label.at<int>(v, u) >= 0) object.at<int>(v, u) = group[label.at<int>(v, u)];
  fill_unlabelled(object, points, inside, cfg.adjacency_mm / 1000.0, 3);
  if (cfg.recover_mm > 0) {
    Workspace outer = cfg.workspace;
    const double r = cfg.recover_mm / 1000.0;
    outer.min = outer.min - Vec3{r, r, r}, outer.max = outer.max + Vec3{r, r, r};
    const cv::Mat band = inside_workspace(points, camera, outer) & (inside == 0);
    recover_band(label, object, faces, host, points, band, camera_pose(camera), cfg.workspace,
                 cfg.planarity_mm / 1000.0, cfg.adjacency_mm / 1000.0, 16);
  }
  if (cfg.fill_no_return_px > 0) fill_no_return(object, points, cfg.fill_no_return_px);
  std::vector<Segment> segments =
      build_segments(faces, host, group, object, groups.count, points, camera, cfg);
  join_across_bands(segments, points, cfg);
  split_by_box_sizes(segments, points, camera, cfg.box_sizes, cfg.box_size_tolerance_mm / 1000.0,
                     cfg.min_segment_pixels);
  return segments;
}
}  // namespace

std::vector<Segment> segment_depth(const cv::Mat& depth_mm, const CameraConfig& camera,
                                   const SegmenterConfig& cfg, const std::string& what,
                                   Smoothing* applied) {
  cfg.validate("segmentation");
  check_depth(depth_mm, camera.intrinsics, what);
  const int k = working_factor(depth_mm.size(), camera.intrinsics, cfg);
  std::vector<Segment> segments;
  if (k == 1) {
    segments = segment_working(depth_mm, camera, at_working_focal(cfg, camera.intrinsics), applied);
  } else {
    const cv::Mat small = decimate_depth(depth_mm, k);
    if (cv::countNonZero(small) == 0) throw Error(what + ": depth image has too few valid pixels");
    CameraConfig working = camera;
    working.intrinsics = decimated(camera.intrinsics, k, small.size());
    segments = segment_working(small, working, at_working_focal(cfg, working.intrinsics), applied);
    if (applied) applied->scale_factor = k;
    upscale_segments(segments, small, depth_mm, k, std::max(cfg.adjacency_mm, 2 * cfg.jump_mm));
  }
  if ((cfg.shadow_fill_px > 0 && cfg.projector != ProjectorSide::kNone) ||
      cfg.fill_enclosed_holes) {
    const int max_hole =  // depth_mm is 16-bit (check_depth)
        cfg.fill_enclosed_holes
            ? static_cast<int>(cfg.max_hole_fraction * static_cast<double>(depth_mm.total()))
            : 0;
    fill_shadows_and_holes(segments, depth_mm, cfg.projector, cfg.shadow_fill_px, max_hole,
                           cfg.jump_mm);
  }
  drop_shelf_remnants(segments, depth_mm, camera, cfg.workspace, cfg.shelf_remnant_mm / 1000.0);
  // Segments rebuilt from a refined map (faces, fronts), their masks kept whole.
  const auto rebuild = [&](const cv::Mat& instance) {
    SegmenterConfig plain = cfg;
    plain.learned_boundaries = false;
    plain.seam_mm = 0;
    segments = segments_from_mask(depth_mm, instance, camera, plain, what);
    for (Segment& seg : segments) {
      seg.mask = instance == seg.id + 1;
      seg.area = cv::countNonZero(seg.mask);
    }
    order_left_to_right(segments);
  };
  if (cfg.seam_mm > 0) {
    const cv::Mat instance = cut_along_seams(segments, depth_mm, camera.intrinsics, cfg);
    if (!instance.empty()) rebuild(instance);
  }
  if (cfg.learned_boundaries && cfg.backend != SegmenterBackend::kLearned) {
    const LearnedOutputs out = cfg.learned->predict(depth_mm, camera.intrinsics, what);
    const cv::Mat instance =
        refine_by_learned_boundaries(segments, out, depth_mm, camera.intrinsics, cfg);
    if (!instance.empty()) rebuild(instance);
  }
  return segments;
}

namespace {
/// segments_from_mask at the working size.
std::vector<Segment> segments_from_mask_working(const cv::Mat& depth_mm, const cv::Mat& instance,
                                                const CameraConfig& camera,
                                                const SegmenterConfig& cfg, Smoothing* applied) {
  const cv::Mat depth = smoothed(depth_mm, cfg, applied);
  const cv::Mat points = depth_to_points(depth, camera.intrinsics);
  const cv::Mat inside = inside_workspace(points, camera, cfg.workspace);
  const cv::Mat label = grow_faces(depth, points, inside, cfg);
  // Each object of the mask is a segment (id = value - 1); its faces are its intersections
  // with the grown faces (or the whole object when none is big enough).
  const int count = max_label(label);
  const CameraPose pose = camera_pose(camera);
  std::vector<Segment> out;
  for (int k = 1; k < 255; ++k) {
    const cv::Mat obj = (instance == k) & (depth_mm > 0);
    const int area = cv::countNonZero(obj);
    if (area == 0) continue;
    Segment s;
    s.id = k - 1;
    s.area = area;
    s.mask = obj;
    for (int f = 0; f < count; ++f) {
      Face face;
      face.mask = obj & (label == f);
      face.pixels = cv::countNonZero(face.mask);
      if (face.pixels >= cfg.min_cluster &&
          fit_plane(points, face.mask, face.centroid, face.normal))
        s.faces.push_back(face);
    }
    if (s.faces.empty()) {
      Face face;
      face.mask = obj;
      face.pixels = area;
      if (!fit_plane(points, obj, face.centroid, face.normal)) continue;
      s.faces.push_back(face);
    }
    s.front_face = front_face_of(s.faces, pose);
    Vec3 sum;
    int n = 0;
    for (const Face& f : s.faces) sum = sum + f.centroid * f.pixels, n += f.pixels;
    s.centroid = sum * (1.0 / n);
    s.front_normal = s.faces[s.front_face].normal;
    out.push_back(std::move(s));
  }
  return out;
}
}  // namespace

std::vector<Segment> segments_from_mask(const cv::Mat& depth_mm, const cv::Mat& instance,
                                        const CameraConfig& camera, const SegmenterConfig& cfg,
                                        const std::string& what, Smoothing* applied) {
  cfg.validate("segmentation");
  check_depth(depth_mm, camera.intrinsics, what);
  if (instance.empty() || instance.type() != CV_8UC1)
    throw Error(what + ": instance mask must be an 8-bit single-channel image");
  if (instance.size() != depth_mm.size())
    throw Error(what + ": instance mask size differs from the depth image");
  const int k = working_factor(depth_mm.size(), camera.intrinsics, cfg);
  if (k == 1)
    return segments_from_mask_working(depth_mm, instance, camera,
                                      at_working_focal(cfg, camera.intrinsics), applied);
  // Faces are found at the working size; each segment's mask is the input mask's, exactly.
  const cv::Mat small = decimate_depth(depth_mm, k);
  cv::Mat small_instance(small.size(), CV_8UC1);
  for (int v = 0; v < small.rows; ++v)
    for (int u = 0; u < small.cols; ++u)
      small_instance.at<std::uint8_t>(v, u) =
          instance.at<std::uint8_t>(v * k + k / 2, u * k + k / 2);
  CameraConfig working = camera;
  working.intrinsics = decimated(camera.intrinsics, k, small.size());
  std::vector<Segment> segments = segments_from_mask_working(
      small, small_instance, working, at_working_focal(cfg, working.intrinsics), applied);
  if (applied) applied->scale_factor = k;
  upscale_segments(segments, small, depth_mm, k, std::max(cfg.adjacency_mm, 2 * cfg.jump_mm));
  for (Segment& seg : segments) {
    const cv::Mat exact = (instance == seg.id + 1) & (depth_mm > 0);
    for (Face& f : seg.faces) {
      f.mask &= exact;
      f.pixels = cv::countNonZero(f.mask);
    }
    seg.mask = exact;
    seg.area = cv::countNonZero(exact);
  }
  return segments;
}

cv::Mat segments_preview(const cv::Mat& depth_mm, const std::vector<Segment>& segments) {
  cv::Mat grey = depth_to_grey(depth_mm), out;
  cv::cvtColor(grey, out, cv::COLOR_GRAY2BGR);
  for (const auto& s : segments) {
    const cv::Scalar colour((s.id * 97 + 40) % 256, (s.id * 57 + 160) % 256,
                            (s.id * 151 + 90) % 256);
    cv::Mat tint(out.size(), CV_8UC3, colour), blended;
    cv::addWeighted(out, 0.35, tint, 0.65, 0, blended);
    blended.copyTo(out, s.mask);
    const cv::Moments m = cv::moments(s.mask, true);
    if (m.m00 > 0)
      cv::putText(out, std::to_string(s.id), {int(m.m10 / m.m00) - 4, int(m.m01 / m.m00) + 4},
                  cv::FONT_HERSHEY_SIMPLEX, 0.4, {255, 255, 255}, 1, cv::LINE_AA);
  }
  return out;
}

}  // namespace shelfpick::perception
