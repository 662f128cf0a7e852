// The second segmentation backend (issue 18): PCL's supervoxels + LCCP (locally convex
// connected patches; Stein et al., CVPR 2014). Supervoxels over the in-workspace points, merged
// across convex edges and cut at concave ones; the objects then get the same face analysis as
// an external mask.
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/segmentation/lccp_segmentation.h>
#include <pcl/segmentation/supervoxel_clustering.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

cv::Mat lccp_instances(const cv::Mat& points, const cv::Mat& inside, const SegmenterConfig& cfg) {
  using Point = pcl::PointXYZ;
  pcl::PointCloud<Point>::Ptr cloud(new pcl::PointCloud<Point>);
  std::vector<cv::Point> pixel;
  for (int v = 0; v < points.rows; ++v)
    for (int u = 0; u < points.cols; ++u) {
      const cv::Vec3f p = points.at<cv::Vec3f>(v, u);
      if (!inside.at<std::uint8_t>(v, u) || !std::isfinite(p[2])) continue;
      cloud->push_back(Point(p[0], p[1], p[2]));
      pixel.emplace_back(u, v);
    }
  cv::Mat instance = cv::Mat::zeros(points.size(), CV_8UC1);
  if (cloud->size() < 10) return instance;
  const float voxel = static_cast<float>(cfg.lccp_voxel_mm / 1000.0);
  const float seed = static_cast<float>(cfg.lccp_seed_mm / 1000.0);
  pcl::SupervoxelClustering<Point> sv(voxel, seed);
  sv.setUseSingleCameraTransform(false);  // voxels of one size at every depth
  sv.setInputCloud(cloud);
  sv.setColorImportance(0);  // depth only
  sv.setSpatialImportance(1);
  sv.setNormalImportance(4);
  std::map<std::uint32_t, pcl::Supervoxel<Point>::Ptr> clusters;
  sv.extract(clusters);
  if (clusters.empty()) return instance;
  std::multimap<std::uint32_t, std::uint32_t> adjacency;
  sv.getSupervoxelAdjacency(adjacency);
  pcl::LCCPSegmentation<Point> lccp;
  lccp.setConcavityToleranceThreshold(static_cast<float>(cfg.lccp_concavity_deg));
  lccp.setSanityCheck(true);
  lccp.setSmoothnessCheck(true, voxel, seed, 0.1f);
  lccp.setKFactor(1);  // extended convexity: convex only if a common neighbour agrees
  lccp.setMinSegmentSize(3);
  lccp.setInputSupervoxels(clusters, adjacency);
  lccp.segment();
  pcl::PointCloud<pcl::PointXYZL>::Ptr labelled = sv.getLabeledCloud();
  lccp.relabelCloud(*labelled);
  // Labels by size, largest first, as instance values 1..254 (0 = none).
  std::map<std::uint32_t, int> count;
  for (const auto& p : labelled->points)
    if (p.label) ++count[p.label];
  std::vector<std::pair<int, std::uint32_t>> by_size;
  for (const auto& [label, n] : count) by_size.emplace_back(-n, label);
  std::sort(by_size.begin(), by_size.end());
  std::map<std::uint32_t, int> value;
  for (std::size_t i = 0; i < by_size.size() && i < 254; ++i)
    value[by_size[i].second] = static_cast<int>(i) + 1;
  for (std::size_t i = 0; i < pixel.size() && i < labelled->size(); ++i) {
    const auto it = value.find((*labelled)[i].label);
    if (it != value.end())
      instance.at<std::uint8_t>(pixel[i]) = static_cast<std::uint8_t>(it->second);
  }
  return instance;
}

}  // namespace shelfpick::perception::stages
