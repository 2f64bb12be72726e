// Pieces of the annotator shared between its source files (not part of the public API).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace smodp::annotate::detail {

// Replaces every {name} in `text` by its value; unknown placeholders are left as they are.
std::string fill_prompt(const std::string& text, const std::map<std::string, std::string>& vals);

// Seconds as the prompts show them: one decimal for values on the 0.5 s grid ("7.5", "8.0"),
// otherwise the shortest exact-looking form ("0.25").
std::string format_seconds(double s);

std::string base64_encode(const uint8_t* data, size_t n);

// An S*S*3 RGB frame encoded as "jpeg" or "png" (OpenCV), optionally rotated by 180 degrees.
std::vector<uint8_t> encode_frame(const uint8_t* rgb, int size, const std::string& format,
                                  int jpeg_quality, bool rotate180);

struct HttpResponse {
  long status = 0;  // 0 if no HTTP response arrived
  std::string body;
  std::string error;  // transport error (connection refused, timeout, ...)
  bool timed_out = false;
};

// POSTs a JSON body; never throws for network problems (they are in the response).
HttpResponse http_post_json(const std::string& url, const std::string& body,
                            const std::string& api_key, double timeout_s);

// {endpoint}/v1/chat/completions, without doubling a /v1 the endpoint already ends with.
std::string chat_completions_url(const std::string& endpoint);

// The text of choices[0].message.content of an OpenAI-style response (a string, or the
// concatenated text parts). Throws AnnotateError if the body is not such a response.
std::string completion_text(const std::string& body);

// Lower-cased, trimmed, inner white space collapsed, one trailing period dropped.
std::string normalize_description(const std::string& s);

}  // namespace smodp::annotate::detail
