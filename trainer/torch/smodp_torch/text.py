"""models::lexical_embedding reproduced exactly (the built-in deterministic text encoder)."""

import math

import numpy as np

from .diffusion import initial_noise


def fnv1a(s):
    h = 0xCBF29CE484222325
    for c in s.encode("utf-8"):
        h ^= c
        h = (h * 0x100000001B3) & ((1 << 64) - 1)
    return h


def lexical_embedding(text, dim):
    """float32 numpy [dim], unit length (zeros for text without words)."""
    acc = np.zeros(dim, dtype=np.float64)

    def add(feature, weight):
        # C++ multiplies a float weight by a float sample (exact for 1 and 0.5), sums in double.
        v = initial_noise(fnv1a(feature), dim).astype(np.float64)
        acc[:] += weight * v

    words, word = [], []
    for b in text.encode("utf-8"):
        ch = chr(b)
        # std::isalnum / std::tolower in the "C" locale: ASCII only.
        if b < 128 and ch.isalnum():
            word.append(ch.lower())
        elif word:
            words.append("".join(word))
            word = []
    if word:
        words.append("".join(word))
    for w in words:
        add("w:" + w, 1.0)
        padded = "#" + w + "#"
        for i in range(len(padded) - 2):
            add("t:" + padded[i:i + 3], 0.5)
    # A plain left-to-right sum, as the C++ loop does (not numpy's pairwise summation).
    ss = 0.0
    for x in acc.tolist():
        ss += x * x
    n = math.sqrt(ss)
    out = np.zeros(dim, dtype=np.float32)
    if n > 0.0:
        out[:] = acc / n
    return out
