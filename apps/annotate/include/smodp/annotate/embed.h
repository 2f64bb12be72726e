// Text embeddings of skill labels and instructions from a sentence encoder served behind an
// OpenAI-compatible /v1/embeddings endpoint, written as the trainer's --embeddings table
// (docs/data.md, "Text embeddings").
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace smodp::annotate {

struct EmbedOptions {
  std::string endpoint;            // server URL; "/v1/embeddings" is appended unless it is there
  std::string model;               // model name the server knows
  std::string api_key;             // bearer token, may be empty
  std::vector<std::string> texts;  // labels and instructions to embed (deduplicated)
  std::string out_path;            // .safetensors or .json table
  int dim = 0;                     // output dimension (the config's text_dim); 0: the server's
  uint64_t projection_seed = 0;    // seed of the projection when dim < the server's
  int batch = 32;                  // texts per request
  int retries = 4;                 // retries of a failed or invalid request
  double timeout_s = 60.0;
  double backoff_s = 1.0;  // first delay before a retry; doubles each time
  bool verbose = true;
};

struct EmbedReport {
  int texts = 0;           // distinct texts in the table
  int requested = 0;       // sent to the server in this run
  int resumed = 0;         // taken from the partial file of an earlier run
  int retried = 0;         // requests repeated after a failure or an invalid answer
  int server_dim = 0;      // the encoder's dimension
  int dim = 0;             // the table's
  double mean_cosine = 0;  // between distinct texts, after projection (a collapse check)
};

// Every skill description of an annotations file and, if tasks_path is not empty, every
// instruction of a tasks table (the `[{"name", "instruction"}]` file `smodp sim collect` and
// `smodp train` write); sorted, without duplicates.
std::vector<std::string> texts_to_embed(const std::string& annotations_path,
                                        const std::string& tasks_path);

// Asks the server for every text not yet in `<out_path>.partial.json` (written after each
// batch, so a killed run resumes where it stopped), then writes the table atomically with
// unit vectors of `dim` values. Throws AnnotateError with a clear message on a bad server
// answer that retries did not fix, a text the server leaves out, a non-finite or zero vector,
// or dimensions that disagree between answers.
EmbedReport embed_texts(const EmbedOptions& o);

// `dim` x `from` projection with N(0, 1/dim) entries from a counter-based stream of `seed`:
// random projections keep cosine similarities approximately (the same matrix for every text).
std::vector<float> projection_matrix(int from, int dim, uint64_t seed);

namespace detail {
// {endpoint}/v1/embeddings, without doubling a /v1 the endpoint already ends with.
std::string embeddings_url(const std::string& endpoint);
// The vectors of an OpenAI-style embeddings response in input order ("index" decides);
// throws AnnotateError naming what is wrong.
std::vector<std::vector<float>> parse_embeddings(const std::string& body, size_t expected);
}  // namespace detail

}  // namespace smodp::annotate
