// `smodp embed`: sentence-encoder vectors for the trainer's label table (docs/data.md).
#include "smodp/annotate/embed.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "internal.h"
#include "smodp/annotate/annotate.h"
#include "smodp/models/atomic_file.h"
#include "smodp/models/diffusion.h"
#include "smodp/models/safetensors.h"

namespace smodp::annotate {
namespace {

using nlohmann::json;

// What the partial file remembers so that a resumed run cannot mix two encoders.
struct Partial {
  std::string endpoint, model;
  std::map<std::string, std::vector<float>> vectors;  // the server's, unprojected
};

std::string partial_path(const EmbedOptions& o) {
  return o.out_path + ".partial.json";
}

json read_json_file(const std::string& path, const char* what) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw AnnotateError("cannot read " + std::string(what) + " " + path);
  std::stringstream ss;
  ss << f.rdbuf();
  json j = json::parse(ss.str(), nullptr, false);
  if (j.is_discarded()) throw AnnotateError(path + ": not valid JSON");
  return j;
}

Partial read_partial(const EmbedOptions& o) {
  Partial p{o.endpoint, o.model, {}};
  std::ifstream probe(partial_path(o));
  if (!probe) return p;
  const json j = read_json_file(partial_path(o), "partial embeddings");
  if (!j.is_object() || !j.contains("vectors") || !j["vectors"].is_object())
    throw AnnotateError(partial_path(o) + ": not a partial embeddings file; delete it to restart");
  // The server may move (another port, another host); the encoder may not.
  if (j.value("model", "") != o.model)
    throw AnnotateError(partial_path(o) + " was made with model '" + j.value("model", "") +
                        "'; delete it or use the same --model");
  for (auto it = j["vectors"].begin(); it != j["vectors"].end(); ++it)
    p.vectors[it.key()] = it.value().get<std::vector<float>>();
  return p;
}

void write_partial(const EmbedOptions& o, const Partial& p) {
  json j = {{"endpoint", p.endpoint}, {"model", p.model}, {"vectors", json::object()}};
  for (const auto& [text, v] : p.vectors) j["vectors"][text] = v;
  const std::string s = j.dump();
  models::write_file_atomic(partial_path(o), s.data(), s.size());
}

bool retryable(const detail::HttpResponse& r) {
  return r.status == 0 || r.status == 408 || r.status == 429 || r.status >= 500;
}

std::string excerpt(const std::string& s) {
  return s.size() <= 200 ? s : s.substr(0, 200) + "...";
}

// One request with retries: transport failures, 408/429/5xx and invalid answers are retried
// with a doubling delay; any other HTTP error stops at once (retrying cannot fix it).
std::vector<std::vector<float>> request_batch(const EmbedOptions& o,
                                              const std::vector<std::string>& batch,
                                              EmbedReport* rep) {
  const json body = {{"model", o.model}, {"input", batch}, {"encoding_format", "float"}};
  const std::string url = detail::embeddings_url(o.endpoint);
  double delay = o.backoff_s;
  std::string last;
  for (int attempt = 0; attempt <= o.retries; ++attempt) {
    if (attempt > 0) {
      ++rep->retried;
      std::this_thread::sleep_for(std::chrono::duration<double>(delay));
      delay *= 2;
    }
    const auto r = detail::http_post_json(url, body.dump(), o.api_key, o.timeout_s);
    if (r.status == 200) {
      try {
        return detail::parse_embeddings(r.body, batch.size());
      } catch (const AnnotateError& e) {
        last = e.what();
        continue;
      }
    }
    last = r.status ? "HTTP " + std::to_string(r.status) + ": " + excerpt(r.body) : r.error;
    if (!retryable(r)) break;
  }
  throw AnnotateError(url + ": " + last + " (after " + std::to_string(o.retries) + " retries)");
}

std::vector<float> unit(std::vector<float> v) {
  double n2 = 0;
  for (float x : v) n2 += static_cast<double>(x) * x;
  const double n = std::sqrt(n2);
  for (float& x : v) x = static_cast<float>(x / n);
  return v;
}

std::vector<float> project(const std::vector<float>& m, const std::vector<float>& v, int dim) {
  if (m.empty()) return v;
  std::vector<float> out(dim, 0.0f);
  const size_t from = v.size();
  for (int r = 0; r < dim; ++r) {
    double s = 0;
    for (size_t c = 0; c < from; ++c) s += static_cast<double>(m[r * from + c]) * v[c];
    out[r] = static_cast<float>(s);
  }
  return out;
}

double mean_pairwise_cosine(const std::vector<std::vector<float>>& u) {
  double s = 0;
  size_t n = 0;
  for (size_t i = 0; i < u.size(); ++i)
    for (size_t j = i + 1; j < u.size(); ++j, ++n)
      for (size_t k = 0; k < u[i].size(); ++k) s += static_cast<double>(u[i][k]) * u[j][k];
  return n ? s / n : 0.0;
}

void write_table(const EmbedOptions& o, const std::vector<std::string>& texts,
                 const std::vector<std::vector<float>>& rows) {
  const int dim = static_cast<int>(rows.front().size());
  const bool as_json = o.out_path.size() >= 5 && o.out_path.rfind(".json") == o.out_path.size() - 5;
  if (as_json) {
    json j = json::object();
    for (size_t i = 0; i < texts.size(); ++i) j[texts[i]] = rows[i];
    const std::string s = j.dump(1);
    models::write_file_atomic(o.out_path, s.data(), s.size());
    return;
  }
  std::vector<float> flat;
  for (const auto& r : rows) flat.insert(flat.end(), r.begin(), r.end());
  models::SafeTensorsWriter w;
  w.add_f32("embeddings", {static_cast<int64_t>(rows.size()), dim}, flat.data());
  w.set_metadata("labels", json(texts).dump());
  w.set_metadata("smodp.embed.model", o.model);
  w.set_metadata("smodp.embed.endpoint", o.endpoint);
  w.write(o.out_path);  // atomic (models/include/smodp/models/safetensors.h)
}

// Fills p with a vector for every text, one batch per request, saving after each batch.
void fetch_missing(const EmbedOptions& o, const std::vector<std::string>& texts, Partial* p,
                   EmbedReport* rep) {
  std::vector<std::string> todo;
  for (const auto& t : texts)
    if (!p->vectors.count(t)) todo.push_back(t);
  rep->resumed = static_cast<int>(texts.size() - todo.size());
  const size_t step = static_cast<size_t>(std::max(1, o.batch));
  for (size_t b = 0; b < todo.size(); b += step) {
    const std::vector<std::string> batch(todo.begin() + b,
                                         todo.begin() + std::min(todo.size(), b + step));
    const auto vecs = request_batch(o, batch, rep);
    for (size_t i = 0; i < batch.size(); ++i) p->vectors[batch[i]] = vecs[i];
    rep->requested += static_cast<int>(batch.size());
    write_partial(o, *p);
    if (o.verbose)
      std::fprintf(stderr, "embed: %d/%zu texts\n", rep->resumed + rep->requested, texts.size());
  }
}

}  // namespace

