// Error type for every bad input: one line naming the input and what is wrong.
#pragma once

#include <stdexcept>
#include <string>

namespace shelfpick {

/// Thrown for invalid user input (files, config values, ids, requests).
/// The message is a single line meant to be shown to the user as is.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

}  // namespace shelfpick
