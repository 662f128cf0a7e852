#include <gtest/gtest.h>

#include "camera/camera.hpp"
#include "camera/noise.hpp"
#include "common/error.hpp"
#include "common/rng.hpp"

namespace shelfpick {
namespace {

// Camera looking straight into +y at the height of a box centred on the optical axis: only the
// box's front face is visible, and its pixels and depth follow from the pinhole model alone.
TEST(Camera, FrontFaceDepthAndMaskAreExact) {
  const double y_front = 0.1234, w = 0.0871, h = 0.0533, zc = 0.12;
  Scene s;
  s.objects.push_back({"b", {w, 0.05, h}, {{0, y_front + 0.025, zc}, Quat{}}});
  CameraConfig cam;
  cam.position = {0, -0.45, zc};
  cam.look_at = {0, 0.5, zc};
  const Observation o = render(s, cam);
  const Intrinsics& k = cam.intrinsics;
  const double D = y_front + 0.45;  // distance from the camera to the front face
  int box_pixels = 0, mismatches = 0;
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const double X = (u - k.cx) / k.fx * D, Z = -(v - k.cy) / k.fy * D;
      const bool inside = std::abs(X) < w / 2 && std::abs(Z) < h / 2;
      const bool marked = o.instance.at<std::uint8_t>(v, u) == instance_value(0);
      mismatches += inside != marked;
      if (inside) {
        ++box_pixels;
        EXPECT_NEAR(o.depth.at<std::uint16_t>(v, u), D * 1000, 1.0);
      }
    }
  EXPECT_GT(box_pixels, 500);
  EXPECT_EQ(mismatches, 0);
}

TEST(Camera, SeesTheShelfAroundThePileAndNothingBelowTheFloor) {
  Scene s;  // empty shelf
  const Observation o = render(s, CameraConfig{});
  ASSERT_EQ(o.depth.type(), CV_16UC1);
  ASSERT_EQ(o.instance.type(), CV_8UC1);
  EXPECT_EQ(o.depth.cols, 256);
  EXPECT_EQ(o.instance.at<std::uint8_t>(128, 128), kInstanceShelf);
  // Every pixel that sees something sees the shelf, and has a depth.
  for (int v = 0; v < o.instance.rows; ++v)
    for (int u = 0; u < o.instance.cols; ++u) {
      const int id = o.instance.at<std::uint8_t>(v, u);
      EXPECT_TRUE(id == 0 || id == kInstanceShelf);
      EXPECT_EQ(id == 0, o.depth.at<std::uint16_t>(v, u) == 0);
    }
}

TEST(Camera, PoseMapsLookAtOntoTheOpticalAxis) {
  CameraConfig c;
  const CameraPose p = camera_pose(c);
  const Vec3 q = p.to_camera(c.look_at);
  EXPECT_NEAR(q.x, 0, 1e-12);
  EXPECT_NEAR(q.y, 0, 1e-12);
  EXPECT_NEAR(q.z, (c.look_at - c.position).norm(), 1e-12);
  // x right (+x of the shelf), y down.
  EXPECT_GT(p.x_axis.x, 0.99);
  EXPECT_LT(p.y_axis.z, -0.9);
  const Vec3 back = p.to_shelf(q);
  EXPECT_NEAR((back - c.look_at).norm(), 0, 1e-12);
}

TEST(Camera, ConfigRejectsBadValues) {
  EXPECT_THROW(camera_from_json({{"fx", -1}}, "cam"), Error);
  EXPECT_THROW(camera_from_json({{"width", 8}}, "cam"), Error);
  EXPECT_THROW(camera_from_json({{"bogus", 1}}, "cam"), Error);
  const CameraConfig c = camera_from_json({{"width", 128}, {"height", 96}}, "cam");
  EXPECT_DOUBLE_EQ(c.intrinsics.fx, CameraConfig{}.intrinsics.fx / 2);
  EXPECT_DOUBLE_EQ(c.intrinsics.cy, 47.5);
}

TEST(Noise, DropoutFractionAndDeterminism) {
  cv::Mat depth(200, 200, CV_16UC1, cv::Scalar(600));
  const NoiseModel m = parse_noise("dropout=0.1", "test");
  Rng a(5), b(5);
  const cv::Mat n1 = apply_noise(depth, m, a), n2 = apply_noise(depth, m, b);
  EXPECT_EQ(cv::countNonZero(n1 != n2), 0);
  const double dropped = 1.0 - cv::countNonZero(n1) / 40000.0;
  EXPECT_NEAR(dropped, 0.1, 0.01);
  // No dropout: every pixel keeps a return; gaussian noise has the requested spread at 0.6 m.
  Rng c(6);
  const cv::Mat g = apply_noise(depth, parse_noise("gaussian=10", "test"), c);
  cv::Mat diff;
  g.convertTo(diff, CV_64F);
  cv::Scalar mean, sd;
  cv::meanStdDev(diff - 600, mean, sd);
  EXPECT_NEAR(sd[0], 10 * 0.36, 0.2);
  EXPECT_THROW(parse_noise("loud=3", "--noise"), Error);
  EXPECT_THROW(parse_noise("gaussian=x", "--noise"), Error);
}

TEST(Noise, EdgesLoseTheirDepth) {
  cv::Mat depth(50, 50, CV_16UC1, cv::Scalar(700));
  depth(cv::Rect(0, 0, 25, 50)).setTo(600);  // a 100 mm step at u = 24/25
  Rng r(1);
  const cv::Mat n = apply_noise(depth, parse_noise("edge=1", "t"), r);
  EXPECT_EQ(n.at<std::uint16_t>(10, 24), 0);
  EXPECT_EQ(n.at<std::uint16_t>(10, 25), 0);
  EXPECT_EQ(n.at<std::uint16_t>(10, 5), 600);
  EXPECT_EQ(n.at<std::uint16_t>(10, 45), 700);
}

// Structured-light shadows by geometry alone: a projector b = 0.1 m to the camera's right,
// fx = 500 px. A plate at 500 mm (columns 100-149) in front of a wall at 1000 mm lights the
// projector's columns u - fx b / z: the plate's left edge reaches the projector at column
// 100 - 100 = 0, the wall's pixels at u - 50, so the wall's columns 50-99 are behind the plate
// as the projector sees them (a shadow fx b (1/500 - 1/1000) = 50 px wide, left of the plate),
// and nothing else is lost.
TEST(Artefacts, ShadowsFollowFromTheProjectorBaseline) {
  cv::Mat depth(20, 300, CV_16UC1, cv::Scalar(1000));
  depth(cv::Rect(100, 0, 50, 20)).setTo(500);
  Rng rng(1);
  const cv::Mat out = apply_artefacts(depth, {}, 500, parse_artefacts("shadow=0.1", "t"), rng);
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) {
      const bool shadow = u >= 50 && u < 100;
      EXPECT_EQ(out.at<std::uint16_t>(v, u), shadow ? 0 : depth.at<std::uint16_t>(v, u))
          << u << "," << v;
    }
}

