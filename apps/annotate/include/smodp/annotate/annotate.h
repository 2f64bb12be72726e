// Offline skill annotation of demonstrations with a vision-language model (the paper's
// "Offline Semantic Skill Abstraction", docs/annotation.md).
//
// Stage 1 asks the model to discover and segment the skills of the first demonstration of a
// task; stage 2 re-segments every other demonstration of that task with the discovered skill
// descriptions as a fixed template. Answers are parsed and validated here; a bad answer is
// quoted back to the model, and a demo that never gets a valid answer is reported, never
// guessed.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace smodp::annotate {

struct AnnotateError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Boundaries are multiples of this (seconds): the paper's minimal time unit.
inline constexpr double kSkillTimeUnit = 0.5;

struct SkillSegment {
  int number = 0;      // 1..n in order
  double start = 0.0;  // seconds
  double end = 0.0;    // seconds
  std::string description;
};

// One demo's annotation, as the paper's prompt asks the model to return it.
struct SkillAnnotation {
  int task_skill_count = 0;
  std::vector<SkillSegment> skills;
};

// Duration (seconds) a demo of `length` control steps at `control_freq` Hz is given as in the
// prompts and must be covered by the boundaries: length / control_freq rounded to the nearest
// multiple of 0.5 s (halves round up), and at least 0.5 s.
double rounded_duration(int length, double control_freq);

// The JSON object of one demo ({"task_skill_count", "skill_details"}) <-> SkillAnnotation.
// from_json throws AnnotateError naming the first malformed field.
std::string annotation_to_json(const SkillAnnotation& a, int indent = -1);
SkillAnnotation annotation_from_json(const std::string& json_object_text);

// Extracts the annotation JSON from a model's answer: the first complete JSON object after the
// last <ANSWER> marker (or anywhere if there is no marker) that has "skill_details". Reasoning
// blocks (<think>...</think>), code fences, prose before and text after are tolerated. Throws
// AnnotateError with a message meant to be quoted back to the model.
SkillAnnotation parse_answer(const std::string& answer);

// Every way `a` breaks the rules (empty if none): counts consistent, skill_number 1..n in
// order, start < end, on the 0.5 s grid, contiguous, covering [0, duration]. With a template
// (stage 2) the count and descriptions must match it; descriptions compare after trimming,
// collapsing white space, ignoring case and a trailing period.
std::vector<std::string> validate_annotation(const SkillAnnotation& a, double duration,
                                             const SkillAnnotation* templ = nullptr);

// Same as validate_annotation but, when it passes, also replaces each description by the
// template's exact text (so near-identical spellings do not split one skill into two labels).
bool accept_annotation(SkillAnnotation* a, double duration, const SkillAnnotation* templ,
                       std::vector<std::string>* problems);

// An annotations file: demo key ("<file stem>/demo_<i>") -> annotation (docs/data.md).
using AnnotationFile = std::map<std::string, SkillAnnotation>;
AnnotationFile read_annotation_file(const std::string& path);
// Written atomically (temporary file + rename), keys sorted.
void write_annotation_file(const AnnotationFile& file, const std::string& path);

// One demonstration as the annotator sees it: only the metadata; frames are read on demand.
struct DemoInfo {
  std::string file;    // HDF5 path
  std::string key;     // "<file stem>/demo_<i>"
  std::string name;    // "demo_<i>" (an ALOHA episode file is one demo, demo_0)
  int index = 0;       // i
  std::string images;  // path of the camera's dataset in the file
  std::string task;    // the instruction, or the file stem if the file has none
  std::string instruction;
  std::vector<std::string> objects;  // from the file's BDDL problem, if it carries one
  int length = 0;                    // T
  int image_size = 0;                // S (square images)
  double control_freq = 20.0;
};

// Files in LIBERO's layout (data/demo_<i>/obs/<camera>) or ALOHA's (one episode per file,
// /observations/images/<camera>), told apart per file (docs/data.md).
struct DemoReadOptions {
  // The camera whose frames are sent to the model; empty: the layout's (LIBERO agentview_rgb,
  // ALOHA cam_high).
  std::string camera;
  double default_control_freq = 0.0;   // when the file does not state one; 0: LIBERO 20, ALOHA 50
  double control_freq_override = 0.0;  // > 0: used whatever the file says
};

