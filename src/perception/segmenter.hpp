// Segmentation of a depth image into objects: depth -> point cloud -> workspace crop (removes
// the shelf's planes) -> PCL region growing on normals -> faces merged into boxes -> masks.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "camera/camera.hpp"
#include "common/geometry.hpp"
#include "scene/shelf.hpp"

namespace shelfpick::perception {

class LearnedSegmenter;

/// The learned backend's grouping of the network's outputs (learned.hpp has the steps).
struct LearnedGrouping {
  int min_seed_px = 8;           ///< smaller seed components are not seeds
  double merge_m = 0.015;        ///< seeds whose centres are this close are one object
  double split_m = 0.04;         ///< an object voting for two centres this far apart is two ...
  double split_fraction = 0.25;  ///< ... when each has this fraction of its votes
};

/// Axis-aligned box in the shelf frame, m.
struct Workspace {
  Vec3 min{-0.15, -0.05, 0.0}, max{0.15, 0.3, 0.5};
  bool contains(const Vec3& p) const {
    return p.x >= min.x && p.x <= max.x && p.y >= min.y && p.y <= max.y && p.z >= min.z &&
           p.z <= max.z;
  }
};

/// The shelf's interior shrunk by `margin` on the floor, sides and top and by `back_margin` at
/// the back wall (seen head-on, so depth noise moves its points the most), open at the front
/// (down to `front` m in front of it): points outside are the shelf or the room.
Workspace shelf_workspace(const Shelf& shelf, double margin = 0.004, double front = 0.05,
                          double back_margin = 0.012);

enum class ProjectorSide { kNone, kLeft, kRight, kAbove, kBelow };
/// "none", "left", "right", "above", "below"; throws Error naming `what` otherwise.
ProjectorSide parse_projector_side(const std::string& text, const std::string& what);
const char* projector_side_name(ProjectorSide side);

/// Which segmentation runs: PCL region growing and the face joins (faces.cpp, joins.cpp), PCL
/// supervoxels + LCCP (lccp.cpp), or the learned depth-only network (learned.hpp).
enum class SegmenterBackend { kRegionGrowing, kLccp, kLearned };
/// "region-growing", "lccp", "learned"; throws Error naming `what` otherwise.
SegmenterBackend parse_segmenter_backend(const std::string& text, const std::string& what);
const char* segmenter_backend_name(SegmenterBackend backend);

struct SegmenterConfig {
  Workspace workspace = shelf_workspace(Shelf{});
  /// The default, region growing, won issue 18's comparison (docs/planner.md, "Segmentation
  /// backends").
  SegmenterBackend backend = SegmenterBackend::kRegionGrowing;
  /// LCCP only: supervoxel voxel and seed sizes (mm, in 3-D at any depth) and the concavity
  /// tolerance (degrees: an edge this much concave still joins).
  double lccp_voxel_mm = 4, lccp_seed_mm = 20, lccp_concavity_deg = 10;
  /// Learned only: the loaded network (settings "model": its file, default the shipped
  /// models/segmenter) and its grouping.
  std::shared_ptr<const LearnedSegmenter> learned;
  LearnedGrouping learned_grouping;
  /// Depth smoothing window radius: 0 = off, -1 = from the image's measured depth noise
  /// (`auto_smooth_radius`, averaging neighbours within 2.5 times the noise; plan uses 3 for 8-bit
  /// input) ...
  int smooth_radius_px = -1;
  double smooth_range_mm = 5.0;  ///< ... with a radius set, averaging only neighbours this close
  double smoothness_deg = 5.0;   ///< region growing: max. angle between neighbouring normals
  double curvature = 0.05;       ///< region growing: max. curvature of a seed point
  int neighbours = 16;           ///< region growing: k nearest neighbours
  int min_cluster = 30;          ///< region growing: min. points of a face
  double jump_mm = 4.0;          ///< depth step between neighbouring pixels that separates surfaces
  int min_face_pixels = 150;     ///< smaller faces (slivers along edges) join a neighbour
  double adjacency_mm = 15.0;    ///< neighbouring pixels closer than this in 3-D touch
  int max_gap_px = 3;            ///< faces touch across at most this many unlabelled pixels
  double box_edge_tolerance_deg = 8;  ///< faces of one box meet at a convex 90 +- this degree edge
  double coplanar_mm = 1.5;           ///< faces this close to each other's plane are one plane
  double planarity_mm = 2.0;  ///< a face lies on another's plane within this (joins, strips)
  /// Faces with a larger RMS plane residual are split into planes (RANSAC, inliers within
  /// this): two stacked boxes whose flush fronts differ by a few degrees of yaw grow as one.
  double split_rms_mm = 1.5;
  int min_segment_pixels = 150;  ///< smaller segments are dropped
  /// Two segments whose front faces lie on one plane are one box seen through a dark band
  /// without returns (bands.cpp) when what lies between them is at least this fraction of their
  /// pixels (a band across the box, not a seam or a gap between two), at least 90 % no return
  /// and the rest on that plane (a few returns at least: the band's speckles), and the two fill
  /// a rectangle. Measured (issue 40): the real photos' two bands are 0.64 and 0.71 of their
  /// box's returns, the false joins it made on the simulator's renders at 0.05 were 0.12-0.27.
  /// 0 = off.
  double band_join_fraction = 0.3;
  /// The workspace crop also cuts each box's strip within the margins (the bottom of a box on
  /// the floor, the back of a top face at the back wall): pixels up to this far outside the
  /// workspace that continue a face's plane outward (within planarity_mm) are given back to
  /// it. Keep it below the workspace's margins (4 mm), so that the shelf itself (and the line
  /// where a box meets it, which lies on both) is never reached. 0 = off.
  double recover_mm = 3.0;
  /// Pixels without a return (a sensor's dropouts, e.g. along depth edges) up to this far from
  /// an object's pixels, and nearer to them than to any other return, join that object. Kept
  /// short of a band's middle so that a dropout band between a box and the shelf stays the
  /// shelf's on its side. 0 = off.
  double fill_no_return_px = 1.5;
  /// Working resolution: an image wider or higher than this is segmented at 1/k of its size
  /// (k the smallest whole factor that fits; each k x k block's median depth), its masks
  /// returned at the input's size. 0 = no bound. The pixel counts above apply at the working
  /// size.
  int max_width_px = 640, max_height_px = 512;
  /// ... and a camera with a longer focal length is scaled down to about this one (k = the
  /// nearest whole ratio; 0 = off). -1 = auto: 380 (the simulator's camera) for 16-bit and float
  /// depth; off for 8-bit depth (`settings_for_8bit`), which is smoothed at the working size:
  /// at 1/5 of a real 1280 x 1024 photo (fx 2000) the 2-6 px seams between flush boxes vanish,
  /// and at 1/2 (the 640 x 512 bound) 35 instead of 24 of the real development set's 56 boxes
  /// are one segment; 16-bit renders at 1/2 of 1280 x 1024 (fx 1100) fall apart instead (46
  /// instead of 61 of 62 objects one segment: docs/segmenter.md, issue 40).
  double working_focal_px = -1;
  /// The pixel-count settings (min_cluster, min_face_pixels, min_segment_pixels) are stated for
  /// this focal length at the working size, the simulator's camera (380 px, a 37-degree view of
  /// 256 px), on which they were tuned: at a longer working focal length f they are scaled by
  /// (f / counts_focal_px)^2, so that a box's face needs the same area in mm^2 at any
  /// resolution. 0 = as given.
  double counts_focal_px = 380;
  /// Holes without a return inside one surface (a dark printed label) are filled with that
  /// surface's plane before region growing, so they do not split a face: a hole whose rim lies
  /// on one plane within this (mm), of at most max_hole_fraction of the image, not touching its
  /// border. A shadow or a gap between two surfaces has a rim off any one plane and stays.
  /// 0 = off (the default until it is measured on the real-like photos: issue 18; 3 is the
  /// value tried so far).
  double hole_rim_mm = 0;
  double max_hole_fraction = 0.05;
  /// Last, at the input's size: a structured-light sensor's projector shadows (no return on a
  /// farther surface beside a nearer one's edge, on the side away from the projector) up to
  /// shadow_fill_px input pixels wide join the farther surface's segment. `projector`: where
  /// the projector sits as the camera looks (kNone = off, the default: a time-of-flight or
  /// simulated camera has no such shadows; issue 18's sensor: right).
  ProjectorSide projector = ProjectorSide::kNone;
  int shadow_fill_px = 48;
  /// ... and no-return patches enclosed by one segment (90 % of their rim; a dark label), up to
  /// max_hole_fraction of the image, join it (masks cover the whole object as seen).
  bool fill_enclosed_holes = true;
  /// The boxes' sizes (m, any order of the three extents) where the object set is known
  /// (`plan --objects`): if they are all one size, a segment whose front is exactly 2 or 3
  /// flush boxes wide and one box high, within box_size_tolerance_mm, is split into boxes.
  /// Empty = unknown (no splits); mixed sizes: no splits either (sizes.cpp).
  std::vector<Vec3> box_sizes;
  double box_size_tolerance_mm = 6;
  /// Region growing and LCCP: the learned segmenter's boundary map (`learned`, the model of
  /// settings "model") as a second opinion with a box-shape prior (boundaries.cpp): a segment
  /// is cut along pixels whose predicted boundary probability exceeds boundary_cut into parts
  /// that are each box-like (each fills at least box_fill of its minimum-area rectangle and
  /// has min_segment_pixels); two touching segments whose shared border's mean boundary
  /// probability is below boundary_join, whose fronts face the same way within 10 degrees and
  /// whose union is box-like, are one (0 = no joins). Off by default.
  bool learned_boundaries = false;
  /// A segment whose front is parallel to a shelf panel (a side wall, the top, the back)
  /// within 20 degrees with 80 % of its returns within this many mm (the back: half) inside the
  /// workspace's face there
  /// is a piece of the panel, not an object (drop_shelf_remnants). 0 = off.
  double shelf_remnant_mm = 15;
  double boundary_cut = 0.5, boundary_join = 0, box_fill = 0.75;
  /// Straight seams, at the input's size (seams.cpp): a segment is cut along a line parallel
  /// to an axis of its minimum-area rectangle (within 3 degrees) where at least seam_fraction
  /// of the line's pixels (half of it through a concave corner of the outline) show a break:
  /// the pixel seam_mm or more farther than the mean of its two sides 3-6 px away, two flat
  /// sides 4-8 px away seam_mm or more apart, or a run of at most 6 px without returns between
  /// returns of the segment; or along a line through two concave corners of the outline (3 mm
  /// deep). Only when both sides are box-like (box_fill of their rectangle) and at least
  /// seam_min_width_mm wide and long. Flush boxes side by side, stacked, or leaning at one
  /// tilt. 0 = off (the default: on the real photos' held-out folds it wins one and loses one,
  /// docs/segmenter.md).
  double seam_mm = 0;
  double seam_fraction = 0.6, seam_min_width_mm = 12;
  int threads = 0;  ///< workers for the neighbour search and normals (0 = all cores)
  void validate(const std::string& context) const;
};

/// One face of a segment (a plane fitted to its points).
struct Face {
  Vec3 centroid;  ///< camera frame, m
  Vec3 normal;    ///< camera frame, unit, pointing toward the camera
  int pixels = 0;
  cv::Mat mask;  ///< CV_8UC1 0/255
};

struct Segment {
  int id = 0;
  int area = 0;       ///< pixels
  Vec3 centroid;      ///< camera frame, m (mean of its points)
  Vec3 front_normal;  ///< normal of the face looking out of the shelf, camera frame
  cv::Mat mask;       ///< CV_8UC1 0/255
  std::vector<Face> faces;
  int front_face = 0;  ///< index into faces
};

/// Valid depth pixels (16-bit or float mm) -> points in the camera frame (NaN where there is
/// no return).
cv::Mat depth_to_points(const cv::Mat& depth_mm, const Intrinsics& k);

/// Per-pixel depth noise of a depth image (16-bit mm), mm: the RMS of the second differences
/// of neighbouring valid pixels along rows and columns (on a plane about 0, a pixel's noise
/// enters 6 times its variance), leaving out those above 12 mm (depth steps and creases).
/// 0 when there are no such triples. A noise-free 16-bit render gives about 0.3 (rounding to
/// whole mm).
double estimate_depth_noise_mm(const cv::Mat& depth_mm);

/// The smoothing radius for a measured depth noise: 0 up to 1 mm (noise-free 16-bit depth, and
/// the simulator's `default` noise, 0.75 mm, where smoothing merged more flush neighbours and
/// lost trials: see docs/planner.md); above, the smallest r whose window mean ((2r+1)^2 pixels,
/// noise / (2r+1)) brings the noise to 0.45 mm or below, at most 5.
int auto_smooth_radius(double noise_mm);

/// The smoothing `segment_depth` and `segments_from_mask` apply to a depth image under `config`.
struct Smoothing {
  int scale_factor =
      1;  ///< the image was segmented at 1/scale_factor of its size (see max_width_px)
  double noise_mm = 0;  ///< estimate_depth_noise_mm of the image (at the working size)
  int radius_px = 0;    ///< 0 = none
  double range_mm = 0;  ///< neighbours averaged are within this depth of the pixel
};
Smoothing smoothing_for(const cv::Mat& depth_mm, const SegmenterConfig& config);

/// Edge-preserving smoothing against sensor noise and 8-bit quantisation: each valid pixel
/// becomes the mean of the valid pixels in its (2r+1)^2 window within `range_mm` of it.
/// Returns CV_32FC1 mm (0 = no data).
cv::Mat smooth_depth(const cv::Mat& depth_mm, int radius, double range_mm);

/// Segments of a depth image (16-bit mm, size of the intrinsics). Throws Error(`what`: ...)
/// for a wrong size or type, or an image without any valid depth. `applied`, if given, receives
/// the measured noise and the smoothing used.
std::vector<Segment> segment_depth(const cv::Mat& depth_mm, const CameraConfig& camera,
                                   const SegmenterConfig& config, const std::string& what,
                                   Smoothing* applied = nullptr);

/// Segments from an external instance mask (0 none, k = object k): the same face analysis,
/// without region growing. Mask value k becomes segment id k - 1.
std::vector<Segment> segments_from_mask(const cv::Mat& depth_mm, const cv::Mat& instance,
                                        const CameraConfig& camera, const SegmenterConfig& config,
                                        const std::string& what, Smoothing* applied = nullptr);

}  // namespace shelfpick::perception

namespace shelfpick::perception {
/// Depth in grey with each segment in its own colour and its id at its centre (BGR).
cv::Mat segments_preview(const cv::Mat& depth_mm, const std::vector<Segment>& segments);
}  // namespace shelfpick::perception
