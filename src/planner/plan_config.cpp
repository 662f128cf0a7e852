#include "planner/plan_config.hpp"

#include "common/error.hpp"
#include "perception/learned.hpp"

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

PlannerConfig front_end_config() {
  PlannerConfig c;
  c.verify.candidates = 3;
  return c;
}

PlannerConfig planner_config_from_json(const Json& j, const std::string& context, PlannerConfig c) {
  JsonReader r(j, context);
  if (r.has("segmentation")) {
    const JsonReader s = r.child("segmentation");
    perception::SegmenterConfig& g = c.segmenter;
    read_box(s, "workspace", g.workspace);
    g.smooth_radius_px = s.int_in("smooth_radius_px", g.smooth_radius_px, -1, 50);
    g.smooth_range_mm = s.number_in("smooth_range_mm", g.smooth_range_mm, 0, 1000, "mm");
    g.smoothness_deg = s.number_in("smoothness_deg", g.smoothness_deg, 0, 180, "deg");
    g.curvature = s.number_in("curvature", g.curvature, 0, 10);
    g.neighbours = s.int_in("neighbours", g.neighbours, 1, 1000);
    g.min_cluster = s.int_in("min_cluster", g.min_cluster, 1, 10000000);
    g.jump_mm = s.number_in("jump_mm", g.jump_mm, 0, 1000, "mm");
    g.min_face_pixels = s.int_in("min_face_pixels", g.min_face_pixels, 0, 10000000);
    g.adjacency_mm = s.number_in("adjacency_mm", g.adjacency_mm, 0, 1000, "mm");
    g.max_gap_px = s.int_in("max_gap_px", g.max_gap_px, 0, 1000);
    g.box_edge_tolerance_deg =
        s.number_in("box_edge_tolerance_deg", g.box_edge_tolerance_deg, 0, 90, "deg");
    g.coplanar_mm = s.number_in("coplanar_mm", g.coplanar_mm, 0, 1000, "mm");
    g.planarity_mm = s.number_in("planarity_mm", g.planarity_mm, 0, 1000, "mm");
    g.split_rms_mm = s.number_in("split_rms_mm", g.split_rms_mm, 0, 1000, "mm");
    g.min_segment_pixels = s.int_in("min_segment_pixels", g.min_segment_pixels, 0, 10000000);
    g.recover_mm = s.number_in("recover_mm", g.recover_mm, 0, 1000, "mm");
    g.fill_no_return_px = s.number_in("fill_no_return_px", g.fill_no_return_px, 0, 1000, "px");
    g.max_width_px = s.int_in("max_width_px", g.max_width_px, 0, 100000);
    g.max_height_px = s.int_in("max_height_px", g.max_height_px, 0, 100000);
    g.working_focal_px = s.number_in("working_focal_px", g.working_focal_px, -1, 100000, "px");
    g.counts_focal_px = s.number_in("counts_focal_px", g.counts_focal_px, 0, 100000, "px");
    g.band_join_fraction = s.number_in("band_join_fraction", g.band_join_fraction, 0, 1);
    g.hole_rim_mm = s.number_in("hole_rim_mm", g.hole_rim_mm, 0, 1000, "mm");
    g.max_hole_fraction = s.number_in("max_hole_fraction", g.max_hole_fraction, 0, 1);
    g.shadow_fill_px = s.int_in("shadow_fill_px", g.shadow_fill_px, 0, 100000);
    g.box_size_tolerance_mm =
        s.number_in("box_size_tolerance_mm", g.box_size_tolerance_mm, 0.1, 100, "mm");
    if (s.has("projector"))
      g.projector =
          perception::parse_projector_side(s.string("projector", "none"), s.where("projector"));
    g.fill_enclosed_holes = s.boolean("fill_enclosed_holes", g.fill_enclosed_holes);
    if (s.has("backend"))
      g.backend = perception::parse_segmenter_backend(s.string("backend", "region-growing"),
                                                      s.where("backend"));
    g.shelf_remnant_mm = s.number_in("shelf_remnant_mm", g.shelf_remnant_mm, 0, 1000, "mm");
    g.learned_boundaries = s.boolean("learned_boundaries", g.learned_boundaries);
    g.boundary_cut = s.number_in("boundary_cut", g.boundary_cut, 0.01, 0.99);
    g.boundary_join = s.number_in("boundary_join", g.boundary_join, 0, 0.99);
    g.box_fill = s.number_in("box_fill", g.box_fill, 0, 1);
    g.seam_mm = s.number_in("seam_mm", g.seam_mm, 0, 100, "mm");
    g.seam_fraction = s.number_in("seam_fraction", g.seam_fraction, 0.01, 1);
    g.seam_min_width_mm = s.number_in("seam_min_width_mm", g.seam_min_width_mm, 1, 1000, "mm");
    if (s.has("model") ||
        ((g.backend == perception::SegmenterBackend::kLearned || g.learned_boundaries) &&
         !g.learned)) {
      const std::string path = s.string("model", perception::default_segmenter_path().string());
      if (!g.learned || g.learned->path() != path)
        g.learned = std::make_shared<const perception::LearnedSegmenter>(path);
    }
    g.lccp_voxel_mm = s.number_in("lccp_voxel_mm", g.lccp_voxel_mm, 0.1, 100, "mm");
    g.lccp_seed_mm = s.number_in("lccp_seed_mm", g.lccp_seed_mm, 0.2, 1000, "mm");
    g.lccp_concavity_deg = s.number_in("lccp_concavity_deg", g.lccp_concavity_deg, 0.1, 89, "deg");
    s.finish();
  }
  if (r.has("feasibility")) {
    const JsonReader f = r.child("feasibility");
    FeasibilityConfig& q = c.feasibility;
    q.suction_diameter = f.number_in("suction_diameter_m", q.suction_diameter, 0.001, 0.5, "m");
    q.rod_diameter = f.number_in("rod_diameter_m", q.rod_diameter, 0.001, 0.5, "m");
    q.metric_faces = f.boolean("metric_faces", q.metric_faces);
    q.face_plane_tolerance =
        f.number_in("face_plane_tolerance_m", q.face_plane_tolerance, 0, 0.05, "m");
    q.face_edge_gap_px = f.int_in("face_edge_gap_px", q.face_edge_gap_px, 0, 10);
    q.min_tool_distance = f.number_in("min_tool_distance_m", q.min_tool_distance, 0, 1, "m");
    q.front_face_max_tilt_deg =
        f.number_in("front_face_max_tilt_deg", q.front_face_max_tilt_deg, 0, 89, "deg");
    q.check_tool_paths = f.boolean("check_tool_paths", q.check_tool_paths);
    q.path_min_points = f.int_in("path_min_points", q.path_min_points, 1, 10000000);
    q.top_face_max_tilt_deg =
        f.number_in("top_face_max_tilt_deg", q.top_face_max_tilt_deg, 0, 90, "deg");
    q.block_margin = f.number_in("block_margin_m", q.block_margin, 0, 1, "m");
    q.block_contact = f.number_in("block_contact_m", q.block_contact, 0, 1, "m");
    q.block_rise = f.number_in("block_rise_m", q.block_rise, 0, 1, "m");
    q.block_min_points = f.int_in("block_min_points", q.block_min_points, 1, 10000000);
    q.block_min_wedge_points =
        f.int_in("block_min_wedge_points", q.block_min_wedge_points, 1, 10000000);
    read_box(f, "tool_workspace", q.tool_workspace);
    q.by_estimate = f.string("by_estimate", q.by_estimate);
    q.estimate_block_depth =
        f.number_in("estimate_block_depth_m", q.estimate_block_depth, 0, 0.05, "m");
    f.finish();
  }
  if (r.has("verify")) {
    const JsonReader v = r.child("verify");
    VerifyConfig& q = c.verify;
    q.candidates = v.int_in("candidates", q.candidates, 0, 100);
    q.max_candidates = v.int_in("max_candidates", q.max_candidates, 0, 200);
    q.margin = v.number_in("margin", q.margin, 0, 1);
    q.time_budget_ms = v.number_in("time_budget_ms", q.time_budget_ms, 0, 60000, "ms");
    q.deadline_ms = v.number_in("deadline_ms", q.deadline_ms, 0, 600000, "ms");
    q.hypotheses.spread = v.string("spread", q.hypotheses.spread);
    q.fit.enabled = v.boolean("fit", q.fit.enabled);
    q.completion.enabled = v.boolean("hidden_boxes", q.completion.enabled);
    q.hypotheses.count = v.int_in("hypotheses", q.hypotheses.count, 1, 64);
    q.hypotheses.position_sigma_m =
        v.number_in("position_sigma_m", q.hypotheses.position_sigma_m, 0, 0.049, "m");
    q.hypotheses.yaw_sigma_deg =
        v.number_in("yaw_sigma_deg", q.hypotheses.yaw_sigma_deg, 0, 29, "deg");
    q.settle_time_s = v.number_in("settle_time_s", q.settle_time_s, 0, 10, "s");
    q.settle = v.string("settle", q.settle);
    q.held.free_time = v.number_in("rest_time_s", q.held.free_time, 0, 10, "s");
    q.max_risk = v.number_in("max_risk", q.max_risk, 0, 1);
    q.max_settle_motion_m = v.number_in("max_settle_motion_m", q.max_settle_motion_m, 0, 1, "m");
    q.threads = v.int_in("threads", q.threads, 1, 64);
    q.seed = static_cast<std::uint64_t>(v.int_in("seed", static_cast<int>(q.seed), 0, 2147483647));
    q.estimate.size_tolerance_m =
        v.number_in("size_tolerance_m", q.estimate.size_tolerance_m, 0, 0.099, "m");
    q.extraction.require_access =
        v.boolean("check_access", q.extraction.require_access != 0) ? 1 : 0;
    v.finish();
  }
  c.threshold = r.number_in("threshold", c.threshold, 0, 1);
  c.max_risk = r.number_in("max_risk", c.max_risk, 0, 1);
  c.score_infeasible = r.boolean("score_infeasible", c.score_infeasible);
  c.ranking = r.string("ranking", c.ranking);
  if (r.has("outcome_risk")) {
    const JsonReader o = r.child("outcome_risk");
    OutcomeRisk& q = c.outcome_risk;
    q.collapse = o.boolean("collapse", q.collapse);
    q.blocked = o.boolean("blocked", q.blocked);
    q.unreachable = o.boolean("unreachable", q.unreachable);
    q.rc_weight = o.number_in("rc_weight", q.rc_weight, 0, 1000);
    o.finish();
  }
  if (r.has("scoring_view")) {
    const std::string v = r.string("scoring_view", "training");
    if (v != "training" && v != "photo")
      throw Error(r.where("scoring_view") + ": must be \"training\" or \"photo\", got \"" + v +
                  "\"");
    c.score_in_training_view = v == "training";
  }
  if (r.has("training_camera"))
    c.training_camera =
        camera_from_json(r.raw("training_camera"), r.where("training_camera"), c.training_camera);
  r.finish();
  c.validate(context);
  return c;
}

