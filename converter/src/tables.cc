// The task and skill tables given to `smodp convert` as JSON files.
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "smodp/converter/convert.h"
#include "smodp/models/text_encoder.h"

namespace smodp::converter {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& what, const std::string& msg) {
  throw ConvertError(what + ": " + msg);
}

json parse(const std::string& text, const std::string& what) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number beyond double
    fail(what, std::string("not valid JSON: ") + e.what());
  }
}

std::string read_text(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw ConvertError(path + ": cannot open");
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string string_field(const json& o, const char* key, const std::string& where) {
  auto it = o.find(key);
  if (it == o.end()) fail(where, std::string("missing \"") + key + "\"");
  if (!it->is_string()) fail(where, std::string("\"") + key + "\" must be a string");
  const std::string s = it->get<std::string>();
  if (s.empty()) fail(where, std::string("\"") + key + "\" must not be empty");
  return s;
}

std::vector<float> embedding_field(const json& e, int dim, const std::string& where) {
  if (!e.is_array()) fail(where, "\"embedding\" must be an array of numbers");
  if (static_cast<int>(e.size()) != dim)
    fail(where, "\"embedding\" has " + std::to_string(e.size()) +
                    " values, the model's text_dim is " + std::to_string(dim));
  std::vector<float> v;
  v.reserve(e.size());
  for (size_t i = 0; i < e.size(); ++i) {
    if (!e[i].is_number()) fail(where, "\"embedding\"[" + std::to_string(i) + "] is not a number");
    const float x = e[i].get<float>();
    if (!std::isfinite(x))
      fail(where, "\"embedding\"[" + std::to_string(i) + "] is not finite in float32");
    v.push_back(x);
  }
  return v;
}

void check_keys(const json& o, std::initializer_list<const char*> known, const std::string& where) {
  for (auto it = o.begin(); it != o.end(); ++it) {
    bool ok = false;
    for (const char* k : known) ok = ok || it.key() == k;
    if (!ok) fail(where, "unknown key \"" + it.key() + "\"");
  }
}

}  // namespace

std::vector<TaskEntry> parse_tasks_json(const std::string& text, int text_dim,
                                        const std::string& what) {
  const json j = parse(text, what);
  if (!j.is_array())
    fail(what, "expected an array of {\"name\", \"instruction\", \"embedding\"?} objects");
  std::vector<TaskEntry> out;
  std::set<std::string> names;
  for (size_t i = 0; i < j.size(); ++i) {
    const std::string where = what + ": task " + std::to_string(i);
    if (!j[i].is_object()) fail(where, "must be an object");
    check_keys(j[i], {"name", "instruction", "embedding"}, where);
    TaskEntry t;
    t.name = string_field(j[i], "name", where);
    t.instruction = string_field(j[i], "instruction", where);
    if (!names.insert(t.name).second) fail(where, "duplicate task name \"" + t.name + "\"");
    auto e = j[i].find("embedding");
    t.embedding = e != j[i].end() ? embedding_field(*e, text_dim, where)
                                  : models::lexical_embedding(t.instruction, text_dim);
    out.push_back(std::move(t));
  }
  return out;
}

std::vector<SkillEntry> parse_skills_json(const std::string& text, int text_dim,
                                          const std::string& what) {
  const json j = parse(text, what);
  if (!j.is_array())
    fail(what, "expected an array of labels or of {\"label\", \"embedding\"?} objects");
  std::vector<SkillEntry> out;
  std::set<std::string> labels;
  for (size_t i = 0; i < j.size(); ++i) {
    const std::string where = what + ": skill " + std::to_string(i);
    SkillEntry k;
    if (j[i].is_string()) {
      k.label = j[i].get<std::string>();
      if (k.label.empty()) fail(where, "the label must not be empty");
    } else if (j[i].is_object()) {
      check_keys(j[i], {"label", "embedding"}, where);
      k.label = string_field(j[i], "label", where);
      auto e = j[i].find("embedding");
      if (e != j[i].end()) k.embedding = embedding_field(*e, text_dim, where);
    } else {
      fail(where, "must be a string or an object");
    }
    if (!labels.insert(k.label).second) fail(where, "duplicate skill label \"" + k.label + "\"");
    if (k.embedding.empty()) k.embedding = models::lexical_embedding(k.label, text_dim);
    // Skills are read out by cosine similarity, so they are stored unit length.
    double sq = 0.0;
    for (float x : k.embedding) sq += static_cast<double>(x) * x;
    if (!(sq > 1e-12))
      fail(where, "the embedding of \"" + k.label + "\" is zero and cannot be normalised");
    const double inv = 1.0 / std::sqrt(sq);
    for (float& x : k.embedding) x = static_cast<float>(x * inv);
    out.push_back(std::move(k));
  }
  return out;
}

std::vector<TaskEntry> load_tasks_file(const std::string& path, int text_dim) {
  return parse_tasks_json(read_text(path), text_dim, path);
}

std::vector<SkillEntry> load_skills_file(const std::string& path, int text_dim) {
  return parse_skills_json(read_text(path), text_dim, path);
}

}  // namespace smodp::converter
