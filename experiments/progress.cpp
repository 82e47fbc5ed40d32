#include "progress.hpp"

#include <unistd.h>

#include <cmath>

namespace spacevla::experiments {

Progress::Progress(std::string label, int total, int already_done, std::FILE* out)
    : label_(std::move(label)), total_(total), done_(already_done), start_done_(already_done), out_(out),
      tty_(::isatty(::fileno(out)) != 0), start_(std::chrono::steady_clock::now()) {
  if (already_done > 0) draw("resuming: " + std::to_string(already_done) + " already complete");
}

std::string Progress::format_duration(double seconds) {
  const long s = std::lround(std::max(0.0, seconds));
  char text[32];
  if (s < 60) {
    std::snprintf(text, sizeof text, "%lds", s);
  } else if (s < 3600) {
    std::snprintf(text, sizeof text, "%ldm%02lds", s / 60, s % 60);
  } else {
    std::snprintf(text, sizeof text, "%ldh%02ldm", s / 3600, (s % 3600) / 60);
  }
  return text;
}

void Progress::advance(const std::string& note) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++done_;
  draw(note);
}

void Progress::finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (tty_) std::fputc('\n', out_);
  std::fflush(out_);
}

void Progress::draw(const std::string& note) {
  constexpr int kWidth = 24;
  const double elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const int fresh = done_ - start_done_;
  const double fraction = total_ > 0 ? static_cast<double>(done_) / total_ : 1.0;
  const int filled = static_cast<int>(fraction * kWidth);
  std::string bar(kWidth, ' ');
  for (int i = 0; i < filled; ++i) bar[i] = '=';
  if (filled < kWidth) bar[filled] = '>';
  char rate[64] = "";
  if (fresh > 0 && elapsed_s > 0) {
    const double per_min = 60.0 * fresh / elapsed_s;
    const double eta_s = (total_ - done_) * elapsed_s / fresh;
    std::snprintf(rate, sizeof rate, "  %.1f/min  ETA %s", per_min, format_duration(eta_s).c_str());
  }
  std::fprintf(out_, "%s%s %d/%d [%s] %3.0f%%%s%s%s%s", tty_ ? "\r\033[K" : "", label_.c_str(), done_, total_,
               bar.c_str(), 100.0 * fraction, rate, note.empty() ? "" : "  ", note.c_str(), tty_ ? "" : "\n");
  std::fflush(out_);
}

}  // namespace spacevla::experiments
