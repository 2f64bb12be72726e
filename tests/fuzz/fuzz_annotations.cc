// libFuzzer target: the trainer's annotations reader. Any text either parses (and every
// entry converts to step segments or throws AnnotationError naming the demo) or throws
// AnnotationError; nothing else. Segments that come out must tile [0, length).
#include <cstddef>
#include <cstdint>
#include <string>

#include "smodp/trainer/annotations.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 2) return 0;
  const int length = 1 + data[0] % 200;  // the demo the annotation is applied to
  const double freq = 1.0 + data[1] % 40;
  const std::string text(reinterpret_cast<const char*>(data + 2), size - 2);
  using namespace smodp::trainer;
  try {
    const AnnotationSet set = AnnotationSet::parse(text, "fuzz.json");
    for (const auto& [key, a] : set.entries()) {
      try {
        const auto segs = to_segments(a, length, freq, key);
        int at = 0;
        for (const auto& s : segs) {
          if (s.start != at || s.end <= s.start) __builtin_trap();
          at = s.end;
        }
        if (at != length) __builtin_trap();
      } catch (const AnnotationError&) {
      }
    }
  } catch (const AnnotationError&) {
  }
  return 0;
}
