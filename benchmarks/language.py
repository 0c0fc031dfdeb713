"""Benchmark: instruction parsing + lexical variant generation, per instruction.

Models (spaCy pipeline, WordNet, all-MiniLM-L6-v2) are loaded first and timed
separately; then every instruction of the parser test table is parsed and its
landmarks expanded into WordNet variants filtered in MiniLM space (the variant
cache is cleared before each instruction, so every call embeds its candidates).

    python -m benchmarks.language [--repeat 3] [--threads 1] [--json]
    python -m benchmarks.language --accuracy [--json]

``--accuracy`` instead measures parse accuracy (a row is right when the target phrase and the
landmark set are both exactly right) on the tuning table and on the held-out untuned table, and lists
the rows it gets wrong.

Wall-clock and process CPU time are both reported: on a shared, loaded machine
the wall time of torch's multi-threaded forward passes inflates badly (hence
``--threads 1`` by default), while CPU time stays close to the unloaded cost.

With ``--json`` the last line of output is a JSON object with the numbers.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import statistics
import sys
import time

log = logging.getLogger("benchmarks.language")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--repeat", type=int, default=3, help="passes over the instruction table")
    ap.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch intra-op threads (default 1: short text batches gain nothing from more, "
                    "and spin-waiting threads inflate badly on a shared machine; 0 = torch's default)")
    ap.add_argument("--accuracy", action="store_true",
                    help="measure parse accuracy on the tuning and untuned tables (no timing)")
    args = ap.parse_args(argv)
    if args.accuracy:
        return accuracy(args.json)
    import torch

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")

    from r2f.language.parser import InstructionParser, load_spacy
    from r2f.language.variants import VariantConfig, VariantGenerator
    from r2f.language.wordnet import load_wordnet
    from r2f.perception.text import MiniLMTextModel
    from r2f.testing.instructions import INSTRUCTION_TABLE

    load: dict[str, float] = {}
    t = time.perf_counter()
    load_spacy()
    load["spacy_s"] = time.perf_counter() - t
    t = time.perf_counter()
    load_wordnet()
    load["wordnet_s"] = time.perf_counter() - t
    t = time.perf_counter()
    embed = MiniLMTextModel.shared().embed
    embed(["warm up"])
    load["minilm_s"] = time.perf_counter() - t

    parser = InstructionParser()
    gen = VariantGenerator(embed, VariantConfig(cache_size=0))
    texts = [row[0] for row in INSTRUCTION_TABLE]
    for text in texts:  # warm-up pass (first-use caches inside spaCy/WordNet/torch)
        gen.variants_many(parser.parse(text).landmarks)

    parse_ms: list[float] = []
    variant_ms: list[float] = []
    total_ms: list[float] = []
    cpu_ms: list[float] = []
    n_landmarks = 0
    for _ in range(args.repeat):
        for text in texts:
            c0 = time.process_time()
            t0 = time.perf_counter()
            parsed = parser.parse(text)
            t1 = time.perf_counter()
            gen.variants_many(parsed.landmarks)
            t2 = time.perf_counter()
            cpu_ms.append((time.process_time() - c0) * 1e3)
            parse_ms.append((t1 - t0) * 1e3)
            variant_ms.append((t2 - t1) * 1e3)
            total_ms.append((t2 - t0) * 1e3)
            n_landmarks += len(parsed.landmarks)

    def stats(xs: list[float]) -> dict[str, float]:
        xs_sorted = sorted(xs)
        return {
            "mean_ms": statistics.fmean(xs),
            "median_ms": statistics.median(xs),
            "p95_ms": xs_sorted[min(len(xs) - 1, int(0.95 * len(xs)))],
            "max_ms": xs_sorted[-1],
        }

    result = {
        "benchmark": "language",
        "instructions": len(texts),
        "repeat": args.repeat,
        "landmarks_per_instruction": n_landmarks / len(total_ms),
        "load": load,
        "parse": stats(parse_ms),
        "variants": stats(variant_ms),
        "total": stats(total_ms),
        "total_cpu": stats(cpu_ms),
        "torch_threads": torch.get_num_threads(),
        "target_ms": 50.0,
        "meets_target": statistics.fmean(total_ms) < 50.0,
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_1m": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        },
    }
    print(f"models loaded: spaCy {load['spacy_s']:.2f} s, WordNet {load['wordnet_s']:.2f} s, "
          f"MiniLM {load['minilm_s']:.2f} s")
    print(f"{len(texts)} instructions x {args.repeat}, "
          f"{result['landmarks_per_instruction']:.2f} landmarks each, torch threads "
          f"{result['torch_threads']}, load average {result['machine']['loadavg_1m']}")
    for key in ("parse", "variants", "total", "total_cpu"):
        s = result[key]
        assert isinstance(s, dict)
        print(f"  {key:10s} mean {s['mean_ms']:6.2f} ms  median {s['median_ms']:6.2f}  "
              f"p95 {s['p95_ms']:6.2f}  max {s['max_ms']:6.2f}")
    print(f"target < 50 ms per instruction: {'met' if result['meets_target'] else 'NOT met'}")
    if args.json:
        print(json.dumps(result))
    return 0


def accuracy(as_json: bool) -> int:
    """Parse accuracy per table; a row is right when target and landmark set both match."""
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    from r2f.language.parser import InstructionParseError, InstructionParser
    from r2f.testing.instructions import INSTRUCTION_TABLE, INSTRUCTION_TABLE_UNTUNED, row_correct

    parser = InstructionParser()
    result: dict[str, object] = {"benchmark": "language-accuracy"}
    for name, rows in (("tuning", INSTRUCTION_TABLE), ("untuned", INSTRUCTION_TABLE_UNTUNED)):
        wrong: list[dict[str, object]] = []
        for text, target, landmarks in rows:
            try:
                parsed = parser.parse(text)
                got_target, got_landmarks = parsed.target.text, parsed.landmark_texts
            except InstructionParseError as exc:
                got_target, got_landmarks = f"<error: {exc}>", []
            if not row_correct(got_target, got_landmarks, target, landmarks):
                wrong.append({"text": text, "got": [got_target, got_landmarks], "want": [target, landmarks]})
        n, correct = len(rows), len(rows) - len(wrong)
        result[name] = {"rows": n, "correct": correct, "accuracy": correct / n, "wrong": wrong}
        print(f"{name:8s} {correct}/{n} = {correct / n:.3f}")
        for w in wrong:
            print(f"  wrong: {w['text']!r}: got {w['got']}, want {w['want']}")
    if as_json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
