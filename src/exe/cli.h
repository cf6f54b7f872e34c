// Shared by the command files: flag parsing with our exit codes, and the
// Ctrl-C flag that long commands poll.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <csignal>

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
