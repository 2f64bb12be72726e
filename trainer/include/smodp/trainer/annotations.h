// Skill annotations as the paper's VLM prompt returns them (docs/data.md): per demo
// {"task_skill_count": n, "skill_details": [{"skill_number", "temporal_boundary": [s0, s1],
// "description"}]}, with boundaries in seconds, keyed "<file stem>/demo_<i>".
#pragma once

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace smodp::trainer {

struct AnnotationError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// One skill as annotated (seconds).
struct SkillAnnotation {
  int number = 0;
  double start_s = 0, end_s = 0;
  std::string description;
};

struct DemoAnnotation {
  int task_skill_count = 0;
  std::vector<SkillAnnotation> skills;
};

// One skill in steps: the label holds for steps [start, end).
struct SkillSegment {
  std::string label;
  int start = 0, end = 0;
};

class AnnotationSet {
 public:
  // Parses the JSON text; `what` names the source in error messages. Every entry must have
  // the prompt's shape (types checked here, timing checked by segments()).
  static AnnotationSet parse(const std::string& text, const std::string& what);
  static AnnotationSet load(const std::string& path);

  // The entry of a demo: "<file stem>/demo_<i>" first, then "<instruction>/demo_<i>", then a
  // bare "demo_<i>" (only meaningful with one file). nullptr if none matches.
  const DemoAnnotation* find(const std::string& file_stem, const std::string& instruction,
                             const std::string& demo_name) const;
  const std::map<std::string, DemoAnnotation>& entries() const { return entries_; }
  const std::string& source() const { return source_; }

 private:
  std::map<std::string, DemoAnnotation> entries_;
  std::string source_;
};

// Tolerance on the end of the last skill against the demo's duration: the prompt asks for
// 0.5-second units, so a 7.35 s demo may be annotated as ending at 7.0 or 7.5.
inline constexpr double kDefaultEndToleranceS = 0.5;

// Converts an annotation to steps for a demo of `length` steps at `control_freq` Hz:
// boundary b seconds is step round(b * control_freq). Checks that skill_number runs 1..n,
// n == task_skill_count, the first skill starts at step 0, each skill starts where the
// previous ends (no gap, no overlap, after rounding), every skill is non-empty and the last
// ends within `end_tolerance_s` of the demo's duration; the last segment is then stretched
// or cut to end exactly at `length`. Throws AnnotationError naming `demo` otherwise.
std::vector<SkillSegment> to_segments(const DemoAnnotation& a, int length, double control_freq,
                                      const std::string& demo,
                                      double end_tolerance_s = kDefaultEndToleranceS);

}  // namespace smodp::trainer
