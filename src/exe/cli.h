// Shared by the command files: flag parsing with our exit codes, and the
// Ctrl-C flag that long commands poll.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <csignal>
#include <vector>

#include "lapose/pixel_detection/pixel_detection.h"

namespace lapose {

// CLI11 prints its own message for bad flags; map to our exit codes.
inline int ParseOrExit(CLI::App& app, int argc, char** argv, bool* exit_now) {
  *exit_now = false;
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    *exit_now = true;
    return app.exit(e);
  }
  return 0;
}

// --detector-input W H: the heatmap network's input size (DetectorOptions).
inline void AddDetectorInputFlag(CLI::App& app, DetectorOptions* d) {
  app.add_option_function<std::vector<int>>(
         "--detector-input",
         [d](const std::vector<int>& v) {
           d->input_width = v[0];
           d->input_height = v[1];
         },
         "run the heatmap network at W H px (multiples of 16) instead of its own input size")
      ->expected(2);
}

inline std::atomic<bool>& CancelFlag() {
  static std::atomic<bool> flag{false};
  return flag;
}

// SIGINT/SIGTERM set CancelFlag(); the command finishes cleanly.
inline void InstallCancelHandler() {
  auto handler = [](int) { CancelFlag() = true; };
  std::signal(SIGINT, handler);
  std::signal(SIGTERM, handler);
}

}  // namespace lapose
