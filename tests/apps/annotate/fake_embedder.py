#!/usr/bin/python3
"""A stand-in for a sentence encoder behind an OpenAI-compatible /v1/embeddings endpoint.

Each text's vector is the sum of one pseudo-random vector per word (seeded by the word), so
texts sharing words are similar, as with a real encoder. Checks every request's shape and
answers from a scenario, so tests can drive the retry, validation and resume paths.

usage: fake_embedder.py --scenario S.json --port-file P --log L.jsonl

Scenario: {"model": name, "dim": n, "responses": [{"ok": true} | {"status": code, "body": text}
  | {"raw": text} | {"drop_last": true} | {"zero": true}]}. Responses are served in request
order; the last one repeats. Every request is logged as one JSON line.
"""
import argparse
import hashlib
import json
import os
import random
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


def word_vector(word, dim):
    seed = int.from_bytes(hashlib.sha256(word.encode()).digest()[:8], "little")
    rng = random.Random(seed)
    return [rng.gauss(0.0, 1.0) for _ in range(dim)]


def text_vector(text, dim):
    v = [0.0] * dim
    for w in text.lower().split():
        for k, x in enumerate(word_vector(w, dim)):
            v[k] += x
    return v


class Server(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, addr, scenario, log_path):
        super().__init__(addr, Handler)
        self.scenario = scenario
        self.log_path = log_path
        self.count = 0
        self.lock = threading.Lock()


class Handler(BaseHTTPRequestHandler):
    def log_message(self, *args):
        pass

    def reply(self, status, body):
        data = body.encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def do_POST(self):
        s = self.server
        req = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))) or b"{}")
        with s.lock:
            n = s.count
            s.count += 1
            with open(s.log_path, "a") as f:
                f.write(json.dumps({"path": self.path, "request": req}) + "\n")
        sc = s.scenario
        if self.path != "/v1/embeddings":
            return self.reply(404, json.dumps({"error": "no route " + self.path}))
        inputs = req.get("input")
        if req.get("model") != sc["model"] or not isinstance(inputs, list) or not all(
                isinstance(t, str) for t in inputs):
            return self.reply(400, json.dumps({"error": "bad request shape"}))
        responses = sc.get("responses") or [{"ok": True}]
        r = responses[min(n, len(responses) - 1)]
        if "status" in r:
            return self.reply(r["status"], r.get("body", ""))
        if "raw" in r:
            return self.reply(200, r["raw"])
        data = [{"object": "embedding", "index": i, "embedding": text_vector(t, sc["dim"])}
                for i, t in enumerate(inputs)]
        data.reverse()  # servers may answer in any order; "index" decides
        if r.get("drop_last"):
            data = data[:-1]
        if r.get("zero"):
            data[0]["embedding"] = [0.0] * sc["dim"]
        self.reply(200, json.dumps({"object": "list", "model": sc["model"], "data": data}))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--port-file", required=True)
    ap.add_argument("--log", required=True)
    a = ap.parse_args()
    with open(a.scenario) as f:
        scenario = json.load(f)
    srv = Server(("127.0.0.1", 0), scenario, a.log)
    with open(a.port_file + ".tmp", "w") as f:
        f.write(str(srv.server_address[1]))
    os.replace(a.port_file + ".tmp", a.port_file)
    srv.serve_forever()


if __name__ == "__main__":
    main()
