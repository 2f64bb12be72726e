// The prompts sent to the vision-language model. The two stage prompts are the paper's
// appendix ("Details of Offline Semantic Skill Abstraction") word for word; placeholders are
// written {name} and filled by fill_prompt() (the paper's {{ }} are its Python escapes of
// literal braces, written here as the braces the model sees). Everything else in this file is
// ours and says so.
#pragma once

namespace smodp::annotate::prompts {

// Ours: the paper gives no system message.
inline constexpr const char* kSystem =
    "You are an expert in analysing videos of robot manipulation. You answer exactly in the "
    "format you are asked for.";

// Stage 1, skill discovery and segmentation (the first demonstration of each task).
// Placeholders: {task_name}, {object_list_str}, {time_length}.
inline constexpr const char* kDiscovery = R"(Task: {task_name}
Objects in the scene: {object_list_str}
Video duration: {time_length} seconds

Analyze the provided video and answer the following step by step:
1. Identify the primitive actions involved in the task (e.g., approach, pick up, place).
2. For each action, determine the temporal boundaries using video frame analysis:
    - Start time: When the action first becomes visible.
    - End time: When the action's completion is first verifiable.
    - Use 0.5-second intervals as the minimal time unit.
    - Ensure boundaries cover the entire {time_length}-second duration.
3. For each boundary, provide a concise description of the robot's action:
    - Omit the subject.
    - Use verb-noun structure (e.g., "approach object1", "place object2 on object3").
    - Each boundary should only contain one action.
    - Refer to objects using names from {object_list_str}.

Provide the final output in JSON format as follows:
<ANSWER> Explanation of the identified actions and their temporal boundaries. Do not use "and" to connect multiple actions in one boundary. </ANSWER>

{
    "task_skill_count": <int>,
    "skill_details": [
        {
            "skill_number": 1,
            "temporal_boundary": [<start_time>, <end_time>],
            "description": "<verb noun action description>"
        },
        ...
    ]
})";

// Stage 2, skill-aligned segmentation (every other demonstration of the task) with the
// discovered skills as a fixed template. Placeholders: {task_name}, {object_list_str},
// {time_length}, {skill_count}, {skill_description}.
inline constexpr const char* kSegmentation = R"(Task: {task_name}
Objects in the scene: {object_list_str}
Video duration: {time_length} seconds
Skill count: {skill_count}

Given a video of robot executing the task, it has been segmented into {skill_count} skills: {skill_description}.
Analyze the provided video and answer the following step by step:
1. Understand the skill descriptions and the video.
2. For each skill, determine the temporal boundaries using video frame analysis:
    - Start time: When the skill's action first becomes visible.
    - End time: When the skill's completion is first verifiable.
    - Use 0.5-second intervals as the minimal time unit.
    - Ensure boundaries cover the entire {time_length}-second duration.
    - Skill must be temporally contiguous and non-overlapping.
3. Keep each skill's description unchanged from the provided list.

Provide the final output in JSON format as follows:
<ANSWER> Explanation of the identified actions and their temporal boundaries. </ANSWER>
{
    "task_skill_count": <int>,
    "skill_details": [
        {
            "skill_number": 1,
            "temporal_boundary": [<start_time>, <end_time>],
            "description": "<original_skill_description>"
        },
        ...
    ]
})";

// Ours: the video is sent as still frames, so the model is told when each one was taken.
// Placeholders: {frame_count}, {frame_interval}, {last_frame_time}.
inline constexpr const char* kFrameNote =
    "The video is given as {frame_count} frames in time order, one every {frame_interval} "
    "seconds: frame 1 is at 0 seconds and frame {frame_count} at {last_frame_time} seconds.";

// Ours: sent after an answer that could not be used. Placeholder: {problems}.
inline constexpr const char* kRetry =
    "Your answer could not be used: {problems}\n"
    "Answer again. Follow the instructions above exactly and give the final JSON after the "
    "<ANSWER> ... </ANSWER> explanation.";

}  // namespace smodp::annotate::prompts
