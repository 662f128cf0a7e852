#include "perception/segmenter.hpp"

#include <pcl/ModelCoefficients.h>
#include <pcl/console/print.h>
#include <pcl/features/normal_3d.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/region_growing.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <set>
#include <thread>

#include "common/error.hpp"
#include "dataset/labels.hpp"

namespace shelfpick::perception {

namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

void check_depth(const cv::Mat& depth, const Intrinsics& k, const std::string& what) {
  if (depth.empty() || depth.type() != CV_16UC1)
    throw Error(what + ": depth must be a 16-bit single-channel image (mm)");
  if (depth.cols != k.width || depth.rows != k.height)
    throw Error(what + ": image is " + std::to_string(depth.cols) + " x " +
                std::to_string(depth.rows) + " but the intrinsics say " + std::to_string(k.width) +
                " x " + std::to_string(k.height));
  if (cv::countNonZero(depth) == 0) throw Error(what + ": depth image has no valid pixel (all 0)");
}

Vec3 to_vec(const cv::Vec3f& p) { return {p[0], p[1], p[2]}; }

/// Least-squares plane of the points under `mask`: centroid and unit normal toward the camera.
bool fit_plane(const cv::Mat& points, const cv::Mat& mask, Vec3& centroid, Vec3& normal) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
  int n = 0;
  for (int v = 0; v < mask.rows; ++v)
    for (int u = 0; u < mask.cols; ++u) {
      if (!mask.at<std::uint8_t>(v, u)) continue;
      const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
      if (!std::isfinite(p[2])) continue;
      const Eigen::Vector3d q(p[0], p[1], p[2]);
      sum += q, outer += q * q.transpose(), ++n;
    }
  if (n < 3) return false;
  const Eigen::Vector3d mean = sum / n;
  const Eigen::Matrix3d cov = outer / n - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d nrm = eig.eigenvectors().col(0);
  if (nrm.dot(-mean) < 0) nrm = -nrm;  // toward the camera (at the origin)
  centroid = {mean.x(), mean.y(), mean.z()};
  normal = Vec3{nrm.x(), nrm.y(), nrm.z()};
  return true;
}

/// Root-mean-square distance of the points under `mask` from a plane.
double plane_rms(const cv::Mat& points, const cv::Mat& mask, const Vec3& centroid,
                 const Vec3& normal) {
  double sum = 0;
  int n = 0;
  for (int v = 0; v < mask.rows; ++v)
    for (int u = 0; u < mask.cols; ++u) {
      if (!mask.at<std::uint8_t>(v, u)) continue;
      const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
      if (!std::isfinite(p[2])) continue;
      const double d = (to_vec(p) - centroid).dot(normal);
      sum += d * d, ++n;
    }
  return n ? std::sqrt(sum / n) : 0.0;
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int i) { return parent[i] == i ? i : parent[i] = find(parent[i]); }
  void join(int a, int b) { parent[find(a)] = find(b); }
};

/// Unlabelled in-workspace pixels (steps, creases, small clusters) join the neighbouring label
/// whose point is nearest in 3-D, if within `adjacency` m, up to `passes` pixels deep.
void fill_unlabelled(cv::Mat& label, const cv::Mat& points, const cv::Mat& inside, double adjacency,
                     int passes = 6) {
  const int h = label.rows, w = label.cols;
  auto dist = [&](int v0, int u0, int v1, int u1) {
    const cv::Vec3f d = points.at<cv::Vec3f>(v0, u0) - points.at<cv::Vec3f>(v1, u1);
    return std::sqrt(double(d.dot(d)));
  };
  for (int pass = 0; pass < passes; ++pass) {
    cv::Mat next = label.clone();
    bool changed = false;
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        if (label.at<int>(v, u) >= 0 || !inside.at<std::uint8_t>(v, u)) continue;
        int best = -1;
        double best_d = adjacency;
        const int nb[4][2] = {{0, 1}, {0, -1}, {1, 0}, {-1, 0}};
        for (const auto& o : nb) {
          const int vv = v + o[0], uu = u + o[1];
          if (vv < 0 || uu < 0 || vv >= h || uu >= w || label.at<int>(vv, uu) < 0) continue;
          const double d = dist(v, u, vv, uu);
          if (d <= best_d) best = label.at<int>(vv, uu), best_d = d;
        }
        if (best >= 0) next.at<int>(v, u) = best, changed = true;
      }
    label = next;
    if (!changed) break;
  }
}

/// Pixels without a return (a sensor's dropouts, which line every depth edge) up to `max_px`
/// from an object's return, and nearer to it than to any other return (the shelf, the room, an
/// unassigned pixel), take the object of the nearest object return: a band of dropouts between
/// two objects is shared out from both sides, and a band between an object and the shelf only
/// on the object's side.
void fill_no_return(cv::Mat& object, const cv::Mat& points, double max_px) {
  cv::Mat no_return(object.size(), CV_8UC1), not_object(object.size(), CV_8UC1),
      not_other(object.size(), CV_8UC1);
  for (int v = 0; v < object.rows; ++v)
    for (int u = 0; u < object.cols; ++u) {
      const bool ret = std::isfinite(points.at<cv::Vec3f>(v, u)[2]);
      const bool obj = ret && object.at<int>(v, u) >= 0;
      no_return.at<std::uint8_t>(v, u) = ret ? 0 : 255;
      not_object.at<std::uint8_t>(v, u) = obj ? 0 : 255;
      not_other.at<std::uint8_t>(v, u) = ret && !obj ? 0 : 255;
    }
  cv::Mat to_object, nearest, to_other;
  cv::distanceTransform(not_object, to_object, nearest, cv::DIST_L2, cv::DIST_MASK_5,
                        cv::DIST_LABEL_PIXEL);
  cv::distanceTransform(not_other, to_other, cv::DIST_L2, cv::DIST_MASK_5);
  std::vector<int> object_of(object.total() + 1, -1);  // label of an object return -> object
  for (int v = 0; v < object.rows; ++v)
    for (int u = 0; u < object.cols; ++u)
      if (!not_object.at<std::uint8_t>(v, u))
        object_of[nearest.at<int>(v, u)] = object.at<int>(v, u);
  for (int v = 0; v < object.rows; ++v)
    for (int u = 0; u < object.cols; ++u) {
      const float d = to_object.at<float>(v, u);
      if (no_return.at<std::uint8_t>(v, u) && d <= max_px && d < to_other.at<float>(v, u))
        object.at<int>(v, u) = object_of[nearest.at<int>(v, u)];
    }
}

