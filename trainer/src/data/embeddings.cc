#include "smodp/trainer/embeddings.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "smodp/models/safetensors.h"
#include "smodp/models/text_encoder.h"

namespace smodp::trainer {
namespace {

void check_vector(const std::vector<float>& v, int dim, const std::string& label,
                  const std::string& path) {
  if (static_cast<int>(v.size()) != dim)
    throw EmbeddingError(path + ": embedding of \"" + label + "\" has " + std::to_string(v.size()) +
                         " values, the config's text_dim is " + std::to_string(dim));
  for (float x : v)
    if (!std::isfinite(x))
      throw EmbeddingError(path + ": embedding of \"" + label + "\" is not finite");
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

EmbeddingTable EmbeddingTable::load(const std::string& path, int dim) {
  EmbeddingTable t(dim);
  t.source_ = path;
  if (ends_with(path, ".safetensors")) {
    models::SafeTensorsFile f = models::SafeTensorsFile::read(path);
    const auto* e = f.find("embeddings");
    if (!e || e->shape.size() != 2)
      throw EmbeddingError(path + ": expected a tensor \"embeddings\" of shape [N, U]");
    auto it = f.metadata().find("labels");
    if (it == f.metadata().end())
      throw EmbeddingError(path + ": missing __metadata__ \"labels\" (a JSON array of strings)");
    auto labels = nlohmann::json::parse(it->second, nullptr, false);
    if (!labels.is_array() || static_cast<int64_t>(labels.size()) != e->shape[0])
      throw EmbeddingError(path + ": __metadata__ \"labels\" must be a JSON array of " +
                           std::to_string(e->shape[0]) + " strings");
    const std::vector<float> all = f.to_f32("embeddings");
    const int64_t u = e->shape[1];
    for (size_t i = 0; i < labels.size(); ++i) {
      if (!labels[i].is_string()) throw EmbeddingError(path + ": labels must be strings");
      std::vector<float> v(all.begin() + i * u, all.begin() + (i + 1) * u);
      check_vector(v, dim, labels[i].get<std::string>(), path);
      t.table_[labels[i].get<std::string>()] = std::move(v);
    }
  } else {
    std::vector<uint8_t> bytes;
    try {
      bytes = models::read_file(path);
    } catch (const std::exception&) {
      throw EmbeddingError(path + ": cannot read the embedding table");
    }
    auto j = nlohmann::json::parse(bytes.begin(), bytes.end(), nullptr, false);
    if (!j.is_object())
      throw EmbeddingError(path + ": expected a JSON object {\"label\": [floats], ...}");
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (!it.value().is_array())
        throw EmbeddingError(path + ": embedding of \"" + it.key() + "\" is not an array");
      std::vector<float> v;
      for (const auto& x : it.value()) {
        if (!x.is_number())
          throw EmbeddingError(path + ": embedding of \"" + it.key() + "\" has a non-number");
        v.push_back(x.get<float>());
      }
      check_vector(v, dim, it.key(), path);
      t.table_[it.key()] = std::move(v);
    }
  }
  if (t.table_.empty()) throw EmbeddingError(path + ": the embedding table is empty");
  return t;
}

std::vector<float> EmbeddingTable::embed(const std::string& label) const {
  if (table_.empty()) return models::lexical_embedding(label, dim_);
  auto it = table_.find(label);
  if (it == table_.end())
    throw EmbeddingError(source_ + ": no embedding for \"" + label +
                         "\" (add it to the table, or leave out --embeddings to use the "
                         "built-in lexical encoder for every label)");
  return it->second;
}

std::vector<float> unit_vector(std::vector<float> v) {
  double n2 = 0;
  for (float x : v) n2 += static_cast<double>(x) * x;
  const double n = std::max(std::sqrt(n2), 1e-8);
  for (float& x : v) x = static_cast<float>(x / n);
  return v;
}

}  // namespace smodp::trainer
