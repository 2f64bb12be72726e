#!/usr/bin/python3
"""A stand-in for a vision-language model behind an OpenAI-compatible chat-completions endpoint.

It checks the shape of every request the annotator sends and answers from a scenario file of
recorded responses, so the tests can drive every parsing, validation, retry and resume path.

usage: fake_vlm.py --scenario S.json --port-file P --log L.jsonl

Scenario: {"model": name, "rules": [{"task": instruction, "stage": 1|2, "duration": "7.5",
  "frames": n (optional), "skills": [descriptions expected in a stage-2 prompt] (optional),
  "responses": [{"content": text} | {"status": code, "body": text} | {"delay": s, ...} |
  {"raw": text}]}]}. A rule's responses are served in order; the last one repeats.
Every request is logged as one JSON line; a request of the wrong shape is answered 400.
"""
import argparse
import base64
import json
import re
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

PLACEHOLDER = re.compile(r"\{(task_name|object_list_str|time_length|skill_count|skill_description"
                         r"|frame_count|frame_interval|last_frame_time|problems)\}")


def text_of(content):
    if isinstance(content, str):
        return content
    return "\n".join(p.get("text", "") for p in content if p.get("type") == "text")


def shape_errors(req, scenario):
    errs = []
    if req.get("model") != scenario["model"]:
        errs.append("model is %r, expected %r" % (req.get("model"), scenario["model"]))
    if req.get("temperature") != 0:
        errs.append("temperature is not 0")
    msgs = req.get("messages")
    if not isinstance(msgs, list) or len(msgs) < 2 or len(msgs) % 2:
        return errs + ["messages must be system, user, then assistant/user pairs"]
    if msgs[0].get("role") != "system" or not isinstance(msgs[0].get("content"), str):
        errs.append("messages[0] is not a system message")
    if msgs[1].get("role") != "user" or not isinstance(msgs[1].get("content"), list):
        errs.append("messages[1] is not a user message with a content list")
        return errs
    for i in range(2, len(msgs)):
        want = "assistant" if i % 2 == 0 else "user"
        if msgs[i].get("role") != want:
            errs.append("messages[%d] is not %s" % (i, want))
    content = msgs[1]["content"]
    prompt = text_of(content)
    if PLACEHOLDER.search(prompt):
        errs.append("unfilled placeholder in the prompt")
    for field in ("Task: ", "Objects in the scene: ", "Video duration: "):
        m = re.search("^" + field + "(.*)$", prompt, re.M)
        if not m or not m.group(1).strip():
            errs.append("prompt field %r missing or empty" % field)
    images = [p for p in content if p.get("type") == "image_url"]
    if not images:
        errs.append("no images")
    for p in images:
        url = p.get("image_url", {}).get("url", "")
        m = re.match(r"data:image/(jpeg|png);base64,(.*)$", url, re.S)
        if not m:
            errs.append("image url is not a base64 data URL")
            break
        raw = base64.b64decode(m.group(2), validate=True)
        magic = b"\xff\xd8\xff" if m.group(1) == "jpeg" else b"\x89PNG\r\n\x1a\n"
        if not raw.startswith(magic):
            errs.append("image bytes are not %s" % m.group(1))
            break
    return errs


class Server(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, addr, scenario, log_path):
        super().__init__(addr, Handler)
        self.scenario = scenario
        self.log_path = log_path
        self.lock = threading.Lock()
        self.counters = [0] * len(scenario["rules"])


class Handler(BaseHTTPRequestHandler):
    def log_message(self, *args):
        pass

    def reply(self, status, body, ctype="application/json"):
        data = body.encode()
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        try:
            self.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client gave up (a timeout test)

    def do_POST(self):
        srv = self.server
        body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
        entry = {"path": self.path}
        try:
            req = json.loads(body)
        except ValueError:
            req = None
        errs = []
        if self.path != "/v1/chat/completions":
            errs.append("path is " + self.path)
        if "application/json" not in self.headers.get("Content-Type", ""):
            errs.append("content type is not JSON")
        if not isinstance(req, dict):
            errs.append("body is not a JSON object")
            req = {}
        else:
            errs += shape_errors(req, srv.scenario)
        prompt = text_of(req["messages"][1]["content"]) if not errs else ""
        task = re.search(r"^Task: (.*)$", prompt, re.M)
        dur = re.search(r"^Video duration: (.*) seconds$", prompt, re.M)
        stage = 2 if re.search(r"^Skill count: ", prompt, re.M) else 1
        entry.update(task=task.group(1) if task else None, duration=dur.group(1) if dur else None,
                     stage=stage, messages=len(req.get("messages", [])))
        if not errs:
            content = req["messages"][1]["content"]
            entry["images"] = sum(1 for p in content if p.get("type") == "image_url")
            entry["image_type"] = next(p["image_url"]["url"][5:15] for p in content
                                       if p.get("type") == "image_url")
            entry["prompt"] = prompt
            if len(req["messages"]) > 2:
                entry["retry_text"] = text_of(req["messages"][-1]["content"])
        rule_index = None
        if not errs:
            for i, r in enumerate(srv.scenario["rules"]):
                if r["task"] == entry["task"] and r["stage"] == stage and \
                        r["duration"] == entry["duration"]:
                    rule_index = i
                    break
            if rule_index is None:
                errs.append("no recorded response for task %r stage %d duration %s" %
                            (entry["task"], stage, entry["duration"]))
        if rule_index is not None:
            rule = srv.scenario["rules"][rule_index]
            if "frames" in rule and entry["images"] != rule["frames"]:
                errs.append("%d images, expected %d" % (entry["images"], rule["frames"]))
            if stage == 2:
                for s in rule.get("skills", []):
                    if '"%s"' % s not in prompt:
                        errs.append("stage-2 prompt does not list skill %r" % s)
                m = re.search(r"^Skill count: (\d+)$", prompt, re.M)
                if rule.get("skills") and (not m or int(m.group(1)) != len(rule["skills"])):
                    errs.append("wrong skill count in the stage-2 prompt")
        with srv.lock:
            attempt = None
            if rule_index is not None and not errs:
                attempt = srv.counters[rule_index]
                srv.counters[rule_index] += 1
            entry.update(rule=rule_index, attempt=attempt, shape_errors=errs)
            with open(srv.log_path, "a") as f:
                f.write(json.dumps(entry) + "\n")
        if errs:
            self.reply(400, json.dumps({"error": {"message": "; ".join(errs)}}))
            return
        responses = srv.scenario["rules"][rule_index]["responses"]
        resp = responses[min(attempt, len(responses) - 1)]
        if resp.get("delay"):
            time.sleep(resp["delay"])
        if "status" in resp:
            self.reply(resp["status"], resp.get("body", "server error"), "text/plain")
        elif "raw" in resp:
            self.reply(200, resp["raw"])
        else:
            self.reply(200, json.dumps({
                "id": "fake", "object": "chat.completion", "model": srv.scenario["model"],
                "choices": [{"index": 0, "finish_reason": "stop",
                             "message": {"role": "assistant", "content": resp["content"]}}]}))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--port-file", required=True)
    ap.add_argument("--log", required=True)
    a = ap.parse_args()
    with open(a.scenario) as f:
        scenario = json.load(f)
    srv = Server(("127.0.0.1", 0), scenario, a.log)
    # Written only once the socket listens, so the test can connect as soon as it sees it.
    tmp = a.port_file + ".tmp"
    with open(tmp, "w") as f:
        f.write(str(srv.server_address[1]))
    import os
    os.rename(tmp, a.port_file)
    srv.serve_forever()


if __name__ == "__main__":
    main()
