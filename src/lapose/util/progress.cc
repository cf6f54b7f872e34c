#include "lapose/util/progress.h"

#include <unistd.h>

#include <cstdio>

namespace lapose {

Progress::Progress(std::string label, int64_t total, bool enabled)
    : label_(std::move(label)), total_(total), enabled_(enabled), tty_(isatty(fileno(stderr)) != 0) {
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

void Progress::Update(int64_t done) {
  if (!enabled_ || total_ <= 0) return;
  const auto now = std::chrono::steady_clock::now();
  const double elapsed_s = std::chrono::duration<double>(now - start_).count();
  const double rate = elapsed_s > 0 ? done / elapsed_s : 0.0;
  const double eta_s = rate > 0 ? (total_ - done) / rate : 0.0;
  const int decile = static_cast<int>(10 * done / total_);
  if (tty_) {
    if (done != total_ && std::chrono::duration<double>(now - last_draw_).count() < 0.2) return;
    last_draw_ = now;
    std::fprintf(stderr, "\r%s %lld/%lld  %.1f/s  ETA %.0f s   ", label_.c_str(), static_cast<long long>(done),
                 static_cast<long long>(total_), rate, eta_s);
  } else if (decile != last_decile_) {
    last_decile_ = decile;
    std::fprintf(stderr, "%s %lld/%lld  %.1f/s  ETA %.0f s\n", label_.c_str(), static_cast<long long>(done),
                 static_cast<long long>(total_), rate, eta_s);
  }
}

void Progress::Finish() {
  if (enabled_ && tty_) std::fprintf(stderr, "\n");
}

}  // namespace lapose