/// Region growing makes one face of two boxes' flush faces (say their fronts); that face has
/// box edges to a face of each box (their tops), and the second edge is refused (two parallel
/// faces in one box). Such a face is split between the two boxes: each of its pixels goes to
/// the box whose edge face is nearer in the image; the part for the other box becomes a face
/// of its own. Parts under `min_pixels` are left as they are.
void split_shared_faces(cv::Mat& label, std::vector<Face>& faces, std::vector<int>& host,
                        UnionFind& uf,
                        const std::vector<std::pair<int, std::pair<int, int>>>& accepted,
                        const std::vector<std::pair<int, std::pair<int, int>>>& refused,
                        const cv::Mat& points, double cos_parallel, int min_pixels) {
  std::vector<bool> done(faces.size(), false);
  auto pixels_of = [&](int face) {  // the face and the small faces it hosts
    cv::Mat m = cv::Mat::zeros(label.size(), CV_8UC1);
    for (int v = 0; v < label.rows; ++v)
      for (int u = 0; u < label.cols; ++u) {
        const int l = label.at<int>(v, u);
        if (l >= 0 && host[l] == face) m.at<std::uint8_t>(v, u) = 255;
      }
    return m;
  };
  for (const auto& [length, ab] : refused)
    for (const auto& [shared, other] : {ab, std::pair{ab.second, ab.first}}) {
      if (done[shared] || uf.find(shared) == uf.find(other)) continue;
      // Joined with `shared` by a box edge at most twice as long, parallel to `other`.
      int partner = -1;
      for (const auto& [n_touch, xy] : accepted) {
        const int n = xy.first == shared ? xy.second : xy.second == shared ? xy.first : -1;
        if (n >= 0 && uf.find(n) == uf.find(shared) && n_touch <= 2 * length &&
            faces[n].normal.dot(faces[other].normal) > cos_parallel)
          partner = n;
      }
      if (partner < 0) continue;
      const cv::Mat mine = pixels_of(shared);
      cv::Mat to_other, to_partner;
      cv::distanceTransform(~pixels_of(other), to_other, cv::DIST_L2, 3);
      cv::distanceTransform(~pixels_of(partner), to_partner, cv::DIST_L2, 3);
      // Where `shared` meets each edge face (within 3 pixels), and the direction along both
      // edges (principal axis of those pixels): a pixel goes to the box whose stretch of edge
      // is nearer along that direction, the nearer edge face where both stretches cover it.
      std::vector<cv::Point2f> contact[2];
      for (int v = 0; v < label.rows; ++v)
        for (int u = 0; u < label.cols; ++u)
          if (mine.at<std::uint8_t>(v, u)) {
            if (to_other.at<float>(v, u) <= 3) contact[0].emplace_back(u, v);
            if (to_partner.at<float>(v, u) <= 3) contact[1].emplace_back(u, v);
          }
      if (contact[0].size() < 3 || contact[1].size() < 3) continue;
      std::vector<cv::Point2f> both(contact[0]);
      both.insert(both.end(), contact[1].begin(), contact[1].end());
      cv::PCA pca(cv::Mat(both).reshape(1), cv::noArray(), cv::PCA::DATA_AS_ROW);
      const cv::Point2f axis(pca.eigenvectors.at<float>(0, 0), pca.eigenvectors.at<float>(0, 1));
      float lo[2] = {1e9f, 1e9f}, hi[2] = {-1e9f, -1e9f};
      for (int k = 0; k < 2; ++k)
        for (const cv::Point2f& c : contact[k]) {
          const float t = c.dot(axis);
          lo[k] = std::min(lo[k], t), hi[k] = std::max(hi[k], t);
        }
      cv::Mat moved = cv::Mat::zeros(label.size(), CV_8UC1);
      for (int v = 0; v < label.rows; ++v)
        for (int u = 0; u < label.cols; ++u) {
          if (!mine.at<std::uint8_t>(v, u)) continue;
          const float t = cv::Point2f(u, v).dot(axis);
          const float d0 = std::max({0.f, lo[0] - t, t - hi[0]});
          const float d1 = std::max({0.f, lo[1] - t, t - hi[1]});
          const bool to_o =
              d0 != d1 ? d0 < d1 : to_other.at<float>(v, u) < to_partner.at<float>(v, u);
          if (to_o) moved.at<std::uint8_t>(v, u) = 255;
        }
      const int n_moved = cv::countNonZero(moved);
      if (n_moved < min_pixels || cv::countNonZero(mine) - n_moved < min_pixels) continue;
      Face part;
      part.mask = moved;
      part.pixels = n_moved;
      if (!fit_plane(points, part.mask, part.centroid, part.normal)) continue;
      const int id = static_cast<int>(faces.size());
      label.setTo(id, moved);
      faces[shared].mask &= ~moved;
      faces[shared].pixels = cv::countNonZero(faces[shared].mask);
      fit_plane(points, faces[shared].mask, faces[shared].centroid, faces[shared].normal);
      faces.push_back(std::move(part));
      host.push_back(id);
      uf.parent.push_back(id);
      uf.join(id, other);
      done[shared] = true;
      done.push_back(true);
    }
}

