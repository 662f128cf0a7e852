#include "scene/mjcf.hpp"

#include <cmath>
#include <cstdio>
#include <sstream>

namespace shelfpick {

double dampratio_for_restitution(double restitution) {
  if (restitution <= 0) return 1.0;
  const double l = std::log(restitution);
  return -l / std::sqrt(M_PI * M_PI + l * l);
}

std::string object_name(int id) { return "obj" + std::to_string(id); }

namespace {

/// Exact decimal form of a double (17 significant digits round-trip).
std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}
std::string vec(double a, double b, double c) { return num(a) + " " + num(b) + " " + num(c); }

const char* kColours[] = {"0.90 0.60 0.20 1", "0.30 0.60 0.90 1", "0.60 0.80 0.30 1",
                          "0.85 0.40 0.60 1", "0.95 0.85 0.30 1", "0.50 0.45 0.85 1",
                          "0.30 0.80 0.75 1", "0.80 0.30 0.30 1"};

}  // namespace

std::string to_mjcf(const Scene& scene, const PhysicsSettings& p) {
  const Shelf& s = scene.shelf;
  const Material& m = scene.material;
  const double dampratio =
      p.contact_dampratio > 0 ? p.contact_dampratio : dampratio_for_restitution(m.restitution);
  std::ostringstream x;
  x << "<mujoco model=\"shelfpick\">\n"
    << "  <!-- shelf frame: origin front-centre of the floor, x across, y into the shelf, z up "
       "-->\n"
    << "  <compiler angle=\"radian\" autolimits=\"true\"/>\n"
    << "  <option timestep=\"" << num(p.timestep) << "\" gravity=\"0 0 " << num(-p.gravity)
    << "\" solver=\"" << p.solver << "\" cone=\"" << p.cone << "\" iterations=\"" << p.iterations
    << "\" tolerance=\"" << num(p.tolerance) << "\" noslip_iterations=\"" << p.noslip_iterations
    << "\"/>\n"
    << "  <visual><global offwidth=\"1024\" offheight=\"1024\"/></visual>\n"
    << "  <default>\n"
    << "    <geom type=\"box\" condim=\"3\" friction=\"" << num(m.static_friction)
    << " 0.005 0.0001\" solref=\"" << num(p.contact_timeconst) << " " << num(dampratio)
    << "\" solimp=\"" << vec(p.solimp_dmin, p.solimp_dmax, p.solimp_width) << "\"/>\n"
    << "  </default>\n"
    << "  <worldbody>\n"
    << "    <light pos=\"0 -1 1\" dir=\"0 1 -1\" directional=\"true\"/>\n"
    << "    <camera name=\"front\" pos=\"0 -0.6 0.2\" xyaxes=\"1 0 0 0 0 1\"/>\n";
  const std::string shelf_attr = " contype=\"" + std::to_string(kShelfBits) + "\" conaffinity=\"" +
                                 std::to_string(kShelfBits) + "\" rgba=\"0.75 0.7 0.6 1\"";
  for (const ShelfPanel& panel : shelf_panels(s))
    x << "    <geom name=\"" << panel.name << "\" pos=\""
      << vec(panel.centre.x, panel.centre.y, panel.centre.z) << "\" size=\""
      << vec(panel.half_size.x, panel.half_size.y, panel.half_size.z) << "\"" << shelf_attr
      << "/>\n";
  // The room floor below the shelf: boxes that leave the shelf stop there.
  x << "    <geom name=\"room_floor\" type=\"plane\" pos=\"0 0 " << num(-p.room_floor_depth)
    << "\" size=\"2 2 0.1\"" << shelf_attr << "/>\n";
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    const auto& o = scene.objects[i];
    const auto& q = o.pose.orientation;
    const auto& c = o.pose.position;
    const std::string name = object_name(static_cast<int>(i));
    // Three world-aligned slides (qpos = the centre in the shelf frame, through `ref`) and a
    // ball joint (identity at the scene's pose; the geom carries the orientation): the same
    // motion as a free joint, with dofs that the extraction can make rigid one by one.
    x << "    <body name=\"" << name << "\" pos=\"" << vec(c.x, c.y, c.z) << "\">\n"
      << "      <joint name=\"" << name << "_x\" type=\"slide\" axis=\"1 0 0\" ref=\"" << num(c.x)
      << "\"/>\n"
      << "      <joint name=\"" << name << "_y\" type=\"slide\" axis=\"0 1 0\" ref=\"" << num(c.y)
      << "\"/>\n"
      << "      <joint name=\"" << name << "_z\" type=\"slide\" axis=\"0 0 1\" ref=\"" << num(c.z)
      << "\"/>\n"
      << "      <joint name=\"" << name << "_rot\" type=\"ball\"/>\n"
      << "      <geom name=\"" << name << "\" quat=\"" << num(q.w) << " " << vec(q.x, q.y, q.z)
      << "\" size=\"" << vec(o.size.x / 2, o.size.y / 2, o.size.z / 2) << "\" density=\""
      << num(m.density) << "\" contype=\"" << kObjectBits << "\" conaffinity=\"" << kObjectBits
      << "\" rgba=\"" << kColours[i % (sizeof kColours / sizeof *kColours)] << "\"/>\n"
      << "    </body>\n";
  }
  x << "  </worldbody>\n</mujoco>\n";
  return x.str();
}

}  // namespace shelfpick
