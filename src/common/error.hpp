// Error type for every bad input: one line naming the input and what is wrong.
#pragma once

#include <cstdio>
#include <stdexcept>
#include <string>

namespace shelfpick {

/// Thrown for invalid user input (files, config values, ids, requests).
/// The message is a single line meant to be shown to the user as is.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

/// A number for a message: shortest of %g (0.5, -1, 1e-05), not std::to_string's 6 decimals.
inline std::string number_text(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", value);
  return text;
}

}  // namespace shelfpick