namespace detail {

std::string embeddings_url(const std::string& endpoint) {
  std::string e = endpoint;
  while (!e.empty() && e.back() == '/') e.pop_back();
  if (e.size() >= 11 && e.compare(e.size() - 11, 11, "/embeddings") == 0) return e;
  if (e.size() >= 3 && e.compare(e.size() - 3, 3, "/v1") == 0) return e + "/embeddings";
  return e + "/v1/embeddings";
}

std::vector<std::vector<float>> parse_embeddings(const std::string& body, size_t expected) {
  const json j = json::parse(body, nullptr, false);
  if (j.is_discarded()) throw AnnotateError("the server's answer is not JSON");
  if (!j.is_object() || !j.contains("data") || !j["data"].is_array())
    throw AnnotateError("the server's answer has no \"data\" array");
  const json& data = j["data"];
  if (data.size() != expected)
    throw AnnotateError("the server returned " + std::to_string(data.size()) + " embeddings for " +
                        std::to_string(expected) + " inputs");
  std::vector<std::vector<float>> out(expected);
  for (size_t k = 0; k < data.size(); ++k) {
    const json& d = data[k];
    const size_t i = d.is_object() && d.contains("index") && d["index"].is_number_unsigned()
                         ? d["index"].get<size_t>()
                         : k;
    if (i >= expected || !out[i].empty())
      throw AnnotateError("the server's answer has a missing or repeated index");
    if (!d.is_object() || !d.contains("embedding") || !d["embedding"].is_array() ||
        d["embedding"].empty())
      throw AnnotateError("data[" + std::to_string(k) + "] has no \"embedding\" array");
    double n2 = 0;
    for (const auto& x : d["embedding"]) {
      if (!x.is_number()) throw AnnotateError("data[" + std::to_string(k) + "] has a non-number");
      const double v = x.get<double>();
      if (!std::isfinite(v)) throw AnnotateError("data[" + std::to_string(k) + "] is not finite");
      out[i].push_back(static_cast<float>(v));
      n2 += v * v;
    }
    if (!(n2 > 0)) throw AnnotateError("data[" + std::to_string(k) + "] is a zero vector");
  }
  for (const auto& v : out)
    if (v.size() != out.front().size())
      throw AnnotateError("the server's embeddings have different dimensions");
  return out;
}

}  // namespace detail