PlannerConfig planner_config_from_file(const std::filesystem::path& path, PlannerConfig base) {
  return planner_config_from_json(read_json_file(path), path.string(), std::move(base));
}

/// Every setting but the learned segmenter's model file.
static Json settings_json(const PlannerConfig& c);

Json to_json(const PlannerConfig& c) {
  Json j = settings_json(c);
  if (c.segmenter.learned) j["segmentation"]["model"] = c.segmenter.learned->path().string();
  return j;
}

static Json settings_json(const PlannerConfig& c) {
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
            {"fill_no_return_px", g.fill_no_return_px},
            {"max_width_px", g.max_width_px},
            {"max_height_px", g.max_height_px},
            {"working_focal_px", g.working_focal_px},
            {"counts_focal_px", g.counts_focal_px},
            {"band_join_fraction", g.band_join_fraction},
            {"hole_rim_mm", g.hole_rim_mm},
            {"max_hole_fraction", g.max_hole_fraction},
            {"projector", perception::projector_side_name(g.projector)},
            {"shadow_fill_px", g.shadow_fill_px},
            {"fill_enclosed_holes", g.fill_enclosed_holes},
            {"box_size_tolerance_mm", g.box_size_tolerance_mm},
            {"backend", perception::segmenter_backend_name(g.backend)},
            {"shelf_remnant_mm", g.shelf_remnant_mm},
            {"learned_boundaries", g.learned_boundaries},
            {"boundary_cut", g.boundary_cut},
            {"boundary_join", g.boundary_join},
            {"box_fill", g.box_fill},
            {"seam_mm", g.seam_mm},
            {"seam_fraction", g.seam_fraction},
            {"seam_min_width_mm", g.seam_min_width_mm},
            {"lccp_voxel_mm", g.lccp_voxel_mm},
            {"lccp_seed_mm", g.lccp_seed_mm},
            {"lccp_concavity_deg", g.lccp_concavity_deg}}},
          {"feasibility",
           {{"suction_diameter_m", q.suction_diameter},
            {"rod_diameter_m", q.rod_diameter},
            {"metric_faces", q.metric_faces},
            {"face_plane_tolerance_m", q.face_plane_tolerance},
            {"face_edge_gap_px", q.face_edge_gap_px},
            {"min_tool_distance_m", q.min_tool_distance},
            {"front_face_max_tilt_deg", q.front_face_max_tilt_deg},
            {"check_tool_paths", q.check_tool_paths},
            {"path_min_points", q.path_min_points},
            {"top_face_max_tilt_deg", q.top_face_max_tilt_deg},
            {"block_margin_m", q.block_margin},
            {"block_contact_m", q.block_contact},
            {"block_rise_m", q.block_rise},
            {"block_min_points", q.block_min_points},
            {"block_min_wedge_points", q.block_min_wedge_points},
            {"tool_workspace", box_json(q.tool_workspace)}}},
          {"verify",
           {{"candidates", c.verify.candidates},
            {"max_candidates", c.verify.max_candidates},
            {"margin", c.verify.margin},
            {"time_budget_ms", c.verify.time_budget_ms},
            {"deadline_ms", c.verify.deadline_ms},
            {"spread", c.verify.hypotheses.spread},
            {"fit", c.verify.fit.enabled},
            {"hidden_boxes", c.verify.completion.enabled},
            {"hypotheses", c.verify.hypotheses.count},
            {"position_sigma_m", c.verify.hypotheses.position_sigma_m},
            {"yaw_sigma_deg", c.verify.hypotheses.yaw_sigma_deg},
            {"settle", c.verify.settle},
            {"rest_time_s", c.verify.held.free_time},
            {"settle_time_s", c.verify.settle_time_s},
            {"max_risk", c.verify.max_risk},
            {"max_settle_motion_m", c.verify.max_settle_motion_m},
            {"threads", c.verify.threads},
            {"seed", c.verify.seed},
            {"size_tolerance_m", c.verify.estimate.size_tolerance_m},
            {"check_access", c.verify.extraction.require_access != 0}}},
          {"threshold", c.threshold},
          {"max_risk", c.max_risk},
          {"score_infeasible", c.score_infeasible},
          {"ranking", c.ranking},
          {"outcome_risk",
           {{"collapse", c.outcome_risk.collapse},
            {"blocked", c.outcome_risk.blocked},
            {"unreachable", c.outcome_risk.unreachable},
            {"rc_weight", c.outcome_risk.rc_weight}}},
          {"scoring_view", c.score_in_training_view ? "training" : "photo"},
          {"training_camera", shelfpick::to_json(c.training_camera)}};
}

}  // namespace shelfpick::planner
