// .smodp -> checkpoint: a model file's weights as a float32 checkpoint, exactly the values the
// runtime computes with (an int8 tensor becomes scale * q per output channel), with its task
// and skill tables. Training can then start from a deployed model (e.g. `smodp train
// --init-from ... --freeze experts` for few-shot transfer), and converting the result again
// gives back the same int8 values.
#pragma once

#include <string>
#include <vector>

#include "smodp/converter/convert.h"
#include "smodp/models/checkpoint.h"
#include "smodp/runtime/model.h"

namespace smodp::converter {

models::Checkpoint checkpoint_from_model(const runtime::ModelView& view);
std::vector<TaskEntry> task_table(const runtime::ModelView& view);
std::vector<SkillEntry> skill_table(const runtime::ModelView& view);

// The tables as the JSON that --tasks / --skills (load_tasks_file, load_skills_file) read,
// embeddings included, so a round trip keeps them bit for bit.
std::string tasks_to_json(const std::vector<TaskEntry>& tasks);
std::string skills_to_json(const std::vector<SkillEntry>& skills);

}  // namespace smodp::converter
