// p_C = 0 everywhere: the planner's segmentation and feasibility without the network (the
// random and heuristic policies, and the feasibility benchmark).
#pragma once

#include <memory>

#include "planner/planner.hpp"

namespace shelfpick::trial {

std::unique_ptr<planner::CandidateScorer> zero_scorer();

}  // namespace shelfpick::trial