// Dark labels: patches without a return inside the chosen objects only, one object per label.
TEST(Artefacts, LabelsAreHolesInsideObjects) {
  cv::Mat depth(100, 200, CV_16UC1, cv::Scalar(800));
  cv::Mat instance(100, 200, CV_8UC1, cv::Scalar(kInstanceShelf));
  instance(cv::Rect(10, 10, 60, 50)).setTo(1);
  instance(cv::Rect(100, 20, 80, 60)).setTo(2);
  Rng rng(3);
  const cv::Mat out = apply_artefacts(depth, instance, 500, parse_artefacts("labels=1", "t"), rng);
  const cv::Mat holes = out == 0;
  EXPECT_EQ(cv::countNonZero(holes & (instance == kInstanceShelf)), 0);
  const int in1 = cv::countNonZero(holes & (instance == 1)),
            in2 = cv::countNonZero(holes & (instance == 2));
  EXPECT_TRUE((in1 > 0) != (in2 > 0)) << in1 << " " << in2;  // exactly one object
  const int area = in1 > 0 ? 60 * 50 : 80 * 60;
  EXPECT_GE(in1 + in2, 0.05 * area);
  EXPECT_LE(in1 + in2, 0.40 * area);
  for (const char* bad : {"shadow=2", "labels=1.5", "labels=-1", "glare=1", "shadow"})
    EXPECT_THROW(parse_artefacts(bad, "t"), Error) << bad;
}

}  // namespace
}  // namespace shelfpick
