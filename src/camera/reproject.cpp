#include "camera/reproject.hpp"

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <limits>

#include "common/error.hpp"

namespace shelfpick {

namespace {

bool same_intrinsics(const Intrinsics& a, const Intrinsics& b) {
  auto eq = [](double x, double y) { return std::abs(x - y) < 1e-6; };
  return a.width == b.width && a.height == b.height && eq(a.fx, b.fx) && eq(a.fy, b.fy) &&
         eq(a.cx, b.cx) && eq(a.cy, b.cy);
}

/// p_to = R p_from + t (camera frames), from the two poses.
struct Rigid {
  double r[3][3];
  Vec3 t;
  Vec3 apply(double x, double y, double z) const {
    return {r[0][0] * x + r[0][1] * y + r[0][2] * z + t.x,
            r[1][0] * x + r[1][1] * y + r[1][2] * z + t.y,
            r[2][0] * x + r[2][1] * y + r[2][2] * z + t.z};
  }
};

Rigid between(const CameraPose& from, const CameraPose& to) {
  const Vec3 f[3] = {from.x_axis, from.y_axis, from.z_axis};
  const Vec3 g[3] = {to.x_axis, to.y_axis, to.z_axis};
  Rigid m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m.r[i][j] = g[i].dot(f[j]);
  m.t = to.to_camera(from.position);
  return m;
}

Rigid inverse(const Rigid& m) {
  Rigid n;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) n.r[i][j] = m.r[j][i];
  n.t = Vec3{} - Vec3{n.r[0][0] * m.t.x + n.r[0][1] * m.t.y + n.r[0][2] * m.t.z,
                      n.r[1][0] * m.t.x + n.r[1][1] * m.t.y + n.r[1][2] * m.t.z,
                      n.r[2][0] * m.t.x + n.r[2][1] * m.t.y + n.r[2][2] * m.t.z};
  return n;
}

constexpr double kHiddenMm = 20;  ///< a point this much behind what a camera saw is hidden

}  // namespace

bool same_view(const CameraConfig& a, const CameraConfig& b) {
  if (!same_intrinsics(a.intrinsics, b.intrinsics)) return false;
  const CameraPose p = camera_pose(a), q = camera_pose(b);
  const double cos_limit = std::cos(0.05 * 3.14159265358979323846 / 180);
  return (p.position - q.position).norm() <= 0.0005 && p.x_axis.dot(q.x_axis) >= cos_limit &&
         p.y_axis.dot(q.y_axis) >= cos_limit && p.z_axis.dot(q.z_axis) >= cos_limit;
}

