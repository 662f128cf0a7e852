// `shelfpick export`: per-sample image files for people and other tools.
#pragma once

#include <filesystem>

#include "dataset/reader.hpp"

namespace shelfpick {

/// Write, for samples [first, first + count): sample_NNNNNN_depth.png (16-bit mm),
/// _extract.png, _support.png (0/255 masks), _label.png (class ids 0..3),
/// _preview.png (E green, S blue, C red over the depth) and export.jsonl (the records).
/// Returns the number of samples written.
std::size_t export_samples(const Dataset& data, const std::filesystem::path& out, std::size_t first,
                           std::size_t count);

}  // namespace shelfpick
