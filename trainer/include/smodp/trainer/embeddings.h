// Text embeddings of skill labels and instructions (docs/model.md §11, docs/data.md).
//
// A table produced by any sentence encoder (the paper uses Sentence-BERT), or, with no table,
// the built-in lexical encoder models::lexical_embedding.
#pragma once

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace smodp::trainer {

struct EmbeddingError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class EmbeddingTable {
 public:
  // The built-in lexical encoder only.
  explicit EmbeddingTable(int dim) : dim_(dim) {}

  // A table file: JSON {"label": [U floats], ...}, or safetensors with one tensor
  // "embeddings" [N, U] and __metadata__["labels"] a JSON array of the N labels. Every vector
  // must have `dim` finite values.
  static EmbeddingTable load(const std::string& path, int dim);

  // The vector of `label` as stored (not normalised). With a table, a label not in it is an
  // error: mixing two encoders' spaces would make the contrastive weights meaningless.
  std::vector<float> embed(const std::string& label) const;
  bool has_table() const { return !table_.empty(); }
  int dim() const { return dim_; }
  size_t size() const { return table_.size(); }

 private:
  int dim_;
  std::string source_;
  std::map<std::string, std::vector<float>> table_;
};

// v / max(|v|, 1e-8), as docs/model.md's norm().
std::vector<float> unit_vector(std::vector<float> v);

}  // namespace smodp::trainer
