// Parsing and validating the model's answers, and the annotations file.
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "internal.h"
#include "smodp/annotate/annotate.h"
#include "smodp/models/atomic_file.h"

namespace smodp::annotate {
namespace {

using nlohmann::json;

constexpr double kEps = 1e-6;

bool on_grid(double s) {
  const double u = s / kSkillTimeUnit;
  return std::fabs(u - std::round(u)) < kEps;
}

bool same_time(double a, double b) {
  return std::fabs(a - b) < kEps;
}

std::string secs(double s) {
  return detail::format_seconds(s);
}

// Integers written as 3 or 3.0 are both accepted; models emit either.
bool as_int(const json& j, int* out) {
  if (j.is_number_integer()) {
    *out = j.get<int>();
    return true;
  }
  if (j.is_number_float()) {
    const double d = j.get<double>();
    if (std::isfinite(d) && d == std::floor(d) && std::fabs(d) < 1e9) {
      *out = static_cast<int>(d);
      return true;
    }
  }
  return false;
}

SkillAnnotation from_json_value(const json& j) {
  if (!j.is_object()) throw AnnotateError("the answer's JSON is not an object");
  SkillAnnotation a;
  if (!j.contains("task_skill_count") || !as_int(j["task_skill_count"], &a.task_skill_count))
    throw AnnotateError("\"task_skill_count\" is missing or not an integer");
  if (!j.contains("skill_details") || !j["skill_details"].is_array())
    throw AnnotateError("\"skill_details\" is missing or not a list");
  const json& d = j["skill_details"];
  for (size_t i = 0; i < d.size(); ++i) {
    const std::string w = "skill_details[" + std::to_string(i) + "]";
    const json& s = d[i];
    if (!s.is_object()) throw AnnotateError(w + " is not an object");
    SkillSegment seg;
    if (!s.contains("skill_number") || !as_int(s["skill_number"], &seg.number))
      throw AnnotateError(w + ".skill_number is missing or not an integer");
    if (!s.contains("temporal_boundary") || !s["temporal_boundary"].is_array() ||
        s["temporal_boundary"].size() != 2 || !s["temporal_boundary"][0].is_number() ||
        !s["temporal_boundary"][1].is_number())
      throw AnnotateError(w + ".temporal_boundary must be [start_time, end_time] in seconds");
    seg.start = s["temporal_boundary"][0].get<double>();
    seg.end = s["temporal_boundary"][1].get<double>();
    if (!std::isfinite(seg.start) || !std::isfinite(seg.end))
      throw AnnotateError(w + ".temporal_boundary is not finite");
    if (!s.contains("description") || !s["description"].is_string())
      throw AnnotateError(w + ".description is missing or not a string");
    seg.description = s["description"].get<std::string>();
    a.skills.push_back(std::move(seg));
  }
  return a;
}

json to_json_value(const SkillAnnotation& a) {
  json d = json::array();
  for (const SkillSegment& s : a.skills)
    d.push_back({{"skill_number", s.number},
                 {"temporal_boundary", {s.start, s.end}},
                 {"description", s.description}});
  return {{"task_skill_count", a.task_skill_count}, {"skill_details", d}};
}

// End of the JSON object starting at text[begin] == '{' (index past its closing brace), or
// npos if it never closes. Braces inside strings do not count.
size_t object_end(const std::string& text, size_t begin) {
  int depth = 0;
  bool in_string = false, escaped = false;
  for (size_t i = begin; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (escaped)
        escaped = false;
      else if (c == '\\')
        escaped = true;
      else if (c == '"')
        in_string = false;
      continue;
    }
    if (c == '"')
      in_string = true;
    else if (c == '{')
      ++depth;
    else if (c == '}' && --depth == 0)
      return i + 1;
  }
  return std::string::npos;
}

size_t rfind_ci(const std::string& hay, const std::string& needle) {
  std::string h = hay, n = needle;
  for (char& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (char& c : n) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return h.rfind(n);
}

}  // namespace

double rounded_duration(int length, double control_freq) {
  if (length <= 0 || !(control_freq > 0))
    throw AnnotateError("a demo needs a positive length and control frequency");
  const double units = std::floor(length / control_freq / kSkillTimeUnit + 0.5);
  return std::max(1.0, units) * kSkillTimeUnit;
}

std::string annotation_to_json(const SkillAnnotation& a, int indent) {
  return to_json_value(a).dump(indent);
}

SkillAnnotation annotation_from_json(const std::string& text) {
  const json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) throw AnnotateError("not valid JSON");
  return from_json_value(j);
}

