#include "planner/plan_config.hpp"

#include "common/error.hpp"

namespace shelfpick::planner {

namespace {

void read_box(const JsonReader& r, const std::string& key, perception::Workspace& w) {
  if (!r.has(key)) return;
  const JsonReader b = r.child(key);
  w.min = vec3_from_json(b.raw("min_m"), b.where("min_m"));
  w.max = vec3_from_json(b.raw("max_m"), b.where("max_m"));
  b.finish();
}

Json box_json(const perception::Workspace& w) {
  return {{"min_m", vec3_json(w.min)}, {"max_m", vec3_json(w.max)}};
}

}  // namespace

PlannerConfig planner_config_from_json(const Json& j, const std::string& context) {
  PlannerConfig c;
  JsonReader r(j, context);
  if (r.has("segmentation")) {
    const JsonReader s = r.child("segmentation");
    perception::SegmenterConfig& g = c.segmenter;
    read_box(s, "workspace", g.workspace);
    g.smooth_radius_px = static_cast<int>(s.integer("smooth_radius_px", g.smooth_radius_px));
    g.smooth_range_mm = s.number("smooth_range_mm", g.smooth_range_mm);
    g.smoothness_deg = s.number("smoothness_deg", g.smoothness_deg);
    g.curvature = s.number("curvature", g.curvature);
    g.neighbours = static_cast<int>(s.integer("neighbours", g.neighbours));
    g.min_cluster = static_cast<int>(s.integer("min_cluster", g.min_cluster));
    g.jump_mm = s.number("jump_mm", g.jump_mm);
    g.min_face_pixels = static_cast<int>(s.integer("min_face_pixels", g.min_face_pixels));
    g.adjacency_mm = s.number("adjacency_mm", g.adjacency_mm);
    g.max_gap_px = static_cast<int>(s.integer("max_gap_px", g.max_gap_px));
    g.box_edge_tolerance_deg = s.number("box_edge_tolerance_deg", g.box_edge_tolerance_deg);
    g.coplanar_mm = s.number("coplanar_mm", g.coplanar_mm);
    g.planarity_mm = s.number("planarity_mm", g.planarity_mm);
    g.split_rms_mm = s.number("split_rms_mm", g.split_rms_mm);
    g.min_segment_pixels = static_cast<int>(s.integer("min_segment_pixels", g.min_segment_pixels));
    g.recover_mm = s.number("recover_mm", g.recover_mm);
    g.fill_no_return_px = s.number("fill_no_return_px", g.fill_no_return_px);
    s.finish();
  }
  if (r.has("feasibility")) {
    const JsonReader f = r.child("feasibility");
    FeasibilityConfig& q = c.feasibility;
    q.suction_diameter = f.number("suction_diameter_m", q.suction_diameter);
    q.rod_diameter = f.number("rod_diameter_m", q.rod_diameter);
    q.min_tool_distance = f.number("min_tool_distance_m", q.min_tool_distance);
    q.top_face_max_tilt_deg = f.number("top_face_max_tilt_deg", q.top_face_max_tilt_deg);
    q.block_margin = f.number("block_margin_m", q.block_margin);
    q.block_contact = f.number("block_contact_m", q.block_contact);
    q.block_rise = f.number("block_rise_m", q.block_rise);
    q.block_min_points = static_cast<int>(f.integer("block_min_points", q.block_min_points));
    q.block_min_wedge_points =
        static_cast<int>(f.integer("block_min_wedge_points", q.block_min_wedge_points));
    read_box(f, "tool_workspace", q.tool_workspace);
    f.finish();
  }
  c.threshold = r.number("threshold", c.threshold);
  c.max_risk = r.number("max_risk", c.max_risk);
  c.score_infeasible = r.boolean("score_infeasible", c.score_infeasible);
  r.finish();
  c.validate(context);
  return c;
}

PlannerConfig planner_config_from_file(const std::filesystem::path& path) {
  return planner_config_from_json(read_json_file(path), path.string());
}

Json to_json(const PlannerConfig& c) {
  const perception::SegmenterConfig& g = c.segmenter;
  const FeasibilityConfig& q = c.feasibility;
  return {{"segmentation",
           {{"workspace", box_json(g.workspace)},
            {"smooth_radius_px", g.smooth_radius_px},
            {"smooth_range_mm", g.smooth_range_mm},
            {"smoothness_deg", g.smoothness_deg},
            {"curvature", g.curvature},
            {"neighbours", g.neighbours},
            {"min_cluster", g.min_cluster},
            {"jump_mm", g.jump_mm},
            {"min_face_pixels", g.min_face_pixels},
            {"adjacency_mm", g.adjacency_mm},
            {"max_gap_px", g.max_gap_px},
            {"box_edge_tolerance_deg", g.box_edge_tolerance_deg},
            {"coplanar_mm", g.coplanar_mm},
            {"planarity_mm", g.planarity_mm},
            {"split_rms_mm", g.split_rms_mm},
            {"min_segment_pixels", g.min_segment_pixels},
            {"recover_mm", g.recover_mm},
            {"fill_no_return_px", g.fill_no_return_px}}},
          {"feasibility",
           {{"suction_diameter_m", q.suction_diameter},
            {"rod_diameter_m", q.rod_diameter},
            {"min_tool_distance_m", q.min_tool_distance},
            {"top_face_max_tilt_deg", q.top_face_max_tilt_deg},
            {"block_margin_m", q.block_margin},
            {"block_contact_m", q.block_contact},
            {"block_rise_m", q.block_rise},
            {"block_min_points", q.block_min_points},
            {"block_min_wedge_points", q.block_min_wedge_points},
            {"tool_workspace", box_json(q.tool_workspace)}}},
          {"threshold", c.threshold},
          {"max_risk", c.max_risk},
          {"score_infeasible", c.score_infeasible}};
}

}  // namespace shelfpick::planner
