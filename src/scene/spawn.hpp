// Random initial placement of a pile (before the physics settles it).
#pragma once

#include "common/rng.hpp"
#include "scene/object_set.hpp"
#include "scene/scene.hpp"

namespace shelfpick {

/// How the boxes of a pile are arranged before the physics settles them (docs/piles.md).
///  flat    lying on their largest face, back faces at the back wall (within depth_spread)
///  spread  as flat, back faces anywhere within depth_spread (0.1 m when depth_spread is 0)
///  upright standing on their smallest or middle face, anywhere in depth
///  leaning upright and tilted against the back wall, a side wall or the box before them
///  books   one row of upright boxes side by side, thin side across, at the back wall;
///          the last one may lean on the row
///  mixed   every box draws flat, upright or leaning, anywhere in depth
inline const char* const kPileStyles[] = {"flat", "spread", "upright", "leaning", "books", "mixed"};
bool is_pile_style(const std::string& style);

struct PileConfig {
  std::string style = "flat";
  /// Boxes per pile: drawn uniformly in [min_objects, num_objects]; min_objects 0 means
  /// exactly num_objects.
  int num_objects = 6;
  int min_objects = 0;
  /// Yaw drawn uniformly in [-range, range]. Small by default: boxes on a shelf face the
  /// front, where the suction cup and the camera are (docs/physics.md has the measurements).
  double yaw_range_deg = 5;
  double tilt_range_deg = 0;   ///< roll and pitch drawn uniformly in [-range, range]
  double wall_margin = 0.005;  ///< min. gap between a spawned box and the walls, m
  /// Vertical gap between consecutive spawned boxes (and below the first), m. The drop
  /// interval is the set's largest vertical extent (at the worst tilt) plus this gap.
  double drop_gap = 0.010;
  /// Largest fraction of a box's footprint that may lie over the footprints of the boxes
  /// spawned before it (1 = positions fully uniform). Positions are redrawn up to
  /// `placement_tries` times; the least-overlapping draw is kept when none meets the limit.
  double max_overlap = 0.25;
  int placement_tries = 30;
  /// Boxes' back faces lie at most this far in front of the back wall (plus wall_margin), m;
  /// a value >= the shelf depth places them anywhere in depth. 0 (default): goods pushed to
  /// the back, so no box hides behind another and none is pushed out by a target behind it.
  double depth_spread = 0.0;
  /// Tilt from the vertical of a leaning box, drawn uniformly in [lean_min, lean_max] degrees.
  double lean_min_deg = 8;
  double lean_max_deg = 25;
  /// Fraction of upright boxes that stand on their middle face (the rest on the smallest).
  double upright_middle_fraction = 0.3;
};

/// The effective depth spread of a config (style spread with 0: 0.1 m).
double effective_depth_spread(const PileConfig& config);

/// Check that the object set and pile config can be spawned in this shelf (every box fits,
/// N boxes fit one above another). Throws Error naming `context` otherwise.
void check_pile_fits(const ObjectSet& set, const Shelf& shelf, const PileConfig& config,
                     const std::string& context);

/// Height between consecutive spawned boxes (even intervals), m.
double drop_interval(const ObjectSet& set, const PileConfig& config);

/// Boxes drawn from the set. flat and spread: one above another at even height intervals
/// (drop_interval), with random x, y inside the shelf and random orientation. The other
/// styles drop every box just above what lies under its footprint; a box that would not fit
/// below the shelf's top is left out (the pile has fewer boxes). The scene's `style` is set.
Scene spawn_pile(const ObjectSet& set, const Shelf& shelf, const Material& material,
                 const PileConfig& config, Rng& rng);

}  // namespace shelfpick
