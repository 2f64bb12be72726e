// `smodp annotate --check` and `--corrupt`: validating a file against the demonstrations, and
// the paper's annotation-noise study.
#include <algorithm>
#include <cmath>
#include <set>

#include "internal.h"
#include "smodp/annotate/annotate.h"

namespace smodp::annotate {
namespace {

// splitmix64: a fixed, platform-independent stream, so a seed names one corruption everywhere
// (std::uniform_int_distribution differs between standard libraries).
class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed) {}
  uint64_t next() {
    uint64_t z = (s_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  // Uniform in [0, n) without modulo bias.
  uint64_t below(uint64_t n) {
    const uint64_t limit = UINT64_MAX - UINT64_MAX % n;
    uint64_t v;
    do v = next();
    while (v >= limit);
    return v % n;
  }

 private:
  uint64_t s_;
};

// round(fraction * n) distinct indices of [0, n), in random order.
std::vector<size_t> pick(size_t n, double fraction, Rng* rng) {
  std::vector<size_t> idx(n);
  for (size_t i = 0; i < n; ++i) idx[i] = i;
  const size_t m = std::min(n, static_cast<size_t>(std::llround(fraction * n)));
  for (size_t i = 0; i < m; ++i) std::swap(idx[i], idx[i + rng->below(n - i)]);
  idx.resize(m);
  return idx;
}

}  // namespace

std::vector<std::string> check_annotations(const AnnotationFile& file,
                                           const std::vector<DemoInfo>& demos) {
  std::vector<std::string> problems;
  std::map<std::string, std::pair<std::string, std::vector<std::string>>> task_skills;
  for (const DemoInfo& d : demos) {
    auto it = file.find(d.key);
    if (it == file.end()) {
      problems.push_back(d.key + ": not annotated");
      continue;
    }
    const double duration = rounded_duration(d.length, d.control_freq);
    for (const std::string& p : validate_annotation(it->second, duration))
      problems.push_back(d.key + ": " + p + " (" + std::to_string(d.length) + " steps at " +
                         detail::format_seconds(d.control_freq) + " Hz)");
    std::vector<std::string> labels;
    for (const SkillSegment& s : it->second.skills)
      labels.push_back(detail::normalize_description(s.description));
    auto [t, inserted] = task_skills.emplace(d.task, std::make_pair(d.key, labels));
    if (!inserted && t->second.second != labels)
      problems.push_back(d.key + ": its skills differ from those of " + t->second.first +
                         ", the same task (\"" + d.task + "\")");
  }
  return problems;
}

AnnotationFile corrupt_annotations(const AnnotationFile& in, const CorruptOptions& opts,
                                   CorruptStats* stats) {
  for (double f : {opts.label_fraction, opts.boundary_fraction})
    if (!(f >= 0.0 && f <= 1.0)) throw AnnotateError("corruption fractions must be in [0, 1]");
  if (!(opts.control_freq > 0)) throw AnnotateError("the control frequency must be positive");
  AnnotationFile out = in;
  Rng rng(opts.seed);
  CorruptStats st;

  // Labels: a segment gets one of the file's other skill descriptions.
  std::vector<SkillSegment*> segments;
  std::set<std::string> label_set;
  for (auto& [key, a] : out)
    for (SkillSegment& s : a.skills) {
      segments.push_back(&s);
      label_set.insert(s.description);
    }
  const std::vector<std::string> labels(label_set.begin(), label_set.end());
  st.segments = static_cast<int>(segments.size());
  for (size_t i : pick(segments.size(), opts.label_fraction, &rng)) {
    if (labels.size() < 2) break;  // nothing else to swap in
    SkillSegment* s = segments[i];
    const size_t own =
        std::lower_bound(labels.begin(), labels.end(), s->description) - labels.begin();
    size_t j = rng.below(labels.size() - 1);
    if (j >= own) ++j;
    s->description = labels[j];
    ++st.labels_changed;
  }

  // Boundaries: the end of skill i (= the start of skill i+1) moves by +-shift_steps steps,
  // within the two segments it separates so order and coverage hold.
  std::vector<std::pair<SkillAnnotation*, size_t>> bounds;
  for (auto& [key, a] : out)
    for (size_t i = 0; i + 1 < a.skills.size(); ++i) bounds.push_back({&a, i});
  st.boundaries = static_cast<int>(bounds.size());
  const double shift = opts.shift_steps / opts.control_freq;
  for (size_t k : pick(bounds.size(), opts.boundary_fraction, &rng)) {
    auto [a, i] = bounds[k];
    SkillSegment& left = a->skills[i];
    SkillSegment& right = a->skills[i + 1];
    const double sign = rng.below(2) ? 1.0 : -1.0;
    for (double delta : {sign * shift, -sign * shift}) {
      const double b = left.end + delta;
      if (b > left.start + 1e-9 && b < right.end - 1e-9) {
        left.end = right.start = b;
        ++st.boundaries_shifted;
        break;
      }
    }
  }
  if (stats) *stats = st;
  return out;
}

}  // namespace smodp::annotate