/// Parallel faces each lying on the other's plane, within `tol` m.
bool on_one_plane(const Face& a, const Face& b, double tol) {
  return std::abs((b.centroid - a.centroid).dot(a.normal)) <= tol &&
         std::abs((a.centroid - b.centroid).dot(b.normal)) <= tol;
}

/// Two parallel faces `ia`, `ib` are parts of one plane, cut apart by something in front of it:
/// each lies on the other's plane (within `coplanar` m); along the shortest image line between
/// them no pixel lies behind that plane (beyond `behind` m), so nowhere does the camera see past
/// where the plane would continue; and something hides it: some pixel lies in front, or belongs
/// to a face of another direction (a box's top face cut in two by a box lying across it; not
/// two boxes' coplanar tops with only a crease between them). Pixels without depth count as
/// seeing past.
bool one_plane_behind_occluder(const std::vector<Face>& faces, int ia, int ib,
                               const cv::Mat& face_of, const cv::Mat& points, double coplanar,
                               double behind, double cos_parallel) {
  const Face& a = faces[ia];
  const Face& b = faces[ib];
  if (!on_one_plane(a, b, coplanar)) return false;
  auto outline = [](const cv::Mat& mask) {
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    std::vector<cv::Point> all;
    for (const auto& c : contours) all.insert(all.end(), c.begin(), c.end());
    return all;
  };
  const std::vector<cv::Point> pa = outline(a.mask), pb = outline(b.mask);
  if (pa.empty() || pb.empty()) return false;
  cv::Point from = pa[0], to = pb[0];
  double best = 1e18;
  for (const cv::Point& x : pa)
    for (const cv::Point& y : pb) {
      const cv::Point d = x - y;
      if (d.dot(d) < best) best = d.dot(d), from = x, to = y;
    }
  cv::LineIterator it(face_of, from, to, 8);
  bool in_front = false;
  for (int i = 0; i < it.count; ++i, ++it) {
    const cv::Point q = it.pos();
    const int f = face_of.at<int>(q);
    if (f == ia || f == ib) continue;
    const cv::Vec3f& p = points.at<cv::Vec3f>(q);
    if (!std::isfinite(p[2])) return false;
    const double d = (to_vec(p) - a.centroid).dot(a.normal);
    if (d < -behind) return false;
    in_front |= d > behind || (f >= 0 && faces[f].normal.dot(a.normal) < cos_parallel);
  }
  return in_front;
}

/// Pixels just outside the workspace (`band`) that continue a face's plane outward join that
/// face and its object: grown from face pixels, 4-connected, a pixel per pass, each step
/// within `adjacency` in 3-D, ending within `plane_tol` of the face's plane, and pointing out
/// across the workspace side the pixel is beyond (mostly down for the floor, back for the back
/// wall), so a line of floor or wall that happens to lie on a face's plane is not taken.
void recover_band(cv::Mat& label, cv::Mat& object, std::vector<Face>& faces,
                  const std::vector<int>& host, const cv::Mat& points, const cv::Mat& band,
                  const CameraPose& pose, const Workspace& ws, double plane_tol, double adjacency,
                  int passes) {
  const int h = label.rows, w = label.cols;
  auto outward = [&](const Vec3& p) {  // shelf frame, unit (zero inside the workspace)
    Vec3 o{p.x < ws.min.x   ? -1.0
           : p.x > ws.max.x ? 1.0
                            : 0.0,
           p.y < ws.min.y   ? -1.0
           : p.y > ws.max.y ? 1.0
                            : 0.0,
           p.z < ws.min.z   ? -1.0
           : p.z > ws.max.z ? 1.0
                            : 0.0};
    const double n = o.norm();
    return n > 0 ? o * (1.0 / n) : o;
  };
  for (int pass = 0; pass < passes; ++pass) {
    std::vector<std::array<int, 4>> added;  // v, u, face, object
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        if (!band.at<std::uint8_t>(v, u) || object.at<int>(v, u) >= 0) continue;
        const Vec3 p = to_vec(points.at<cv::Vec3f>(v, u));
        const Vec3 ps = pose.to_shelf(p);
        const Vec3 out = outward(ps);
        const int nb[4][2] = {{0, 1}, {0, -1}, {1, 0}, {-1, 0}};
        double best = plane_tol;
        std::array<int, 4> pick{-1, -1, -1, -1};
        for (const auto& o : nb) {
          const int vv = v + o[0], uu = u + o[1];
          if (vv < 0 || uu < 0 || vv >= h || uu >= w) continue;
          const int l = label.at<int>(vv, uu), obj = object.at<int>(vv, uu);
          if (l < 0 || obj < 0) continue;
          const Vec3 q = to_vec(points.at<cv::Vec3f>(vv, uu));
          const double step = (p - q).norm();
          if (step > adjacency || (ps - pose.to_shelf(q)).dot(out) < 0.7 * step) continue;
          const Face& f = faces[host[l]];
          const double d = std::abs((p - f.centroid).dot(f.normal));
          if (d <= best) best = d, pick = {v, u, l, obj};
        }
        if (pick[0] >= 0) added.push_back(pick);
      }
    if (added.empty()) break;
    for (const auto& [v, u, l, obj] : added) {
      label.at<int>(v, u) = l, object.at<int>(v, u) = obj;
      cv::Mat& mask = faces[host[l]].mask;
      if (!mask.empty()) mask.at<std::uint8_t>(v, u) = 255;
    }
  }
}

/// PCL's region growing, given each point's k nearest neighbours instead of searching them
/// again (the normal estimation already found the same ones).
class RegionGrowingWithNeighbours : public pcl::RegionGrowing<pcl::PointXYZ, pcl::Normal> {
 public:
  explicit RegionGrowingWithNeighbours(std::vector<pcl::Indices> neighbours)
      : neighbours_(std::move(neighbours)) {}

