#include <CLI/CLI.hpp>
#include <cstdio>

#if SMODP_HAVE_ANNOTATE
#include <cstdlib>

#include "smodp/annotate/annotate.h"
#include "smodp/annotate/embed.h"
#endif

namespace smodp::cli {

int run_embed(int argc, char** argv) {
#if !SMODP_HAVE_ANNOTATE
  std::fprintf(stderr,
               "smodp embed: this build has no annotator (needs HDF5, libcurl and OpenCV)\n");
  return 2;
#else
  CLI::App app{
      "Build the trainer's --embeddings table from a sentence encoder behind an "
      "OpenAI-compatible /v1/embeddings endpoint (vLLM, llama.cpp's server, Ollama, ...): one "
      "unit vector per skill label of --annotations and per instruction of --tasks. A killed "
      "run resumes from OUT.partial.json (docs/data.md, \"Text embeddings\").",
      "smodp embed"};
  annotate::EmbedOptions o;
  std::string annotations, tasks;
  app.add_option("--endpoint", o.endpoint, "server URL, e.g. http://127.0.0.1:8000")->required();
  app.add_option("--model", o.model, "embedding model name the server knows")->required();
  app.add_option("--annotations", annotations, "skill annotations JSON (its labels)")->required();
  app.add_option("--tasks", tasks, "tasks table JSON (its instructions), e.g. DATA/tasks.json");
  app.add_option("-o,--out", o.out_path, "table to write: .safetensors or .json")->required();
  app.add_option("--dim", o.dim,
                 "vector size, the config's text_dim (a seeded random projection when below "
                 "the encoder's; 0: the encoder's)")
      ->capture_default_str();
  app.add_option("--seed", o.projection_seed, "seed of the projection")->capture_default_str();
  app.add_option("--api-key", o.api_key, "bearer token (default: $SMODP_API_KEY)");
  app.add_option("--batch", o.batch, "texts per request")->capture_default_str();
  app.add_option("--retries", o.retries, "retries of a failed or invalid request")
      ->capture_default_str();
  app.add_option("--timeout", o.timeout_s, "seconds per request")->capture_default_str();
  app.add_option("--backoff", o.backoff_s, "first delay before a retry (s), doubling")
      ->capture_default_str();
  app.add_flag(
      "-q,--quiet", [&](int64_t) { o.verbose = false; }, "no progress output");
  CLI11_PARSE(app, argc, argv);
  if (o.api_key.empty())
    if (const char* k = std::getenv("SMODP_API_KEY")) o.api_key = k;
  try {
    if (o.dim < 0 || o.batch < 1 || o.retries < 0 || !(o.timeout_s > 0))
      throw annotate::AnnotateError(
          "--dim must be >= 0, --batch >= 1, --retries >= 0, --timeout > 0");
    o.texts = annotate::texts_to_embed(annotations, tasks);
    const auto r = annotate::embed_texts(o);
    std::fprintf(stderr,
                 "embed: %d texts (%d requested, %d resumed, %d retries), %d dimensions from the "
                 "encoder's %d, mean cosine between texts %.3f -> %s\n",
                 r.texts, r.requested, r.resumed, r.retried, r.dim, r.server_dim, r.mean_cosine,
                 o.out_path.c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp embed: error: %s\n", e.what());
    return 1;
  }
#endif
}

}  // namespace smodp::cli