std::vector<float> projection_matrix(int from, int dim, uint64_t seed) {
  std::vector<float> m(static_cast<size_t>(from) * dim);
  models::initial_noise(seed, m.data(), static_cast<int>(m.size()));
  const float s = 1.0f / std::sqrt(static_cast<float>(dim));
  for (float& x : m) x *= s;
  return m;
}

std::vector<std::string> texts_to_embed(const std::string& annotations_path,
                                        const std::string& tasks_path) {
  std::set<std::string> texts;
  for (const auto& [key, a] : read_annotation_file(annotations_path))
    for (const auto& s : a.skills) texts.insert(s.description);
  if (!tasks_path.empty()) {
    const json j = read_json_file(tasks_path, "tasks table");
    if (!j.is_array()) throw AnnotateError(tasks_path + ": expected [{\"name\", \"instruction\"}]");
    for (const auto& t : j) {
      if (!t.is_object() || !t.contains("instruction") || !t["instruction"].is_string())
        throw AnnotateError(tasks_path + ": every entry needs an \"instruction\" string");
      texts.insert(t["instruction"].get<std::string>());
    }
  }
  if (texts.empty()) throw AnnotateError(annotations_path + ": no skill labels to embed");
  return {texts.begin(), texts.end()};
}

EmbedReport embed_texts(const EmbedOptions& o) {
  if (o.endpoint.empty() || o.model.empty())
    throw AnnotateError("--endpoint and --model are required");
  if (o.texts.empty()) throw AnnotateError("nothing to embed");
  const std::set<std::string> unique(o.texts.begin(), o.texts.end());
  const std::vector<std::string> texts(unique.begin(), unique.end());
  EmbedReport rep;
  rep.texts = static_cast<int>(texts.size());
  Partial p = read_partial(o);
  fetch_missing(o, texts, &p, &rep);
  rep.server_dim = static_cast<int>(p.vectors.at(texts.front()).size());
  for (const auto& t : texts)
    if (static_cast<int>(p.vectors.at(t).size()) != rep.server_dim)
      throw AnnotateError("the server's embeddings have different dimensions (" +
                          std::to_string(p.vectors.at(t).size()) + " for \"" + t + "\", " +
                          std::to_string(rep.server_dim) + " before)");
  if (o.dim > rep.server_dim)
    throw AnnotateError("--dim " + std::to_string(o.dim) + " is above the encoder's " +
                        std::to_string(rep.server_dim) + " dimensions");
  rep.dim = o.dim > 0 ? o.dim : rep.server_dim;
  const std::vector<float> m = rep.dim < rep.server_dim
                                   ? projection_matrix(rep.server_dim, rep.dim, o.projection_seed)
                                   : std::vector<float>{};
  std::vector<std::vector<float>> rows;
  for (const auto& t : texts) rows.push_back(unit(project(m, p.vectors.at(t), rep.dim)));
  rep.mean_cosine = mean_pairwise_cosine(rows);
  write_table(o, texts, rows);
  std::remove(partial_path(o).c_str());
  return rep;
}

}  // namespace smodp::annotate