 protected:
  bool prepareForSegmentation() override {
    return !input_->points.empty() && normals_ && input_->size() == normals_->size() &&
           neighbours_.size() == input_->size();
  }
  void findPointNeighbours() override { point_neighbours_ = std::move(neighbours_); }

 private:
  std::vector<pcl::Indices> neighbours_;
};

/// Each point's k nearest neighbours (itself included) and its normal (PCA of them, turned
/// toward the camera) and curvature, as pcl::NormalEstimation computes them; `threads`
/// workers share the k-d tree.
void neighbours_and_normals(const pcl::PointCloud<pcl::PointXYZ>::Ptr& cloud, int k, int threads,
                            std::vector<pcl::Indices>& neighbours,
                            pcl::PointCloud<pcl::Normal>& normals) {
  pcl::search::KdTree<pcl::PointXYZ> tree;
  tree.setInputCloud(cloud);
  const int n = static_cast<int>(cloud->size());
  neighbours.assign(n, {});
  normals.resize(n);
  auto work = [&](int begin, int end) {
    std::vector<float> dist;
    for (int i = begin; i < end; ++i) {
      tree.nearestKSearch(i, k, neighbours[i], dist);
      pcl::Normal& nm = normals[i];
      Eigen::Vector4f plane;
      pcl::computePointNormal(*cloud, neighbours[i], plane, nm.curvature);
      nm.normal_x = plane[0], nm.normal_y = plane[1], nm.normal_z = plane[2];
      pcl::flipNormalTowardsViewpoint((*cloud)[i], 0.f, 0.f, 0.f, nm.normal_x, nm.normal_y,
                                      nm.normal_z);
    }
  };
  const int workers = std::max(1, std::min(threads, n / 1000 + 1));
  std::vector<std::thread> pool;
  for (int t = 1; t < workers; ++t) pool.emplace_back(work, n * t / workers, n * (t + 1) / workers);
  work(0, n / workers);
  for (auto& th : pool) th.join();
}

/// Region growing: face labels (CV_32S, -1 = none) of the in-workspace pixels.
cv::Mat grow_faces(const cv::Mat& depth, const cv::Mat& points, const cv::Mat& inside,
                   const SegmenterConfig& cfg) {
  const int h = depth.rows, w = depth.cols;
  // Pixels at a depth step or crease belong to no face until the end (normals there mix
  // surfaces). On a plane 1/z is affine in (u, v), so its second difference along a row or
  // column is 0; a step of `jump_mm` at depth z changes 1/z by about jump / z^2.
  cv::Mat edge = cv::Mat::zeros(h, w, CV_8UC1);
  auto inv = [&](int v, int u) {
    const float d = depth.at<float>(v, u);
    return d > 0 ? 1000.0 / d : 0.0;
  };
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      if (!inside.at<std::uint8_t>(v, u)) continue;
      const double z = depth.at<float>(v, u) / 1000.0;
      const double limit = cfg.jump_mm / 1000.0 / (z * z);
      bool is_edge = false;
      const int dirs[2][2] = {{0, 1}, {1, 0}};
      for (const auto& o : dirs) {
        const int v0 = v - o[0], u0 = u - o[1], v1 = v + o[0], u1 = u + o[1];
        if (v0 < 0 || u0 < 0 || v1 >= h || u1 >= w) continue;
        const double a0 = inv(v0, u0), a1 = inv(v1, u1);
        if (a0 == 0 || a1 == 0) continue;  // next to missing depth: keep
        if (std::abs(a0 - 2 * inv(v, u) + a1) > limit) is_edge = true;
      }
      if (is_edge) edge.at<std::uint8_t>(v, u) = 1;
    }
  // The usable points as an unorganised cloud; pixel_of maps a point back to its pixel.
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  std::vector<int> pixel_of;
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      if (!inside.at<std::uint8_t>(v, u) || edge.at<std::uint8_t>(v, u)) continue;
      const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
      cloud->push_back(pcl::PointXYZ(p[0], p[1], p[2]));
      pixel_of.push_back(v * w + u);
    }
  cv::Mat label(h, w, CV_32SC1, cv::Scalar(-1));
  if (cloud->size() < static_cast<std::size_t>(cfg.neighbours)) return label;
  pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
  std::vector<pcl::Indices> neighbours;
  const int threads =
      cfg.threads > 0 ? cfg.threads : static_cast<int>(std::thread::hardware_concurrency());
  neighbours_and_normals(cloud, cfg.neighbours, threads, neighbours, *normals);
  RegionGrowingWithNeighbours rg(std::move(neighbours));
  rg.setMinClusterSize(cfg.min_cluster);
  rg.setMaxClusterSize(w * h);
  rg.setNumberOfNeighbours(cfg.neighbours);
  rg.setInputCloud(cloud);
  rg.setInputNormals(normals);
  rg.setSmoothnessThreshold(static_cast<float>(cfg.smoothness_deg * kDeg));
  rg.setCurvatureThreshold(static_cast<float>(cfg.curvature));
  std::vector<pcl::PointIndices> clusters;
  rg.extract(clusters);
  for (std::size_t c = 0; c < clusters.size(); ++c)
    for (int i : clusters[c].indices) {
      const int px = pixel_of[i];
      label.at<int>(px / w, px % w) = static_cast<int>(c);
    }
  fill_unlabelled(label, points, inside, cfg.adjacency_mm / 1000.0);
  return label;
}

int max_label(const cv::Mat& label) {
  double hi = -1;
  cv::minMaxLoc(label, nullptr, &hi);
  return static_cast<int>(hi) + 1;
}