SkillAnnotation parse_answer(const std::string& answer) {
  std::string text = answer;
  // Reasoning models think before answering; only what follows the thinking counts.
  const size_t think = rfind_ci(text, "</think>");
  if (think != std::string::npos) text = text.substr(think + 8);
  const size_t marker = rfind_ci(text, "<ANSWER>");
  const bool has_marker = marker != std::string::npos;
  if (has_marker) text = text.substr(marker + 8);

  std::string first_error;
  bool saw_brace = false;
  for (size_t pos = text.find('{'); pos != std::string::npos; pos = text.find('{', pos + 1)) {
    saw_brace = true;
    const size_t end = object_end(text, pos);
    if (end == std::string::npos) {
      if (first_error.empty()) first_error = "the JSON object is not closed (truncated answer?)";
      continue;
    }
    const json j = json::parse(text.substr(pos, end - pos), nullptr, false);
    if (j.is_discarded()) {
      if (first_error.empty()) first_error = "the JSON object is not valid JSON";
      continue;
    }
    if (!j.is_object() || !j.contains("skill_details")) continue;
    return from_json_value(j);
  }
  const std::string where = has_marker ? " after the <ANSWER> marker" : "";
  if (!saw_brace)
    throw AnnotateError("no JSON object was found" + where +
                        "; give the final JSON with task_skill_count and skill_details");
  if (!first_error.empty()) throw AnnotateError(first_error + where);
  throw AnnotateError("no JSON object with \"skill_details\" was found" + where);
}

std::vector<std::string> validate_annotation(const SkillAnnotation& a, double duration,
                                             const SkillAnnotation* templ) {
  std::vector<std::string> p;
  const int n = static_cast<int>(a.skills.size());
  if (n == 0) p.push_back("skill_details is empty");
  if (a.task_skill_count != n)
    p.push_back("task_skill_count is " + std::to_string(a.task_skill_count) +
                " but skill_details has " + std::to_string(n) + " entries");
  if (templ && n != static_cast<int>(templ->skills.size()))
    p.push_back("the task has " + std::to_string(templ->skills.size()) +
                " skills but the answer has " + std::to_string(n) +
                "; segment exactly the given skills");
  for (int i = 0; i < n; ++i) {
    const SkillSegment& s = a.skills[i];
    const std::string w = "skill " + std::to_string(i + 1);
    if (s.number != i + 1)
      p.push_back(w + " has skill_number " + std::to_string(s.number) + " (expected " +
                  std::to_string(i + 1) + ")");
    if (!(s.start < s.end - kEps))
      p.push_back(w + " starts at " + secs(s.start) + " which is not before its end " +
                  secs(s.end));
    for (double b : {s.start, s.end})
      if (!on_grid(b))
        p.push_back(w + " has boundary " + secs(b) + " which is not a multiple of 0.5 seconds");
    if (s.start < -kEps || s.end > duration + kEps)
      p.push_back(w + " [" + secs(s.start) + ", " + secs(s.end) + "] lies outside the video [0, " +
                  secs(duration) + "]");
    std::string desc = detail::normalize_description(s.description);
    if (desc.empty()) p.push_back(w + " has an empty description");
    if (i == 0 && !same_time(s.start, 0.0))
      p.push_back("skill 1 starts at " + secs(s.start) + " instead of 0");
    if (i > 0) {
      const SkillSegment& prev = a.skills[i - 1];
      if (s.start < prev.end - kEps)
        p.push_back("skills " + std::to_string(i) + " and " + std::to_string(i + 1) +
                    " overlap: skill " + std::to_string(i) + " ends at " + secs(prev.end) +
                    " but skill " + std::to_string(i + 1) + " starts at " + secs(s.start));
      else if (s.start > prev.end + kEps)
        p.push_back("gap between skills " + std::to_string(i) + " and " + std::to_string(i + 1) +
                    ": skill " + std::to_string(i) + " ends at " + secs(prev.end) + " but skill " +
                    std::to_string(i + 1) + " starts at " + secs(s.start));
    }
    if (templ && i < static_cast<int>(templ->skills.size()) &&
        desc != detail::normalize_description(templ->skills[i].description))
      p.push_back(w + " is described as \"" + s.description + "\" but the given skill " +
                  std::to_string(i + 1) + " is \"" + templ->skills[i].description +
                  "\"; keep the descriptions unchanged");
  }
  if (n > 0 && !same_time(a.skills.back().end, duration))
    p.push_back("the last skill ends at " + secs(a.skills.back().end) +
                " but the boundaries must cover the whole " + secs(duration) + "-second video");
  return p;
}