// --data arguments: directories contribute every *.hdf5 / *.h5 inside them and inside their
// immediate subdirectories (ALOHA's folders per task), sorted; files themselves. Throws AnnotateError if a path is missing or nothing is found.
std::vector<std::string> expand_demo_paths(const std::vector<std::string>& args);
// Every demo of every file, files in the order given, demos in numeric order.
std::vector<DemoInfo> list_demos(const std::vector<std::string>& files,
                                 const DemoReadOptions& opts);
// Frames t = 0, step, 2*step, ... < T of the camera, each S*S*3 RGB.
std::vector<std::vector<uint8_t>> read_frames(const DemoInfo& demo, const DemoReadOptions& opts,
                                              int step);

struct AnnotateOptions {
  std::vector<std::string> data;  // directories or HDF5 files
  std::string endpoint;           // http://host:port (with or without /v1)
  std::string model;
  std::string api_key;       // sent as a bearer token if not empty
  std::string objects_path;  // optional JSON: task or file stem -> [object names]
  std::string out_path = "annotations.json";
  std::string report_path;  // optional
  int downsample = 5;       // lambda: every lambda-th frame
  int retries = 3;          // re-asks after a bad answer; also retries of a failed request
  double timeout_s = 120.0;
  double backoff_s = 1.0;  // first retry delay of a failed request; doubles each time
  int concurrency = 2;
  std::string image_format = "jpeg";  // jpeg | png
  int jpeg_quality = 90;
  bool rotate180 = false;  // LIBERO's renders are stored upside down
  int max_tokens = 0;      // > 0: sent as max_tokens
  DemoReadOptions read;
  bool verbose = true;  // progress on stderr
};

struct DemoOutcome {
  std::string key;
  std::string task;
  int stage = 0;                      // 1 discovery, 2 template
  std::string status;                 // "ok", "resumed", "failed", "skipped"
  int requests = 0;                   // HTTP requests made
  int answers = 0;                    // answers received and checked
  std::vector<std::string> problems;  // one line per failed request or rejected answer
  std::string error;                  // why the demo failed (empty if ok)
};

struct AnnotateResult {
  std::map<std::string, SkillAnnotation> templates;  // task -> discovered skills
  std::map<std::string, std::string> template_demo;  // task -> demo key the skills came from
  std::vector<DemoOutcome> demos;                    // in data order
  int ok = 0, resumed = 0, failed = 0, skipped = 0;
};

// Annotates every demo not already in opts.out_path, writing the file after each demo (so a
// killed run resumes) and the report at the end. Throws AnnotateError for unusable options or
// data; per-demo failures are in the result.
AnnotateResult annotate(const AnnotateOptions& opts);
std::string report_to_json(const AnnotateResult& r, const AnnotateOptions& opts);

// --check: every problem of an annotations file against the demonstrations (missing demos,
// invalid annotations, boundaries not covering a demo's duration, a task whose demos disagree
// on the skill set). Empty if the file is good.
std::vector<std::string> check_annotations(const AnnotationFile& file,
                                           const std::vector<DemoInfo>& demos);

// --corrupt: the paper's noise study. labels: that fraction of all segments get another
// skill's label drawn from the same file; boundaries: that fraction of internal boundaries
// move by +-shift_steps control steps, keeping order and coverage.
struct CorruptOptions {
  double label_fraction = 0.0;
  double boundary_fraction = 0.0;
  int shift_steps = 10;
  double control_freq = 20.0;
  uint64_t seed = 0;
};
struct CorruptStats {
  int segments = 0, labels_changed = 0;
  int boundaries = 0, boundaries_shifted = 0;
};
AnnotationFile corrupt_annotations(const AnnotationFile& in, const CorruptOptions& opts,
                                   CorruptStats* stats = nullptr);

}  // namespace smodp::annotate
