// Stage 4: joins. Which faces are one box: faces meet at convex 90-degree edges, or are one
// plane (flush pieces, or cut apart by an occluder). Candidate joins are taken longest contact
// first, refusing any that would give a box two faces in one direction or faces at an oblique
// angle; then single-face objects cut in two are joined, and a face shared by two boxes' flush
// fronts is split between them.
#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <set>

#include "perception/stages.hpp"

namespace shelfpick::perception::stages {

namespace {

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int i) { return parent[i] == i ? i : parent[i] = find(parent[i]); }
  void join(int a, int b) { parent[find(a)] = find(b); }
};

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

/// Where two faces touch: pixel pairs along their boundary (across up to max_gap_px unlabelled
/// pixels), how many of them lie on both planes, and how many are flush.
struct Contact {
  int touching = 0, on_both = 0, flush = 0;
  Vec3 boundary_sum;
};
using Contacts = std::map<std::pair<int, int>, Contact>;

/// Each pixel's face, a small face's pixels counted as its host's (-1 none).
cv::Mat hosted_labels(const cv::Mat& label, const std::vector<int>& host) {
  cv::Mat face_of(label.size(), CV_32SC1, cv::Scalar(-1));
  for (int v = 0; v < label.rows; ++v)
    for (int u = 0; u < label.cols; ++u) {
      const int l = label.at<int>(v, u);
      face_of.at<int>(v, u) = l < 0 ? -1 : host[l];
    }
  return face_of;
}

/// Faces of one box meet at a convex edge: along their shared boundary the points lie on both
/// faces' planes (the edge is the planes' intersection), the normals are 90 degrees apart
/// (within `box_edge_tolerance_deg`), and each face lies behind the other's plane. Touching
/// parallel faces are one face only when flush (directly adjacent and on one plane).
Contacts face_contacts(const cv::Mat& face_of, const std::vector<Face>& faces,
                       const cv::Mat& points, const SegmenterConfig& cfg) {
  const cv::Mat& label = face_of;
  Contacts contacts;
  const double adj = cfg.adjacency_mm / 1000.0, on_plane = adj;
  const double flush_tol = cfg.coplanar_mm / 1000.0;
  auto plane_dist = [&](const Face& f, const cv::Vec3f& p) {
    return std::abs((to_vec(p) - f.centroid).dot(f.normal));
  };
  // Pixels of a small face count as its host's. Neighbours to the right and below, across up
  // to max_gap_px unlabelled pixels (creases).
  auto host_of = [&](int v, int u) { return face_of.at<int>(v, u); };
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
  return contacts;
}

/// A candidate join of two faces, with the length of their contact.
struct Join {
  int touching;
  std::pair<int, int> faces;
  bool flush;  ///< one plane split by region growing; else a box edge
};

/// The contacts that may join two faces: a flush piece of one plane, or a convex box edge.
/// `flush_pairs` receives the flush ones.
std::vector<Join> candidate_joins(const Contacts& contacts, const cv::Mat& face_of,
                                  const std::vector<Face>& faces, const cv::Mat& points,
                                  const SegmenterConfig& cfg,
                                  std::set<std::pair<int, int>>& flush_pairs) {
  const cv::Mat& label = face_of;
  auto host_of = [&](int v, int u) { return face_of.at<int>(v, u); };
  const double adj = cfg.adjacency_mm / 1000.0;
  const double cos_merge = std::sin(cfg.box_edge_tolerance_deg * kDeg);
  const double cos_coplanar = std::cos(2 * cfg.smoothness_deg * kDeg);
  std::vector<Join> joins;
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
  return joins;
}

}  // namespace

FaceGroups group_faces(cv::Mat& label, std::vector<Face>& faces, std::vector<int>& host,
                       const cv::Mat& points, const SegmenterConfig& cfg) {
  const int count = static_cast<int>(faces.size());
  const cv::Mat face_of = hosted_labels(label, host);
  const double cos_coplanar = std::cos(2 * cfg.smoothness_deg * kDeg);
  std::set<std::pair<int, int>> flush_pairs;
  std::vector<Join> joins = candidate_joins(face_contacts(face_of, faces, points, cfg), face_of,
                                            faces, points, cfg, flush_pairs);
  UnionFind uf(count);
  // Joins, longest contact first. A box's faces are parallel or perpendicular to each other,
  // and it shows at most one face per direction: two groups are two boxes if joining them would
  // put two faces at an oblique angle (beyond twice `box_edge_tolerance_deg` from 90 degrees)
  // or two parallel faces (e.g. two boxes whose top faces are one plane) in one box, unless the
  // two are one plane: flush, or cut in two by an occluder in front of it. A flush join (one
  // face grown as pieces, as under depth noise) is refused only for parallel faces that are not
  // on one plane.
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
  return {group, groups};
}

}  // namespace shelfpick::perception::stages