bool accept_annotation(SkillAnnotation* a, double duration, const SkillAnnotation* templ,
                       std::vector<std::string>* problems) {
  *problems = validate_annotation(*a, duration, templ);
  if (!problems->empty()) return false;
  for (size_t i = 0; i < a->skills.size(); ++i) {
    SkillSegment& s = a->skills[i];
    if (templ)
      s.description = templ->skills[i].description;
    else {
      // Trim only: the discovered wording is the label the trainer will embed.
      const size_t b = s.description.find_first_not_of(" \t\r\n");
      const size_t e = s.description.find_last_not_of(" \t\r\n");
      s.description = s.description.substr(b, e - b + 1);
    }
    // Snap to the grid exactly so the file holds 1.5, not 1.4999999.
    s.start = std::round(s.start / kSkillTimeUnit) * kSkillTimeUnit;
    s.end = std::round(s.end / kSkillTimeUnit) * kSkillTimeUnit;
  }
  return true;
}

AnnotationFile read_annotation_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw AnnotateError(path + ": cannot open the annotations file");
  std::stringstream ss;
  ss << in.rdbuf();
  const json j = json::parse(ss.str(), nullptr, false);
  if (j.is_discarded()) throw AnnotateError(path + ": not valid JSON");
  if (!j.is_object())
    throw AnnotateError(path + ": expected an object keyed \"<file stem>/demo_<i>\"");
  AnnotationFile f;
  for (auto it = j.begin(); it != j.end(); ++it) {
    try {
      f[it.key()] = from_json_value(it.value());
    } catch (const AnnotateError& e) {
      throw AnnotateError(path + ": \"" + it.key() + "\": " + e.what());
    }
  }
  return f;
}

void write_annotation_file(const AnnotationFile& file, const std::string& path) {
  json j = json::object();
  for (const auto& [key, a] : file) j[key] = to_json_value(a);
  try {
    models::write_file_atomic(path, j.dump(2) + "\n");
  } catch (const models::FileWriteError& e) {
    throw AnnotateError(e.what());
  }
}

namespace detail {

std::string normalize_description(const std::string& s) {
  std::string out;
  bool space = false;
  for (char c : s) {
    if (std::isspace(static_cast<unsigned char>(c))) {
      space = !out.empty();
      continue;
    }
    if (space) out.push_back(' ');
    space = false;
    out.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  }
  if (!out.empty() && out.back() == '.') out.pop_back();
  return out;
}

std::string format_seconds(double s) {
  char buf[32];
  if (on_grid(s))
    std::snprintf(buf, sizeof(buf), "%.1f", std::round(s * 2) / 2);
  else
    std::snprintf(buf, sizeof(buf), "%g", s);
  return buf;
}

std::string fill_prompt(const std::string& text, const std::map<std::string, std::string>& vals) {
  std::string out;
  out.reserve(text.size() + 256);
  for (size_t i = 0; i < text.size();) {
    if (text[i] == '{') {
      const size_t close = text.find('}', i);
      if (close != std::string::npos) {
        auto it = vals.find(text.substr(i + 1, close - i - 1));
        if (it != vals.end()) {
          out += it->second;
          i = close + 1;
          continue;
        }
      }
    }
    out.push_back(text[i++]);
  }
  return out;
}

}  // namespace detail
}  // namespace smodp::annotate
