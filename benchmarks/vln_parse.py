"""Parse check of a VLN episode file: does the parser recover what the generator wrote?

    python -m benchmarks.vln_parse EPISODES [--json]

Each episode's instruction is parsed; a row is right when the target phrase and the landmark
set both equal the generator's (``info["target_phrase"]``, ``info["landmark_phrases"]``: the
phrases as written, without articles), the criterion of
(:func:`r2f.testing.instructions.row_correct`). Episodes without those fields are skipped.
Wrong rows are listed. With ``--json`` the last line is a JSON object with the numbers.
"""

from __future__ import annotations

import argparse
import json
import sys

from r2f.eval.episodes import load_episodes
from r2f.language.parser import InstructionParseError, parse_instruction
from r2f.testing.instructions import row_correct


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("episodes", help="VLN episode file (json.gz)")
    ap.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    args = ap.parse_args(argv)
    rows = correct = 0
    wrong: list[dict[str, object]] = []
    for ep in load_episodes(args.episodes):
        info = ep.info or {}
        if not ep.instruction_text or "target_phrase" not in info:
            continue
        rows += 1
        want_t, want_l = str(info["target_phrase"]), [str(x) for x in info["landmark_phrases"]]
        try:
            p = parse_instruction(ep.instruction_text)
            got_t, got_l = p.target.text, [lm.text for lm in p.landmarks]
        except InstructionParseError as e:
            got_t, got_l = f"<error: {e}>", []
        if row_correct(got_t, got_l, want_t, want_l):
            correct += 1
        else:
            wrong.append({"episode": ep.episode_id, "text": ep.instruction_text, "want": [want_t, want_l],
                          "got": [got_t, got_l]})
    if rows == 0:
        print(f"{args.episodes}: no episode carries target_phrase / landmark_phrases", file=sys.stderr)
        return 2
    for w in wrong:
        print(f"WRONG {w['episode']}: {w['text']!r}: want {w['want']}, got {w['got']}")
    print(f"{args.episodes}: {correct}/{rows} = {correct / rows:.3f} parsed exactly")
    if args.json:
        print(json.dumps({"benchmark": "vln-parse", "rows": rows, "correct": correct,
                          "accuracy": correct / rows, "wrong": wrong}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