/// Faces that are not planar (region growing can leak round a rounded-off crease) are split
/// into planes by RANSAC, largest first; each plane's connected parts become faces.
void split_nonplanar_faces(cv::Mat& label, const cv::Mat& points, const SegmenterConfig& cfg) {
  const int count = max_label(label);
  int next = count;
  const double tol = cfg.split_rms_mm / 1000.0;
  for (int f = 0; f < count; ++f) {
    cv::Mat mask = label == f;
    Vec3 c, n;
    if (cv::countNonZero(mask) < cfg.min_face_pixels || !fit_plane(points, mask, c, n)) continue;
    if (plane_rms(points, mask, c, n) <= tol) continue;
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
    std::vector<cv::Point> pixel_of;
    for (int v = 0; v < mask.rows; ++v)
      for (int u = 0; u < mask.cols; ++u)
        if (mask.at<std::uint8_t>(v, u)) {
          const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
          cloud->push_back(pcl::PointXYZ(p[0], p[1], p[2]));
          pixel_of.emplace_back(u, v);
        }
    std::vector<int> plane_of(cloud->size(), -1);
    pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);  // RANSAC complains of thin slivers
    pcl::SACSegmentation<pcl::PointXYZ> sac;
    sac.setModelType(pcl::SACMODEL_PLANE);
    sac.setMethodType(pcl::SAC_RANSAC);
    sac.setDistanceThreshold(tol);
    sac.setMaxIterations(200);
    std::vector<int> remaining(cloud->size());
    std::iota(remaining.begin(), remaining.end(), 0);
    for (int plane = 0; plane < 4 && static_cast<int>(remaining.size()) >= cfg.min_face_pixels;
         ++plane) {
      pcl::IndicesPtr idx(new std::vector<int>(remaining));
      sac.setInputCloud(cloud);
      sac.setIndices(idx);
      pcl::PointIndices inliers;
      pcl::ModelCoefficients coeff;
      sac.segment(inliers, coeff);
      if (static_cast<int>(inliers.indices.size()) < cfg.min_face_pixels) break;
      for (int i : inliers.indices) plane_of[i] = plane;
      std::vector<int> rest;
      for (int i : remaining)
        if (plane_of[i] < 0) rest.push_back(i);
      remaining.swap(rest);
    }
    // Each plane's connected parts get new labels; small parts and leftovers are unlabelled.
    for (int plane = 0; plane < 4; ++plane) {
      cv::Mat part = cv::Mat::zeros(mask.size(), CV_8UC1);
      for (std::size_t i = 0; i < plane_of.size(); ++i)
        if (plane_of[i] == plane) part.at<std::uint8_t>(pixel_of[i]) = 1;
      cv::Mat cc;
      const int parts = cv::connectedComponents(part, cc, 4, CV_32S);
      for (int k = 1; k < parts; ++k) {
        const cv::Mat piece = cc == k;
        label.setTo(cv::countNonZero(piece) >= cfg.min_face_pixels ? next++ : -1, piece);
      }
    }
    for (std::size_t i = 0; i < plane_of.size(); ++i)
      if (plane_of[i] < 0) label.at<int>(pixel_of[i]) = -1;
  }
}

/// The front face looks out of the shelf: its normal is closest to the shelf's -y.
int front_face_of(const std::vector<Face>& faces, const CameraPose& pose) {
  int best = 0;
  for (std::size_t f = 1; f < faces.size(); ++f)
    if (pose.direction_to_shelf(faces[f].normal).y < pose.direction_to_shelf(faces[best].normal).y)
      best = static_cast<int>(f);
  return best;
}

std::vector<Face> faces_of(const cv::Mat& label, const cv::Mat& points, int count) {
  std::vector<Face> faces(count);
  for (int f = 0; f < count; ++f) {
    faces[f].mask = label == f;
    faces[f].pixels = cv::countNonZero(faces[f].mask);
    if (!fit_plane(points, faces[f].mask, faces[f].centroid, faces[f].normal)) faces[f].pixels = 0;
  }
  return faces;
}

/// Small faces (region-growing slivers along edges) are hosted by the neighbouring big face they
/// share the longest boundary with among those whose plane they lie on (RMS distance below
/// `tolerance`): they join its object's mask but not its plane fit. Returns host[f] (f itself
/// for big faces and for small ones without such a neighbour, which stay faces of their own).
std::vector<int> small_face_hosts(const cv::Mat& label, const std::vector<Face>& faces,
                                  const cv::Mat& points, int min_pixels, double tolerance) {
  const int count = max_label(label);
  std::vector<int> pixels(count, 0);
  for (int v = 0; v < label.rows; ++v)
    for (int u = 0; u < label.cols; ++u)
      if (label.at<int>(v, u) >= 0) ++pixels[label.at<int>(v, u)];
  std::vector<std::map<int, int>> border(count);
  for (int v = 0; v < label.rows; ++v)
    for (int u = 0; u < label.cols; ++u) {
      const int a = label.at<int>(v, u);
      if (a < 0) continue;
      for (const auto& [vv, uu] : {std::pair{v + 1, u}, std::pair{v, u + 1}}) {
        if (vv >= label.rows || uu >= label.cols) continue;
        const int b = label.at<int>(vv, uu);
        if (b < 0 || b == a) continue;
        ++border[a][b], ++border[b][a];
      }
    }
  std::vector<int> host(count);
  std::iota(host.begin(), host.end(), 0);
  for (int f = 0; f < count; ++f) {
    if (pixels[f] >= min_pixels) continue;
    int best_n = 0;
    for (const auto& [g, n] : border[f])
      if (pixels[g] >= min_pixels && n > best_n && faces[g].pixels > 0 &&
          plane_rms(points, faces[f].mask, faces[g].centroid, faces[g].normal) < tolerance)
        host[f] = g, best_n = n;
  }
  return host;
}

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
    Vec3 sum;
    int n = 0;
    for (int v = 0; v < s.mask.rows; ++v)
      for (int u = 0; u < s.mask.cols; ++u)
        if (s.mask.at<std::uint8_t>(v, u)) {
          const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
          if (std::isfinite(p[2])) sum = sum + to_vec(p), ++n;
        }
    s.centroid = sum * (1.0 / std::max(1, n));
    s.front_normal = s.faces[s.front_face].normal;
    out.push_back(std::move(s));
  }
  std::sort(out.begin(), out.end(), [](const Segment& a, const Segment& b) {
    return a.centroid.x != b.centroid.x ? a.centroid.x < b.centroid.x : a.centroid.y < b.centroid.y;
  });
  for (std::size_t i = 0; i < out.size(); ++i) out[i].id = static_cast<int>(i);
  return out;
}

