// trace.json: the event log in Chrome's trace event format, which chrome://tracing and
// Perfetto load. Complete ("X") events, timestamps and durations in microseconds from the
// first recorded event; one thread, where steps nest inside chunks and ops inside steps.
#include <algorithm>
#include <string>
#include <vector>

#include "profile.h"

namespace smodp::profile {

nlohmann::json chrome_trace(const runtime::Profiler& p, const std::string& model_name) {
  const runtime::ProfEvent* ev = p.events();
  const size_t n = p.event_count();
  std::vector<size_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = i;
  // By start, the enclosing (longer) event first, so viewers nest them without reordering.
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    if (ev[a].start_ns != ev[b].start_ns) return ev[a].start_ns < ev[b].start_ns;
    return ev[a].dur_ns > ev[b].dur_ns;
  });
  uint64_t t0 = n ? ev[order[0]].start_ns : 0;
  nlohmann::json events = nlohmann::json::array();
  events.push_back({{"name", "process_name"},
                    {"ph", "M"},
                    {"pid", 1},
                    {"tid", 1},
                    {"args", {{"name", "smodp " + model_name}}}});
  events.push_back({{"name", "thread_name"},
                    {"ph", "M"},
                    {"pid", 1},
                    {"tid", 1},
                    {"args", {{"name", "act()"}}}});
  for (size_t k : order) {
    const runtime::ProfEvent& e = ev[k];
    std::string name = runtime::to_string(e.op);
    if (e.op == runtime::ProfOp::kChunk) name += " " + std::to_string(e.chunk);
    if (e.op == runtime::ProfOp::kStep) name += " " + std::to_string(e.step);
    if (e.layer >= 0) name += " L" + std::to_string(e.layer);
    if (e.expert >= 0) name += "E" + std::to_string(e.expert);
    const char* cat = e.op == runtime::ProfOp::kChunk || e.op == runtime::ProfOp::kStep ? "span"
                      : e.op == runtime::ProfOp::kExpert                                ? "expert"
                                                                                        : "op";
    nlohmann::json args = {{"chunk", e.chunk}, {"step", e.step}};
    if (e.layer >= 0) args["layer"] = e.layer;
    if (e.expert >= 0) args["expert"] = e.expert;
    if (e.tokens) args["tokens"] = e.tokens;
    events.push_back({{"name", name},
                      {"cat", cat},
                      {"ph", "X"},
                      {"ts", (e.start_ns - t0) / 1e3},
                      {"dur", e.dur_ns / 1e3},
                      {"pid", 1},
                      {"tid", 1},
                      {"args", args}});
  }
  return {{"traceEvents", events},
          {"displayTimeUnit", "ms"},
          {"otherData", {{"model", model_name}, {"dropped_events", p.dropped_events()}}}};
}

}  // namespace smodp::profile
