// Stage 3: faces. Normals of the cropped points, PCL region growing into smooth faces, RANSAC
// splits of faces that are not planar, and small faces (slivers along edges) given a host.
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
#include <cmath>
#include <map>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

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

namespace {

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

}  // namespace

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

int mean_point(const cv::Mat& points, const cv::Mat& mask, Vec3& mean) {
  Vec3 sum;
  int n = 0;
  for (int v = 0; v < mask.rows; ++v)
    for (int u = 0; u < mask.cols; ++u)
      if (mask.at<std::uint8_t>(v, u)) {
        const cv::Vec3f& p = points.at<cv::Vec3f>(v, u);
        if (std::isfinite(p[2])) sum = sum + to_vec(p), ++n;
      }
  if (n > 0) mean = sum * (1.0 / n);
  return n;
}

double percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  const auto at = static_cast<std::size_t>(q * static_cast<double>(values.size() - 1));
  std::nth_element(values.begin(), values.begin() + static_cast<long>(at), values.end());
  return values[at];
}

void order_left_to_right(std::vector<Segment>& segments) {
  std::sort(segments.begin(), segments.end(), [](const Segment& a, const Segment& b) {
    return a.centroid.x != b.centroid.x ? a.centroid.x < b.centroid.x : a.centroid.y < b.centroid.y;
  });
  for (std::size_t i = 0; i < segments.size(); ++i) segments[i].id = static_cast<int>(i);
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

}  // namespace shelfpick::perception::stages