cv::Mat inside_workspace(const cv::Mat& points, const CameraConfig& camera, const Workspace& ws) {
  const CameraPose pose = camera_pose(camera);
  cv::Mat inside = cv::Mat::zeros(points.size(), CV_8UC1);
  for (int v = 0; v < points.rows; ++v)
    for (int u = 0; u < points.cols; ++u) {
      const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
      if (std::isfinite(p[2]) && ws.contains(pose.to_shelf(to_vec(p))))
        inside.at<std::uint8_t>(v, u) = 1;
    }
  return inside;
}

}  // namespace

Workspace shelf_workspace(const Shelf& shelf, double margin, double front, double back_margin) {
  Workspace w;
  w.min = {-shelf.width / 2 + margin, -front, margin};
  w.max = {shelf.width / 2 - margin, shelf.depth - std::max(margin, back_margin),
           shelf.height - margin};
  return w;
}

void SegmenterConfig::validate(const std::string& context) const {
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
  if (smooth_radius_px < -1 || smooth_radius_px > 10 || !(smooth_range_mm > 0))
    throw Error(context +
                ": smooth_radius_px must be -1 (auto) or in 0..10 and smooth_range_mm > 0");
}

double estimate_depth_noise_mm(const cv::Mat& depth_mm) {
  if (depth_mm.type() != CV_16UC1)
    throw Error("depth noise estimate: depth must be a 16-bit single-channel image (mm)");
  constexpr double kClip = 12.0;
  double sum = 0;
  long n = 0;
  auto add = [&](int a, int b, int c) {
    if (!a || !b || !c) return;
    const double d2 = double(a) - 2.0 * b + c;
    if (std::abs(d2) > kClip) return;
    sum += d2 * d2, ++n;
  };
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u) {
      const int d = depth_mm.at<std::uint16_t>(v, u);
      if (u > 0 && u + 1 < depth_mm.cols)
        add(depth_mm.at<std::uint16_t>(v, u - 1), d, depth_mm.at<std::uint16_t>(v, u + 1));
      if (v > 0 && v + 1 < depth_mm.rows)
        add(depth_mm.at<std::uint16_t>(v - 1, u), d, depth_mm.at<std::uint16_t>(v + 1, u));
    }
  return n ? std::sqrt(sum / n / 6.0) : 0.0;
}

int auto_smooth_radius(double noise_mm) {
  constexpr double kStart = 1.0, kTarget = 0.45;
  if (noise_mm <= kStart) return 0;
  int r = 0;
  while (r < 5 && noise_mm / (2 * r + 1) > kTarget) ++r;
  return r;
}

Smoothing smoothing_for(const cv::Mat& depth_mm, const SegmenterConfig& cfg) {
  Smoothing s;
  s.noise_mm = estimate_depth_noise_mm(depth_mm);
  if (cfg.smooth_radius_px >= 0) {
    s.radius_px = cfg.smooth_radius_px, s.range_mm = cfg.smooth_range_mm;
  } else {
    // From the measured noise, averaging only neighbours within 2.5 noise deviations, so that
    // faces a few mm apart in depth, as flush-looking neighbours often are, stay apart.
    s.radius_px = auto_smooth_radius(s.noise_mm), s.range_mm = 2.5 * s.noise_mm;
  }
  return s;
}

namespace {
/// The depth the segmenter works on: smoothed as `cfg` says (reported in `applied` if given).
cv::Mat smoothed(const cv::Mat& depth_mm, const SegmenterConfig& cfg, Smoothing* applied) {
  const Smoothing s = smoothing_for(depth_mm, cfg);
  if (applied) *applied = s;
  return smooth_depth(depth_mm, s.radius_px, s.range_mm);
}
}  // namespace

cv::Mat smooth_depth(const cv::Mat& depth_mm, int radius, double range_mm) {
  cv::Mat out(depth_mm.size(), CV_32FC1);
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u) {
      const int d0 = depth_mm.at<std::uint16_t>(v, u);
      if (d0 == 0 || radius == 0) {
        out.at<float>(v, u) = static_cast<float>(d0);
        continue;
      }
      double sum = 0;
      int n = 0;
      for (int dv = -radius; dv <= radius; ++dv)
        for (int du = -radius; du <= radius; ++du) {
          const int vv = v + dv, uu = u + du;
          if (vv < 0 || uu < 0 || vv >= depth_mm.rows || uu >= depth_mm.cols) continue;
          const int d = depth_mm.at<std::uint16_t>(vv, uu);
          if (d == 0 || std::abs(d - d0) > range_mm) continue;
          sum += d, ++n;
        }
      out.at<float>(v, u) = static_cast<float>(sum / n);
    }
  return out;
}

cv::Mat depth_to_points(const cv::Mat& depth_mm, const Intrinsics& k) {
  if (depth_mm.type() != CV_16UC1 && depth_mm.type() != CV_32FC1)
    throw Error("depth_to_points: depth must be 16-bit or float (mm)");
  cv::Mat depth;
  depth_mm.convertTo(depth, CV_32FC1);
  cv::Mat pts(depth_mm.size(), CV_32FC3);
  for (int v = 0; v < depth_mm.rows; ++v)
    for (int u = 0; u < depth_mm.cols; ++u) {
      const float d = depth.at<float>(v, u);
      if (d == 0) {
        pts.at<cv::Vec3f>(v, u) = {kNaN, kNaN, kNaN};
        continue;
      }
      const double z = d / 1000.0;
      pts.at<cv::Vec3f>(v, u) = {float((u - k.cx) * z / k.fx), float((v - k.cy) * z / k.fy),
                                 float(z)};
    }
  return pts;
}

