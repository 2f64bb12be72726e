#include "smodp/trainer/annotations.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "smodp/models/safetensors.h"

namespace smodp::trainer {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& what, const std::string& msg) {
  throw AnnotationError(what + ": " + msg);
}

DemoAnnotation parse_entry(const json& j, const std::string& what) {
  if (!j.is_object()) fail(what, "expected an object with task_skill_count and skill_details");
  if (!j.contains("task_skill_count") || !j["task_skill_count"].is_number_integer())
    fail(what, "missing integer \"task_skill_count\"");
  if (!j.contains("skill_details") || !j["skill_details"].is_array())
    fail(what, "missing array \"skill_details\"");
  DemoAnnotation a;
  a.task_skill_count = j["task_skill_count"].get<int>();
  for (size_t i = 0; i < j["skill_details"].size(); ++i) {
    const json& s = j["skill_details"][i];
    const std::string w = what + ": skill_details[" + std::to_string(i) + "]";
    if (!s.is_object()) fail(w, "expected an object");
    if (!s.contains("skill_number") || !s["skill_number"].is_number_integer())
      fail(w, "missing integer \"skill_number\"");
    if (!s.contains("temporal_boundary") || !s["temporal_boundary"].is_array() ||
        s["temporal_boundary"].size() != 2 || !s["temporal_boundary"][0].is_number() ||
        !s["temporal_boundary"][1].is_number())
      fail(w, "\"temporal_boundary\" must be [start_seconds, end_seconds]");
    if (!s.contains("description") || !s["description"].is_string() ||
        s["description"].get<std::string>().empty())
      fail(w, "missing non-empty string \"description\"");
    SkillAnnotation k;
    k.number = s["skill_number"].get<int>();
    k.start_s = s["temporal_boundary"][0].get<double>();
    k.end_s = s["temporal_boundary"][1].get<double>();
    k.description = s["description"].get<std::string>();
    if (!std::isfinite(k.start_s) || !std::isfinite(k.end_s)) fail(w, "non-finite boundary");
    a.skills.push_back(std::move(k));
  }
  return a;
}

std::string fmt_s(double s) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g s", s);
  return buf;
}

}  // namespace

AnnotationSet AnnotationSet::parse(const std::string& text, const std::string& what) {
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) fail(what, "not valid JSON");
  if (!j.is_object()) fail(what, "expected an object keyed \"<file stem>/demo_<i>\"");
  AnnotationSet set;
  set.source_ = what;
  for (auto it = j.begin(); it != j.end(); ++it)
    set.entries_[it.key()] = parse_entry(it.value(), what + ": \"" + it.key() + "\"");
  return set;
}

AnnotationSet AnnotationSet::load(const std::string& path) {
  std::vector<uint8_t> bytes;
  try {
    bytes = models::read_file(path);
  } catch (const std::exception& e) {
    fail(path, "cannot read the annotation file");
  }
  return parse(std::string(bytes.begin(), bytes.end()), path);
}

const DemoAnnotation* AnnotationSet::find(const std::string& file_stem,
                                          const std::string& instruction,
                                          const std::string& demo_name) const {
  for (const std::string& key :
       {file_stem + "/" + demo_name, instruction + "/" + demo_name, demo_name}) {
    auto it = entries_.find(key);
    if (it != entries_.end()) return &it->second;
  }
  return nullptr;
}

std::vector<SkillSegment> to_segments(const DemoAnnotation& a, int length, double control_freq,
                                      const std::string& demo, double end_tolerance_s) {
  const int n = static_cast<int>(a.skills.size());
  if (n == 0) fail(demo, "no skills annotated");
  if (n != a.task_skill_count)
    fail(demo, "task_skill_count is " + std::to_string(a.task_skill_count) + " but " +
                   std::to_string(n) + " skills are listed");
  const auto step = [&](double s) { return static_cast<int>(std::lround(s * control_freq)); };
  const double duration = length / control_freq;
  std::vector<SkillSegment> out;
  for (int i = 0; i < n; ++i) {
    const SkillAnnotation& k = a.skills[i];
    const std::string w =
        demo + ": skill " + std::to_string(i + 1) + " (\"" + k.description + "\")";
    if (k.number != i + 1)
      fail(w, "skill_number is " + std::to_string(k.number) + ", expected " +
                  std::to_string(i + 1) + " (skills must be listed in order)");
    const int s0 = step(k.start_s), s1 = step(k.end_s);
    if (s1 <= s0)
      fail(w, "empty or reversed boundary [" + fmt_s(k.start_s) + ", " + fmt_s(k.end_s) + "]");
    if (i == 0 && s0 != 0) fail(w, "starts at " + fmt_s(k.start_s) + ", not at 0");
    if (i > 0) {
      const int prev = out.back().end;
      if (s0 > prev)
        fail(w, "gap: starts at " + fmt_s(k.start_s) + " but the previous skill ends at " +
                    fmt_s(a.skills[i - 1].end_s));
      if (s0 < prev)
        fail(w, "overlap: starts at " + fmt_s(k.start_s) + " but the previous skill ends at " +
                    fmt_s(a.skills[i - 1].end_s));
    }
    if (s0 >= length)
      fail(w, "starts at " + fmt_s(k.start_s) + ", after the demo's end (" + fmt_s(duration) + ")");
    out.push_back({k.description, s0, s1});
  }
  const double last_end = a.skills.back().end_s;
  if (std::fabs(last_end - duration) > end_tolerance_s + 0.5 / control_freq)
    fail(demo, "the skills end at " + fmt_s(last_end) + " but the demo lasts " + fmt_s(duration) +
                   " (" + std::to_string(length) + " steps at " + std::to_string(control_freq) +
                   " Hz); they must cover the whole demo");
  out.back().end = length;
  return out;
}

}  // namespace smodp::trainer
