#include <cmath>
#include <cstdio>
#include <limits>

#include "smodp/dds/checks.h"

namespace smodp::dds {

std::string bounded_text(std::string_view s, size_t max) {
  if (max < 8) max = 8;
  size_t keep = s.size();
  const bool cut = s.size() > max;
  if (cut) {
    keep = max - 3;
    // Back off to the start of a UTF-8 character (continuation bytes are 10xxxxxx).
    while (keep > 0 && (static_cast<unsigned char>(s[keep]) & 0xC0) == 0x80) --keep;
  }
  std::string out(s.substr(0, keep));
  for (char& c : out) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) c = '?';
  }
  if (cut) out += "...";
  return out;
}

namespace {

// Index in `names` of joint `want`, or -1.
int find_joint(const char* const* names, uint32_t n, const std::string& want) {
  for (uint32_t k = 0; k < n; ++k)
    if (names[k] && want == names[k]) return static_cast<int>(k);
  return -1;
}

}  // namespace

std::string check_joint_state(const char* const* names, uint32_t n_names, const double* position,
                              uint32_t n_position, const std::vector<std::string>& joint_names,
                              int proprio_dim, float* out) {
  if (n_position > 0 && !position) return "position is null";
  if (joint_names.empty()) {
    if (n_position != static_cast<uint32_t>(proprio_dim))
      return "position has " + std::to_string(n_position) + " values, proprio_dim is " +
             std::to_string(proprio_dim);
  } else if (n_names != n_position || (n_names > 0 && !names)) {
    return "name and position lengths differ";
  }
  for (int i = 0; i < proprio_dim; ++i) {
    int src = i;
    if (!joint_names.empty()) {
      src = find_joint(names, n_names, joint_names[i]);
      if (src < 0) return "no joint named '" + bounded_text(joint_names[i], kMaxQuotedBytes) + "'";
    }
    const double v = position[src];
    if (!std::isfinite(v)) return "position[" + std::to_string(src) + "] is not finite";
    // A finite double beyond float's range would reach the policy as an infinity (found by
    // fuzz_node_checks; tests/fuzz/regressions/fuzz_node_checks/joint_out_of_float_range).
    if (std::fabs(v) > std::numeric_limits<float>::max())
      return "position[" + std::to_string(src) + "] is out of float range";
    out[i] = static_cast<float>(v);
  }
  return "";
}

std::string describe_unknown_task(std::string_view text, size_t table_size) {
  return "unknown task '" + bounded_text(text, kMaxQuotedBytes) + "' (" +
         std::to_string(text.size()) + " bytes; the model has " + std::to_string(table_size) +
         " tasks)";
}

bool LogLimiter::allow(const char* reason, uint64_t* suppressed) {
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> lk(mu_);
  Entry& e = entries_[reason];
  if (e.any && now - e.last < interval_) {
    e.suppressed++;
    return false;
  }
  *suppressed = e.suppressed;
  e.suppressed = 0;
  e.last = now;
  e.any = true;
  return true;
}

void LogLimiter::log(const char* reason, const std::string& text) {
  uint64_t left_out = 0;
  if (!allow(reason, &left_out)) return;
  const std::string line = bounded_text(text);
  if (left_out > 0)
    std::fprintf(stderr, "smodp node: %s (%llu more '%s' lines left out)\n", line.c_str(),
                 static_cast<unsigned long long>(left_out), reason);
  else
    std::fprintf(stderr, "smodp node: %s\n", line.c_str());
}

bool PublishSchedule::due(int64_t now_ns, bool changed) {
  if (now_ns >= next_) {
    next_ = now_ns + period_;
    early_used_ = false;
    return true;
  }
  if (changed && !early_used_) {
    early_used_ = true;
    return true;
  }
  return false;
}

}  // namespace smodp::dds
