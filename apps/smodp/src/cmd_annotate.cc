#include <CLI/CLI.hpp>
#include <cstdio>

#if SMODP_HAVE_ANNOTATE
#include <cstdlib>
#include <sstream>

#include "smodp/annotate/annotate.h"
#endif

namespace smodp::cli {

#if SMODP_HAVE_ANNOTATE
namespace {

// "labels=0.3", "boundaries=0.2" or both, comma-separated.
void parse_corruption(const std::string& spec, annotate::CorruptOptions* o) {
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const size_t eq = item.find('=');
    const std::string name = item.substr(0, eq);
    if (eq == std::string::npos) throw annotate::AnnotateError("--corrupt: expected NAME=FRACTION");
    double v = 0;
    try {
      size_t used = 0;
      v = std::stod(item.substr(eq + 1), &used);
      if (used != item.size() - eq - 1) throw std::invalid_argument("trailing text");
    } catch (const std::exception&) {
      throw annotate::AnnotateError("--corrupt: '" + item + "' is not NAME=FRACTION");
    }
    if (name == "labels")
      o->label_fraction = v;
    else if (name == "boundaries")
      o->boundary_fraction = v;
    else
      throw annotate::AnnotateError("--corrupt: unknown kind '" + name + "' (labels, boundaries)");
  }
}

}  // namespace
#endif

int run_annotate(int argc, char** argv) {
#if !SMODP_HAVE_ANNOTATE
  std::fprintf(stderr,
               "smodp annotate: this build has no annotator (needs HDF5, libcurl and "
               "OpenCV)\n");
  return 2;
#else
  CLI::App app{
      "Segment demonstrations into skills with a vision-language model served behind an "
      "OpenAI-compatible endpoint (docs/annotation.md). The first demo of each task is "
      "segmented freely (skill discovery), the others with its skills as a fixed template. "
      "Demos already in --out are not sent again.\n"
      "Also: --check FILE validates an annotations file against the demonstrations; "
      "--corrupt labels=F|boundaries=F writes a perturbed copy of --in.",
      "smodp annotate"};
  annotate::AnnotateOptions o;
  std::string check, corrupt, in;
  double freq = 0;
  uint64_t seed = 0;
  app.add_option("--data", o.data, "HDF5 demonstration files or directories of them");
  app.add_option("--endpoint", o.endpoint, "server URL, e.g. http://127.0.0.1:8000");
  app.add_option("--model", o.model, "model name the server knows, e.g. Qwen/Qwen3-VL-8B-Instruct");
  app.add_option("--api-key", o.api_key, "bearer token (default: $SMODP_API_KEY)");
  app.add_option("--objects", o.objects_path,
                 "JSON: object names per task (instruction or file stem; \"*\" for all)");
  app.add_option("--downsample", o.downsample, "send every n-th frame (lambda)")
      ->capture_default_str();
  app.add_option("-o,--out", o.out_path, "annotations file (read first: resume)")
      ->capture_default_str();
  app.add_option("--report", o.report_path, "report JSON: skills per task, status per demo");
  app.add_option("--retries", o.retries, "re-asks after a bad answer, retries of a failed request")
      ->capture_default_str();
  app.add_option("--timeout", o.timeout_s, "seconds per request")->capture_default_str();
  app.add_option("--backoff", o.backoff_s, "first delay before retrying a failed request (s)")
      ->capture_default_str();
  app.add_option("--concurrency", o.concurrency, "requests in flight")->capture_default_str();
  app.add_option("--image-format", o.image_format, "jpeg or png")->capture_default_str();
  app.add_option("--jpeg-quality", o.jpeg_quality)->capture_default_str();
  app.add_flag("--rotate180", o.rotate180, "rotate frames (LIBERO stores them upside down)");
  app.add_option("--max-tokens", o.max_tokens, "answer length limit sent to the server");
  app.add_option("--camera", o.read.camera,
                 "camera whose frames the model sees: an obs/ key (LIBERO layout, default "
                 "agentview_rgb) or an observations/images/ key (ALOHA layout, default "
                 "cam_high)");
  app.add_option("--control-freq", freq,
                 "control frequency (Hz) used for every demo; default: the file's, else 20");
  app.add_flag(
      "-q,--quiet", [&](int64_t) { o.verbose = false; }, "no progress output");
  app.add_option("--check", check, "validate this annotations file against --data");
  app.add_option("--corrupt", corrupt, "labels=F and/or boundaries=F (comma-separated)");
  app.add_option("--in", in, "annotations file to corrupt");
  app.add_option("--seed", seed, "seed of --corrupt")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (o.api_key.empty())
    if (const char* k = std::getenv("SMODP_API_KEY")) o.api_key = k;
  if (freq > 0) o.read.control_freq_override = freq;
  try {
    if (!corrupt.empty()) {
      if (in.empty() || !app.count("--out"))
        throw annotate::AnnotateError("--corrupt needs --in and --out");
      annotate::CorruptOptions c;
      parse_corruption(corrupt, &c);
      c.seed = seed;
      if (freq > 0) c.control_freq = freq;
      annotate::CorruptStats st;
      const auto out = annotate::corrupt_annotations(annotate::read_annotation_file(in), c, &st);
      annotate::write_annotation_file(out, o.out_path);
      std::fprintf(
          stderr, "annotate: %d of %d labels replaced, %d of %d boundaries shifted -> %s\n",
          st.labels_changed, st.segments, st.boundaries_shifted, st.boundaries, o.out_path.c_str());
      return 0;
    }
    if (o.data.empty()) throw annotate::AnnotateError("--data is required");
    if (!check.empty()) {
      const auto demos = annotate::list_demos(annotate::expand_demo_paths(o.data), o.read);
      const auto problems =
          annotate::check_annotations(annotate::read_annotation_file(check), demos);
      for (const auto& p : problems) std::fprintf(stderr, "%s\n", p.c_str());
      std::fprintf(
          stderr, "annotate: %s: %zu demos, %s\n", check.c_str(), demos.size(),
          problems.empty() ? "all valid" : (std::to_string(problems.size()) + " problems").c_str());
      return problems.empty() ? 0 : 1;
    }
    const auto r = annotate::annotate(o);
    std::fprintf(stderr, "annotate: %d annotated, %d already done, %d failed, %d skipped -> %s\n",
                 r.ok, r.resumed, r.failed, r.skipped, o.out_path.c_str());
    return r.failed + r.skipped == 0 ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp annotate: error: %s\n", e.what());
    return 1;
  }
#endif
}

}  // namespace smodp::cli
