// Small value types for 3-D geometry (SI units: metres, radians).
#pragma once

#include <array>
#include <cmath>

namespace shelfpick {

struct Vec3 {
  double x = 0, y = 0, z = 0;

  Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
  double dot(const Vec3& o) const { return x * o.x + y * o.y + z * o.z; }
  Vec3 cross(const Vec3& o) const {
    return {y * o.z - z * o.y, z * o.x - x * o.z, x * o.y - y * o.x};
  }
  double norm() const { return std::sqrt(dot(*this)); }
  Vec3 normalized() const {
    const double n = norm();
    return n > 0 ? *this * (1.0 / n) : *this;
  }
  bool operator==(const Vec3& o) const { return x == o.x && y == o.y && z == o.z; }
};

/// Unit quaternion, (w, x, y, z) order as in MuJoCo.
struct Quat {
  double w = 1, x = 0, y = 0, z = 0;

  static Quat from_axis_angle(const Vec3& axis, double angle) {
    const Vec3 a = axis.normalized();
    const double s = std::sin(angle / 2);
    return {std::cos(angle / 2), a.x * s, a.y * s, a.z * s};
  }
  Quat operator*(const Quat& q) const {
    return {w * q.w - x * q.x - y * q.y - z * q.z, w * q.x + x * q.w + y * q.z - z * q.y,
            w * q.y - x * q.z + y * q.w + z * q.x, w * q.z + x * q.y - y * q.x + z * q.w};
  }
  Quat conjugate() const { return {w, -x, -y, -z}; }
  Quat normalized() const {
    const double n = std::sqrt(w * w + x * x + y * y + z * z);
    return {w / n, x / n, y / n, z / n};
  }
  /// Rotate a vector by this quaternion.
  Vec3 rotate(const Vec3& v) const {
    const Quat r = (*this) * Quat{0, v.x, v.y, v.z} * conjugate();
    return {r.x, r.y, r.z};
  }
  /// Rotation angle of this quaternion in [0, pi].
  double angle() const {
    const double c = std::min(1.0, std::abs(w) / std::sqrt(w * w + x * x + y * y + z * z));
    return 2 * std::acos(c);
  }
  bool operator==(const Quat& o) const { return w == o.w && x == o.x && y == o.y && z == o.z; }
};

/// Angle of the rotation taking a to b, in [0, pi].
inline double rotation_between(const Quat& a, const Quat& b) { return (a.conjugate() * b).angle(); }

struct Pose {
  Vec3 position;
  Quat orientation;
  bool operator==(const Pose& o) const {
    return position == o.position && orientation == o.orientation;
  }
};

}  // namespace shelfpick
