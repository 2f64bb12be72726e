// The files of a profiled session: profile.json, trace.json and the pictures.
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "profile.h"

namespace smodp::profile {

nlohmann::ordered_json write_report_files(Session& s, const std::string& dir,
                                          std::vector<std::string>* pictures) {
  if (s.records().empty()) throw std::runtime_error("no chunk was run");
  const auto report = build_report(s, s.arena_high_water());
  std::filesystem::create_directories(dir);
  std::ofstream json(dir + "/profile.json"), trace(dir + "/trace.json");
  json << report.dump(2) << "\n";
  trace << chrome_trace(s.profiler(), s.config().name).dump() << "\n";
  if (!json || !trace) throw std::runtime_error("cannot write the report files in " + dir);
  std::vector<std::string> drawn;
  if (draw_skill_heatmap(report, dir + "/expert_activation_by_skill.png"))
    drawn.push_back("expert_activation_by_skill.png");
  if (draw_skill_timeline(s, dir + "/skill_timeline.png")) drawn.push_back("skill_timeline.png");
  if (draw_expert_latency(report, dir + "/expert_latency.png"))
    drawn.push_back("expert_latency.png");
  if (pictures) *pictures = drawn;
  return report;
}

}  // namespace smodp::profile
