// A progress line for long jobs: "collect  37/200 [=======>            ]  18%  2.3 ep/min  ETA 4m12s".
// On a terminal it redraws one line (\r); otherwise (CI logs, pipes) it prints a line per update.
// The rate and ETA count only the work done in this run (a resumed job's earlier items are shown as
// done but do not inflate the rate). Thread-safe.
#pragma once

#include <chrono>
#include <cstdio>
#include <mutex>
#include <string>

namespace spacevla::experiments {

class Progress {
 public:
  Progress(std::string label, int total, int already_done, std::FILE* out = stderr);
  // One more item finished; `note` (e.g. the episode's outcome) is printed with it.
  void advance(const std::string& note = {});
  void finish();
  static std::string format_duration(double seconds);  // "42s", "4m12s", "1h03m"

 private:
  void draw(const std::string& note);
  std::string label_;
  int total_, done_, start_done_;
  std::FILE* out_;
  bool tty_;
  std::chrono::steady_clock::time_point start_;
  std::mutex mutex_;
};

}  // namespace spacevla::experiments
