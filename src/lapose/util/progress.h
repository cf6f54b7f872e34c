// A progress line on stderr for long work ("generate 120/900 13.2 fps ETA 59 s").
// Redraws in place on a terminal, prints every 10 % otherwise (CI logs).
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace lapose {

class Progress {
 public:
  Progress(std::string label, int64_t total, bool enabled = true);
  void Update(int64_t done);
  void Finish();

 private:
  std::string label_;
  int64_t total_;
  bool enabled_;
  bool tty_;
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace lapose
