// libFuzzer target: the annotator's parser of a vision-language model's answer. Any text
// either yields an annotation, which validate_annotation then judges without crashing, or
// throws AnnotateError (the message quoted back to the model); nothing else.
#include <cstddef>
#include <cstdint>
#include <string>

#include "smodp/annotate/annotate.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const double duration = 0.5 * (1 + data[0] % 40);
  const std::string answer(reinterpret_cast<const char*>(data + 1), size - 1);
  using namespace smodp::annotate;
  try {
    SkillAnnotation a = parse_answer(answer);
    std::vector<std::string> problems;
    const SkillAnnotation templ = a;
    accept_annotation(&a, duration, &templ, &problems);
    (void)validate_annotation(a, duration);
    (void)annotation_from_json(annotation_to_json(a));  // what was accepted writes back
  } catch (const AnnotateError&) {
  }
  return 0;
}
