// One progress line for the simulator's long commands (collect, eval). On a terminal it is
// redrawn in place; in a log file (stderr not a tty) it prints a new line about every 5 % of
// the work and at the end, so a log holds a few lines instead of one per item.
#pragma once

#include <unistd.h>

#include <cstdarg>
#include <cstdio>

namespace smodp::sim {

class ProgressLine {
 public:
  ProgressLine(bool on, int total) : on_(on), tty_(::isatty(2) == 1), total_(total) {}

  // Prints the line for `done` of the total items when it is due; printf-style text.
  __attribute__((format(printf, 3, 4))) void update(int done, const char* fmt, ...) {
    if (!on_) return;
    const int every = total_ >= 20 ? total_ / 20 : 1;
    if (!tty_ && done % every != 0 && done != total_) return;
    std::fputs(tty_ ? "\r" : "", stderr);
    va_list args;
    va_start(args, fmt);
    std::vfprintf(stderr, fmt, args);
    va_end(args);
    std::fputs(tty_ ? "\x1b[K" : "\n", stderr);
    std::fflush(stderr);
    printed_ = true;
  }
  // Ends the redrawn line on a terminal.
  void finish() {
    if (on_ && tty_ && printed_) std::fputc('\n', stderr);
  }

 private:
  bool on_, tty_;
  int total_;
  bool printed_ = false;
};

}  // namespace smodp::sim
