// The node's checks of untrusted input and the bounds on what it says about it. Free of DDS
// types so that the fuzzers (tests/fuzz) drive exactly the code the node runs.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace smodp::dds {

// Every text field the node publishes (heartbeat, diagnostics, chunk `task`) and every line
// it logs is at most this many bytes: one oversized instruction must not make every later
// message as large as itself.
constexpr size_t kMaxTextBytes = 256;
// Input text quoted inside a rejection reason (an unknown task, an encoding) is cut shorter
// still, so the reason keeps room for what is wrong with it.
constexpr size_t kMaxQuotedBytes = 64;

// `s` cut to at most `max` bytes (max >= 8) at a UTF-8 character boundary, with "..." at the
// end when something was cut; bytes below 0x20 and 0x7f become '?', so a hostile text cannot
// move a terminal's cursor when logged.
std::string bounded_text(std::string_view s, size_t max = kMaxTextBytes);

// A sensor_msgs/JointState's names and positions, checked against the node's configuration:
// without `joint_names` the positions must be exactly `proprio_dim` values; with them, each
// named joint is looked up. Writes the proprio vector to `out` (proprio_dim floats) and
// returns "" when valid, otherwise why not (bounded). `names` entries may be null.
std::string check_joint_state(const char* const* names, uint32_t n_names, const double* position,
                              uint32_t n_position, const std::vector<std::string>& joint_names,
                              int proprio_dim, float* out);

// Why an unknown task was refused, with the task text quoted and bounded.
std::string describe_unknown_task(std::string_view text, size_t table_size);

// At most one line per `interval` for each reason; lines in between are counted and the
// next line that goes out says how many were left out. Thread-safe. The reasons are the
// node's own fixed words ("state", "rejected image", ...), so the map stays small.
class LogLimiter {
 public:
  explicit LogLimiter(std::chrono::steady_clock::duration interval = std::chrono::seconds(1))
      : interval_(interval) {}
  // Whether a line for `reason` may go out now; `*suppressed` is the count left out since
  // the last one that did.
  bool allow(const char* reason, uint64_t* suppressed);
  // Writes "smodp node: <text>" (bounded) to stderr if allowed.
  void log(const char* reason, const std::string& text);

 private:
  struct Entry {
    std::chrono::steady_clock::time_point last{};
    bool any = false;
    uint64_t suppressed = 0;
  };
  std::chrono::steady_clock::duration interval_;
  std::mutex mu_;
  std::map<std::string, Entry> entries_;
};

// When the next heartbeat or diagnostics goes out: every `period`, and once early within a
// period for a state or task change (so a robot waiting for its task to be taken does not
// wait a whole period). Rejected input never brings a publication forward, so whatever
// arrives a topic carries at most two messages per period, one when nothing changes.
class PublishSchedule {
 public:
  explicit PublishSchedule(int64_t period_ns) : period_(period_ns) {}
  bool due(int64_t now_ns, bool changed);

 private:
  int64_t period_;
  int64_t next_ = 0;
  bool early_used_ = false;
};

}  // namespace smodp::dds
