// The stages of segment_depth, in the order it runs them (internal to perception/):
//   resolution.cpp the working resolution: large images are segmented scaled down
//   depth.cpp     smoothing and back-projection to points
//   crop.cpp      the workspace crop: which points are inside the shelf (not its walls)
//   faces.cpp     faces: normals, PCL region growing, planar splits, small faces' hosts
//   joins.cpp     joins: which faces are one box (convex 90-degree edges, flush planes)
//   recovery.cpp  recovery: pixels the crop, creases or dropouts took from an object go back
//   sizes.cpp     known box sizes: a segment n boxes wide is split into n (optional)
//   lccp.cpp      the other backend: PCL supervoxels + LCCP instead of faces and joins
//   segmenter.cpp the pipeline itself, segments from a mask, previews
// Label images are CV_32SC1 (-1 = none); masks CV_8UC1.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "perception/learned.hpp"
#include "perception/segmenter.hpp"

namespace shelfpick::perception::stages {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

inline Vec3 to_vec(const cv::Vec3f& p) { return {p[0], p[1], p[2]}; }

// resolution.cpp
/// The whole factor k by which an image of `size` is scaled down to fit the working bound and
/// to bring its focal length near working_focal_px (1 = segmented as it is).
int working_factor(const cv::Size& size, const Intrinsics& intrinsics, const SegmenterConfig& cfg);
/// `cfg` with its pixel-count settings scaled to a working focal length (counts_focal_px).
SegmenterConfig at_working_focal(const SegmenterConfig& cfg, const Intrinsics& working);
/// Depth at 1/k of its size: each k x k block's median valid depth (0 where fewer than half of
/// its pixels have a return).
cv::Mat decimate_depth(const cv::Mat& depth_mm, int k);
/// The intrinsics of such a decimated image of size `small`.
Intrinsics decimated(const Intrinsics& full, int k, const cv::Size& small);
/// Segments found on the decimated depth, brought to the input's pixels: a pixel takes its
/// block's segment, or a neighbouring block's whose depth is nearer to its own (within
/// `same_surface_mm`; none if no block is).
void upscale_segments(std::vector<Segment>& segments, const cv::Mat& small_depth,
                      const cv::Mat& full_depth, int k, double same_surface_mm);

// depth.cpp
/// Throws Error(`what`: ...) unless `depth` is 16-bit, of the intrinsics' size, not all 0.
void check_depth(const cv::Mat& depth, const Intrinsics& k, const std::string& what);
/// The depth the segmenter works on: smoothed as `cfg` says (reported in `applied` if given).
cv::Mat smoothed(const cv::Mat& depth_mm, const SegmenterConfig& cfg, Smoothing* applied);

// crop.cpp
/// 1 where a point lies inside the workspace box (shelf frame), else 0.
cv::Mat inside_workspace(const cv::Mat& points, const CameraConfig& camera, const Workspace& ws);
/// Segments that are a piece of a shelf panel the crop left (an estimated pose a little off, a
/// far wall's returns at the 8-bit range's end): the front face parallel to a side wall, the
/// top or the back within 20 degrees and 80 % of the returns within `tol_m` (the back: half
/// of it) inside that face of the workspace. Removed; returns how many.
int drop_shelf_remnants(std::vector<Segment>& segments, const cv::Mat& depth_mm,
                        const CameraConfig& camera, const Workspace& ws, double tol_m);

// faces.cpp
/// Least-squares plane of the points under `mask`: centroid and unit normal toward the camera.
bool fit_plane(const cv::Mat& points, const cv::Mat& mask, Vec3& centroid, Vec3& normal);
/// Root-mean-square distance of the points under `mask` from a plane.
double plane_rms(const cv::Mat& points, const cv::Mat& mask, const Vec3& centroid,
                 const Vec3& normal);
int max_label(const cv::Mat& label);
/// Mean of the finite points under `mask` (left as it is when there are none); returns how many.
int mean_point(const cv::Mat& points, const cv::Mat& mask, Vec3& mean);
/// The q-quantile (0..1) of `values` (0 when empty).
double percentile(std::vector<double> values, double q);
/// Segments ordered left to right (by centroid x, then y) and numbered 0.. in that order.
void order_left_to_right(std::vector<Segment>& segments);
/// Region growing: face labels of the in-workspace pixels.
cv::Mat grow_faces(const cv::Mat& depth, const cv::Mat& points, const cv::Mat& inside,
                   const SegmenterConfig& cfg);
/// Faces that are not planar are split into planes (RANSAC).
void split_nonplanar_faces(cv::Mat& label, const cv::Mat& points, const SegmenterConfig& cfg);
/// One Face per label 0..count-1 (pixels 0 where no plane fits).
std::vector<Face> faces_of(const cv::Mat& label, const cv::Mat& points, int count);
/// host[f]: the big neighbouring face small face f joins (f itself otherwise).
std::vector<int> small_face_hosts(const cv::Mat& label, const std::vector<Face>& faces,
                                  const cv::Mat& points, int min_pixels, double tolerance);
/// The face looking out of the shelf (normal closest to the shelf's -y).
int front_face_of(const std::vector<Face>& faces, const CameraPose& pose);

// joins.cpp
/// Faces grouped into objects.
struct FaceGroups {
  std::vector<int> group;  ///< per face (after splits: faces may have been added)
  int count = 0;
};
/// Joins faces into boxes. May split a face shared by two boxes (adds faces, edits `label`).
FaceGroups group_faces(cv::Mat& label, std::vector<Face>& faces, std::vector<int>& host,
                       const cv::Mat& points, const SegmenterConfig& cfg);

// recovery.cpp
/// Unlabelled in-workspace pixels join the neighbouring label nearest in 3-D (within
/// `adjacency` m), up to `passes` pixels deep.
void fill_unlabelled(cv::Mat& label, const cv::Mat& points, const cv::Mat& inside, double adjacency,
                     int passes = 6);
/// Holes without a return inside one surface (a dark printed label, a shiny patch): each
/// component of no-return pixels not touching the image's border, of at most `max_pixels`,
/// whose rim (the returns around it) lies on one plane within `tol_mm`, gets that plane's depth
/// (float mm, in place); a gap between two surfaces (a shadow, a depth edge) has a rim off any
/// one plane and stays. Returns the pixels filled.
int fill_planar_holes(cv::Mat& depth, const Intrinsics& k, double tol_mm, int max_pixels);
/// At the input's size, after everything else: pixels without a return that belong to an
/// object as the camera sees it. A run of them along the projector's baseline, 3 to
/// `max_shadow_px` long, on the far side of a nearer surface's edge (ends more than `jump_mm`
/// apart, beyond the far surface's own slant) is the projector's shadow on the farther surface
/// and joins its segment, if any; a component of them not at the border, of at most
/// `max_hole_px`, whose rim is at least 90 % one segment's is a dark patch on it (a label) and
/// joins it. 0 / kNone = that part off. Returns the pixels added.
int fill_shadows_and_holes(std::vector<Segment>& segments, const cv::Mat& depth_mm,
                           ProjectorSide projector, int max_shadow_px, int max_hole_px,
                           double jump_mm);
/// Pixels without a return near an object (and nearer to it than to any other return) join it.
void fill_no_return(cv::Mat& object, const cv::Mat& points, double max_px);
/// Pixels just outside the workspace that continue a face's plane outward join its object.
void recover_band(cv::Mat& label, cv::Mat& object, std::vector<Face>& faces,
                  const std::vector<int>& host, const cv::Mat& points, const cv::Mat& band,
                  const CameraPose& pose, const Workspace& ws, double plane_tol, double adjacency,
                  int passes);

// bands.cpp
/// Segments that are one box seen through a band without returns are joined
/// (SegmenterConfig::band_join_fraction). Returns the joins made.
int join_across_bands(std::vector<Segment>& segments, const cv::Mat& points,
                      const SegmenterConfig& cfg);

// boundaries.cpp
/// The share of their minimum-area rectangle the pixels `px` fill (0 when under 3): the
/// box-shape prior's test of a part (boundaries, seams).
double rectangle_fill(const std::vector<cv::Point>& px);
/// Pixels of `region` without a label (-1, CV_32SC1) take the label of the nearest labelled
/// pixel of it (breadth first, 4-connected; the learned grouping's last step too).
void spread_labels(cv::Mat& label, const cv::Mat& region);
/// The learned boundary map with the box-shape prior (SegmenterConfig::learned_boundaries) on
/// the segments of `depth_mm` (input size): cuts and joins. Returns the refined instance map
/// (CV_8UC1, 0 none, k = segment k - 1 of the new numbering), or an empty Mat when nothing
/// changed.
cv::Mat refine_by_learned_boundaries(const std::vector<Segment>& segments,
                                     const LearnedOutputs& out, const cv::Mat& depth_mm,
                                     const Intrinsics& k, const SegmenterConfig& cfg);

// seams.cpp
/// Cuts along straight seams (SegmenterConfig::seam_mm) in the segments of `depth_mm` (input
/// size). Returns the instance map (CV_8UC1, 0 none, k = segment k - 1 of the new numbering), or
/// an empty Mat when nothing was cut.
cv::Mat cut_along_seams(const std::vector<Segment>& segments, const cv::Mat& depth_mm,
                        const Intrinsics& k, const SegmenterConfig& cfg);

// sizes.cpp
/// Segments whose front face is n = 2 or 3 boxes of `sizes` wide (within `tolerance` m) and one
/// box high, where no single box that high is that wide, are split into n equal parts across
/// the shelf (each at least `min_pixels`). Returns the segments split.
int split_by_box_sizes(std::vector<Segment>& segments, const cv::Mat& points,
                       const CameraConfig& camera, const std::vector<Vec3>& sizes, double tolerance,
                       int min_pixels);

// lccp.cpp
/// Objects of the in-workspace points by supervoxels + LCCP: CV_8UC1 instance values 1..254
/// (largest first), 0 = none.
cv::Mat lccp_instances(const cv::Mat& points, const cv::Mat& inside, const SegmenterConfig& cfg);

}  // namespace shelfpick::perception::stages
