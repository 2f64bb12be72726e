// How much the action chunk's routing depends on the skill (docs/profiling.md,
// "Specialisation"): per layer, over the chunks with an annotated skill, the distinct expert
// sets routed to, the entropy of the set, the most common expert's share, and the normalised
// mutual information between the routed set and the skill label, and its verb.
#include <cmath>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "profile.h"

namespace smodp::profile {
namespace {

double entropy_bits(const std::map<std::string, int>& counts, int n) {
  double h = 0;
  for (const auto& [key, c] : counts) {
    const double p = static_cast<double>(c) / n;
    h -= p * std::log2(p);
  }
  return h;
}

// I(X; Y) / sqrt(H(X) H(Y)): 1 when either determines the other, 0 when independent, and 0
// when either is constant (no information to share).
double normalised_mutual_information(const std::vector<std::string>& x,
                                     const std::vector<std::string>& y) {
  const int n = static_cast<int>(x.size());
  if (n == 0) return 0.0;
  std::map<std::string, int> cx, cy, cxy;
  for (int i = 0; i < n; ++i) ++cx[x[i]], ++cy[y[i]], ++cxy[x[i] + '\x1f' + y[i]];
  const double hx = entropy_bits(cx, n), hy = entropy_bits(cy, n);
  if (hx <= 0 || hy <= 0) return 0.0;
  const double mi = hx + hy - entropy_bits(cxy, n);
  return std::max(0.0, mi) / std::sqrt(hx * hy);
}

std::string set_key(const ChunkRecord& r, int layer, int top_k) {
  std::string k;
  for (int j = 0; j < top_k; ++j) k += std::to_string(r.experts[layer * top_k + j]) + ",";
  return k;
}

}  // namespace

std::string skill_verb(const std::string& label) {
  const auto space = label.find(' ');
  const std::string first = label.substr(0, space);
  // "pick up X" and "put down X" are one verb of two words.
  if ((first == "pick" || first == "put") && space != std::string::npos) {
    const auto next = label.find(' ', space + 1);
    const std::string second = label.substr(space + 1, next - space - 1);
    if (second == "up" || second == "down") return first + " " + second;
  }
  return first;
}

nlohmann::ordered_json specialisation_json(const std::vector<ChunkRecord>& records, int n_layers,
                                           int top_k) {
  std::vector<const ChunkRecord*> labelled;
  for (const auto& r : records)
    if (!r.annotated.empty() && static_cast<int>(r.experts.size()) == n_layers * top_k)
      labelled.push_back(&r);
  std::vector<std::string> skills, verbs;
  for (const auto* r : labelled)
    skills.push_back(r->annotated), verbs.push_back(skill_verb(r->annotated));
  nlohmann::ordered_json layers = nlohmann::ordered_json::array();
  const int n = static_cast<int>(labelled.size());
  for (int l = 0; l < n_layers && n > 0; ++l) {
    std::vector<std::string> sets;
    std::map<std::string, int> set_counts;
    std::map<int, int> expert_counts;
    for (const auto* r : labelled) {
      sets.push_back(set_key(*r, l, top_k));
      ++set_counts[sets.back()];
      for (int j = 0; j < top_k; ++j) ++expert_counts[r->experts[l * top_k + j]];
    }
    int top = 0;
    for (const auto& [e, c] : expert_counts) top = std::max(top, c);
    layers.push_back({{"layer", l},
                      {"distinct_sets", set_counts.size()},
                      {"set_entropy_bits", entropy_bits(set_counts, n)},
                      {"top_expert_share", static_cast<double>(top) / n},
                      {"nmi_skill", normalised_mutual_information(skills, sets)},
                      {"nmi_verb", normalised_mutual_information(verbs, sets)}});
  }
  std::set<std::string> distinct_skills(skills.begin(), skills.end()),
      distinct_verbs(verbs.begin(), verbs.end());
  return {{"chunks", n},
          {"skills", distinct_skills.size()},
          {"verbs", distinct_verbs.size()},
          {"layers", layers}};
}

}  // namespace smodp::profile