ViewWarp warp_depth(const cv::Mat& depth_mm, const CameraConfig& from, const CameraConfig& to,
                    const cv::Mat& background_mm, const cv::Mat& keep_holes) {
  const Intrinsics& kf = from.intrinsics;
  const Intrinsics& kt = to.intrinsics;
  if (depth_mm.type() != CV_16UC1 || depth_mm.cols != kf.width || depth_mm.rows != kf.height)
    throw Error("view warp: the depth image must be 16-bit at the camera's " +
                std::to_string(kf.width) + " x " + std::to_string(kf.height));
  if (!background_mm.empty() &&
      (background_mm.type() != CV_16UC1 || background_mm.size() != cv::Size(kt.width, kt.height)))
    throw Error("view warp: the background must be 16-bit at the target camera's size");
  if (!keep_holes.empty() && (keep_holes.type() != CV_8UC1 || keep_holes.size() != depth_mm.size()))
    throw Error("view warp: the hole mask must be 8-bit at the depth image's size");
  ViewWarp w;
  w.from = kf, w.to = kt;
  w.identity = same_view(from, to);
  if (w.identity) {
    w.depth = depth_mm;
    return w;
  }
  const CameraPose pf = camera_pose(from), pt = camera_pose(to);
  const Rigid m = between(pf, pt);
  // Forward: every return to its nearest `to` pixel, the nearest one winning.
  cv::Mat zbuf(kt.height, kt.width, CV_32FC1, cv::Scalar(std::numeric_limits<float>::infinity()));
  w.source = cv::Mat(kt.height, kt.width, CV_32SC1, cv::Scalar(-1));
  w.map_x = cv::Mat(kf.height, kf.width, CV_32FC1, cv::Scalar(-1));
  w.map_y = cv::Mat(kf.height, kf.width, CV_32FC1, cv::Scalar(-1));
  cv::Mat z_to(kf.height, kf.width, CV_32FC1, cv::Scalar(0));  // each return's z in `to`, mm
  for (int v = 0; v < kf.height; ++v) {
    const auto* d = depth_mm.ptr<std::uint16_t>(v);
    for (int u = 0; u < kf.width; ++u) {
      if (!d[u]) continue;
      const double z = d[u] * 1e-3;
      const Vec3 p = m.apply((u - kf.cx) / kf.fx * z, (v - kf.cy) / kf.fy * z, z);
      if (p.z <= 1e-3) continue;
      const double x = kt.fx * p.x / p.z + kt.cx, y = kt.fy * p.y / p.z + kt.cy;
      w.map_x.at<float>(v, u) = static_cast<float>(x);
      w.map_y.at<float>(v, u) = static_cast<float>(y);
      z_to.at<float>(v, u) = static_cast<float>(p.z * 1000);
      const int tu = static_cast<int>(std::lround(x)), tv = static_cast<int>(std::lround(y));
      if (tu < 0 || tv < 0 || tu >= kt.width || tv >= kt.height) continue;
      float& zb = zbuf.at<float>(tv, tu);
      if (p.z * 1000 < zb) {
        zb = static_cast<float>(p.z * 1000);
        w.source.at<int>(tv, tu) = v * kf.width + u;
      }
    }
  }
  // Gaps between moved returns (the `to` view is denser there): the nearest of >= 5
  // neighbours that were reached, twice.
  for (int pass = 0; pass < 2; ++pass) {
    const cv::Mat z0 = zbuf.clone(), s0 = w.source.clone();
    for (int v = 1; v + 1 < kt.height; ++v)
      for (int u = 1; u + 1 < kt.width; ++u) {
        if (s0.at<int>(v, u) >= 0) continue;
        int n = 0, best = -1;
        float bz = std::numeric_limits<float>::infinity();
        for (int dv = -1; dv <= 1; ++dv)
          for (int du = -1; du <= 1; ++du) {
            const int s = s0.at<int>(v + dv, u + du);
            if (s < 0) continue;
            ++n;
            if (z0.at<float>(v + dv, u + du) < bz) bz = z0.at<float>(v + dv, u + du), best = s;
          }
        if (n >= 5) {
          zbuf.at<float>(v, u) = bz, w.source.at<int>(v, u) = best;
          ++w.hole_filled;
        }
      }
  }
  w.depth = cv::Mat(kt.height, kt.width, CV_16UC1, cv::Scalar(0));
  const Rigid back = inverse(m);
  for (int v = 0; v < kt.height; ++v)
    for (int u = 0; u < kt.width; ++u) {
      if (w.source.at<int>(v, u) >= 0) {
        w.depth.at<std::uint16_t>(v, u) =
            static_cast<std::uint16_t>(std::lround(std::min(zbuf.at<float>(v, u), 65535.f)));
        ++w.moved;
        continue;
      }
      if (background_mm.empty()) continue;
      const std::uint16_t b = background_mm.at<std::uint16_t>(v, u);
      if (!b) continue;
      // The shelf point behind this pixel, seen from `from`.
      const double z = b * 1e-3;
      const Vec3 p = back.apply((u - kt.cx) / kt.fx * z, (v - kt.cy) / kt.fy * z, z);
      bool use = true;
      if (p.z > 1e-3) {
        const int fu = static_cast<int>(std::lround(kf.fx * p.x / p.z + kf.cx));
        const int fv = static_cast<int>(std::lround(kf.fy * p.y / p.z + kf.cy));
        if (fu >= 0 && fv >= 0 && fu < kf.width && fv < kf.height) {
          const std::uint16_t seen = depth_mm.at<std::uint16_t>(fv, fu);
          if (seen)
            use = seen >= p.z * 1000 - kHiddenMm;  // `from` saw it (or beyond): else hidden
          else
            use = keep_holes.empty() || !keep_holes.at<std::uint8_t>(fv, fu);
        }
      }
      if (use) {
        w.depth.at<std::uint16_t>(v, u) = b;
        ++w.background;
      }
    }
  // The way back: a `from` return hidden behind something nearer in `to` maps nowhere.
  for (int v = 0; v < kf.height; ++v)
    for (int u = 0; u < kf.width; ++u) {
      float& x = w.map_x.at<float>(v, u);
      if (x < 0) continue;
      const int tu = static_cast<int>(std::lround(x));
      const int tv = static_cast<int>(std::lround(w.map_y.at<float>(v, u)));
      const bool inside = tu >= 0 && tv >= 0 && tu < kt.width && tv < kt.height;
      if (!inside || w.source.at<int>(tv, tu) < 0 ||
          z_to.at<float>(v, u) > zbuf.at<float>(tv, tu) + kHiddenMm)
        x = -1, w.map_y.at<float>(v, u) = -1;
    }
  return w;
}

cv::Mat warp_mask(const cv::Mat& mask, const ViewWarp& w) {
  if (mask.type() != CV_8UC1 || mask.cols != w.from.width || mask.rows != w.from.height)
    throw Error("view warp: the mask must be 8-bit at the photo's size");
  if (w.identity) return mask;
  cv::Mat out(w.to.height, w.to.width, CV_8UC1, cv::Scalar(0));
  for (int v = 0; v < out.rows; ++v)
    for (int u = 0; u < out.cols; ++u) {
      const int s = w.source.at<int>(v, u);
      if (s >= 0) out.at<std::uint8_t>(v, u) = mask.at<std::uint8_t>(s / mask.cols, s % mask.cols);
    }
  return out;
}

cv::Mat unwarp_image(const cv::Mat& image, const ViewWarp& w) {
  if (image.type() != CV_32FC1) throw Error("view warp: the image to map back must be float");
  cv::Mat at_to = image;
  if (at_to.size() != cv::Size(w.to.width, w.to.height))
    cv::resize(image, at_to, {w.to.width, w.to.height}, 0, 0, cv::INTER_LINEAR);
  if (w.identity) return at_to;
  cv::Mat out;
  cv::remap(at_to, out, w.map_x, w.map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  return out;
}

}  // namespace shelfpick
