// Errors that lapose reports to its user.
//
// Two kinds of failure, as in COLMAP: a user's bad input (option, file, config)
// is an InputError whose message says what was wrong, where, and what to do; the
// CLI prints it and exits non-zero. A broken programmer invariant is a
// std::logic_error. The library never calls exit().
#pragma once

#include <stdexcept>
#include <string>

namespace lapose {

class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace lapose