std::vector<Segment> segment_depth(const cv::Mat& depth_mm, const CameraConfig& camera,
                                   const SegmenterConfig& cfg, const std::string& what,
                                   Smoothing* applied) {
  cfg.validate("segmentation");
  check_depth(depth_mm, camera.intrinsics, what);
  const cv::Mat depth = smoothed(depth_mm, cfg, applied);
  const cv::Mat points = depth_to_points(depth, camera.intrinsics);
  const cv::Mat inside = inside_workspace(points, camera, cfg.workspace);
  cv::Mat label = grow_faces(depth, points, inside, cfg);
  split_nonplanar_faces(label, points, cfg);
  const int count = max_label(label);
  std::vector<Face> faces = faces_of(label, points, count);
  std::vector<int> host =
      small_face_hosts(label, faces, points, cfg.min_face_pixels, 2 * cfg.planarity_mm / 1000.0);
  // Faces of one box meet at a convex edge: along their shared boundary the points lie on both
  // faces' planes (the edge is the planes' intersection), the normals are 90 degrees apart
  // (within `box_edge_tolerance_deg`), and each face lies behind the other's plane. Touching
  // parallel faces are one face only when flush (directly adjacent and on one plane).
  UnionFind uf(count);
  struct Contact {
    int touching = 0, on_both = 0, flush = 0;
    Vec3 boundary_sum;
  };
  std::map<std::pair<int, int>, Contact> contacts;
  const double adj = cfg.adjacency_mm / 1000.0, on_plane = adj;
  const double flush_tol = cfg.coplanar_mm / 1000.0;
  auto plane_dist = [&](const Face& f, const cv::Vec3f& p) {
    return std::abs((to_vec(p) - f.centroid).dot(f.normal));
  };
  // Pixels of a small face count as its host's. Neighbours to the right and below, across up
  // to max_gap_px unlabelled pixels (creases).
  auto host_of = [&](int v, int u) {
    const int l = label.at<int>(v, u);
    return l < 0 ? -1 : host[l];
  };
  const int kGap = cfg.max_gap_px;
  for (int v = 0; v < label.rows; ++v)
    for (int u = 0; u < label.cols; ++u) {
      const int a = host_of(v, u);
      if (a < 0 || faces[a].pixels == 0) continue;
      for (const auto& [dv, du] : {std::pair{1, 0}, std::pair{0, 1}}) {
        int b = -1, vv = v, uu = u, steps = 0;
        while (steps < kGap + 1) {
          vv += dv, uu += du, ++steps;
          if (vv >= label.rows || uu >= label.cols) break;
          b = host_of(vv, uu);
          if (b >= 0) break;
        }
        if (b < 0 || b == a || faces[b].pixels == 0) continue;
        const cv::Vec3f& pa = points.at<cv::Vec3f>(v, u);
        const cv::Vec3f& pb = points.at<cv::Vec3f>(vv, uu);
        const cv::Vec3f d = pa - pb;
        if (std::sqrt(double(d.dot(d))) > adj * steps) continue;
        Contact& c = contacts[{std::min(a, b), std::max(a, b)}];
        ++c.touching;
        c.boundary_sum = c.boundary_sum + (to_vec(pa) + to_vec(pb)) * 0.5;
        if (plane_dist(faces[b], pa) < on_plane * steps &&
            plane_dist(faces[a], pb) < on_plane * steps)
          ++c.on_both;
        // Flush: directly adjacent (no crease or step pixel between) and on one plane.
        if (steps == 1 && plane_dist(faces[b], pa) < flush_tol &&
            plane_dist(faces[a], pb) < flush_tol)
          ++c.flush;
      }
    }
  const double cos_merge = std::sin(cfg.box_edge_tolerance_deg * kDeg);
  const double cos_coplanar = std::cos(2 * cfg.smoothness_deg * kDeg);
  struct Join {
    int touching;
    std::pair<int, int> faces;
    bool flush;  ///< one plane split by region growing; else a box edge
  };
  std::vector<Join> joins;
  std::set<std::pair<int, int>> flush_pairs;
  for (const auto& [pair, c] : contacts) {
    const Face& a = faces[pair.first];
    const Face& b = faces[pair.second];
    if (c.touching < 3 || c.on_both < 0.6 * c.touching) continue;
    if (a.normal.dot(b.normal) > cos_coplanar) {  // one plane split by region growing?
      if (c.flush >= 0.5 * c.touching) {          // else two faces
        joins.push_back({c.touching, pair, true});
        flush_pairs.insert(pair);
      }
      continue;
    }
    if (std::abs(a.normal.dot(b.normal)) > cos_merge) continue;  // not a box's 90-degree edge
    // Convexity on local patches: each face's points within `patch` of the boundary's middle.
    const Vec3 mid = c.boundary_sum * (1.0 / c.touching);
    const double patch = 2.5 * adj;
    Vec3 sa, sb;
    int na = 0, nb = 0;
    for (int v = 0; v < label.rows; ++v)
      for (int u = 0; u < label.cols; ++u) {
        const int l = host_of(v, u);
        if (l != pair.first && l != pair.second) continue;
        const Vec3 p = to_vec(points.at<cv::Vec3f>(v, u));
        if ((p - mid).norm() > patch) continue;
        if (l == pair.first)
          sa = sa + p, ++na;
        else
          sb = sb + p, ++nb;
      }
    if (na == 0 || nb == 0) continue;
    const Vec3 ca = sa * (1.0 / na), cb = sb * (1.0 / nb);
    const double tol = 0.001;
    if ((cb - ca).dot(a.normal) < tol && (ca - cb).dot(b.normal) < tol)
      joins.push_back({c.touching, pair, false});
  }
  // Joins, longest contact first. A box's faces are parallel or perpendicular to each other,
  // and it shows at most one face per direction: two groups are two boxes if joining them would
  // put two faces at an oblique angle (beyond twice `box_edge_tolerance_deg` from 90 degrees)
  // or two parallel faces (e.g. two boxes whose top faces are one plane) in one box, unless the
  // two are one plane: flush, or cut in two by an occluder in front of it. A flush join (one
  // face grown as pieces, as under depth noise) is refused only for parallel faces that are not
  // on one plane.
  cv::Mat face_of(label.size(), CV_32SC1, cv::Scalar(-1));
  for (int v = 0; v < label.rows; ++v)
    for (int u = 0; u < label.cols; ++u) face_of.at<int>(v, u) = host_of(v, u);
  std::map<std::pair<int, int>, bool> occluded_plane;
  auto two_faces_one_direction = [&](int f, int g) {  // f, g parallel
    const auto key = std::pair{std::min(f, g), std::max(f, g)};
    auto it = occluded_plane.find(key);
    if (it == occluded_plane.end())
      it = occluded_plane
               .emplace(key, one_plane_behind_occluder(faces, f, g, face_of, points,
                                                       cfg.planarity_mm / 1000.0,
                                                       cfg.jump_mm / 1000.0, cos_coplanar))
               .first;
    return !it->second;
  };
  const double sin_oblique = std::sin(2 * cfg.box_edge_tolerance_deg * kDeg);
  std::sort(joins.begin(), joins.end(), [](const Join& x, const Join& y) {
    return x.touching != y.touching ? x.touching > y.touching
           : x.flush != y.flush     ? x.flush
                                    : x.faces < y.faces;
  });
  std::vector<std::vector<int>> members(count);
  for (int f = 0; f < count; ++f) members[uf.find(f)].push_back(f);
  auto join_groups = [&](int ra, int rb) {  // two union-find roots, with their members
    uf.join(ra, rb);
    const int r = uf.find(ra);
    std::vector<int>& into = members[r];
    std::vector<int>& from = members[r == ra ? rb : ra];
    into.insert(into.end(), from.begin(), from.end());
    from.clear();
  };
  // Box edges taken and refused (two faces in one direction): (touching, faces).
  std::vector<std::pair<int, std::pair<int, int>>> accepted, refused;
  for (const auto& [n, pair, flush] : joins) {
    const int ra = uf.find(pair.first), rb = uf.find(pair.second);
    if (ra == rb) continue;
    bool parallel = false, oblique = false;
    for (int f : members[ra])
      for (int g : members[rb]) {
        if (host[f] != f || host[g] != g || !faces[f].pixels || !faces[g].pixels) continue;
        const double dot = faces[f].normal.dot(faces[g].normal);
        if (dot > cos_coplanar) {
          if (flush_pairs.count({std::min(f, g), std::max(f, g)})) continue;
          if (flush ? !on_one_plane(faces[f], faces[g], cfg.planarity_mm / 1000.0)
                    : two_faces_one_direction(f, g))
            parallel = true;
        } else if (std::abs(dot) > sin_oblique && faces[f].pixels >= cfg.min_face_pixels &&
                   faces[g].pixels >= cfg.min_face_pixels) {
          oblique = true;
        }
      }
    if (parallel || oblique) {
      if (parallel && !flush) refused.push_back({n, pair});
      continue;
    }
    if (!flush) accepted.push_back({n, pair});
    join_groups(ra, rb);
  }
  // A box that shows a single face, cut in two by something in front of it (a box's front
  // hidden in the middle, its top out of view): two objects of one face each, whose faces are
  // one plane behind an occluder, are one object.
  auto own_face_count = [&](int root) {  // faces with a plane of their own (not hosted)
    int n = 0;
    for (int f : members[root]) n += host[f] == f && faces[f].pixels > 0;
    return n;
  };
  for (int f = 0; f < count; ++f)
    for (int g = f + 1; g < count; ++g) {
      const int ra = uf.find(f), rb = uf.find(g);
      if (ra == rb || host[f] != f || host[g] != g || faces[f].pixels < cfg.min_face_pixels ||
          faces[g].pixels < cfg.min_face_pixels ||
          faces[f].normal.dot(faces[g].normal) <= cos_coplanar || own_face_count(ra) != 1 ||
          own_face_count(rb) != 1 || two_faces_one_direction(f, g))
        continue;
      join_groups(ra, rb);
    }
  split_shared_faces(label, faces, host, uf, accepted, refused, points, cos_coplanar,
                     cfg.min_face_pixels);
  const int total = static_cast<int>(faces.size());
  std::vector<int> group(total), root_to_group(total, -1);
  int groups = 0;
  for (int f = 0; f < total; ++f) {
    const int r = uf.find(host[f]);
    if (root_to_group[r] < 0) root_to_group[r] = groups++;
    group[f] = root_to_group[r];
  }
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
  return build_segments(faces, host, group, object, groups, points, camera, cfg);
}

std::vector<Segment> segments_from_mask(const cv::Mat& depth_mm, const cv::Mat& instance,
                                        const CameraConfig& camera, const SegmenterConfig& cfg,
                                        const std::string& what, Smoothing* applied) {
  cfg.validate("segmentation");
  check_depth(depth_mm, camera.intrinsics, what);
  if (instance.empty() || instance.type() != CV_8UC1)
    throw Error(what + ": instance mask must be an 8-bit single-channel image");
  if (instance.size() != depth_mm.size())
    throw Error(what + ": instance mask size differs from the depth image");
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
