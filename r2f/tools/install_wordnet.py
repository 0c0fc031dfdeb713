"""Install WordNet 3.0 for nltk offline, from Debian's ``wordnet-base`` (run by ./scripts/setup.sh).

Debian's ``wordnet-base`` package installs the WordNet 3.0 database flat in
``/usr/share/wordnet`` (``data.noun``, ``index.noun``, ``noun.exc``, ...).
nltk's ``WordNetCorpusReader`` wants the same files under
``<NLTK_DATA>/corpora/wordnet/`` plus a ``lexnames`` file (the numbered list of
lexicographer files) that Debian does not ship. This module copies the files
and writes ``lexnames``; it is idempotent (files already present with the same
size are left alone). The runtime side is :mod:`r2f.language.wordnet`.

Command line::

    python -m r2f.tools.install_wordnet [--source DIR] [--target NLTK_DATA_DIR] [--force]
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

from r2f.language.wordnet import (
    WordNetUnavailableError,
    default_nltk_data_dir,
    load_wordnet,
    register_nltk_path,
)

logger = logging.getLogger(__name__)

#: The 45 WordNet 3.0 lexicographer file names, in lex_filenum order (0..44).
#: This is data of the WordNet database format (``lexnames(5WN)``), not a tunable.
WORDNET_LEXNAMES: tuple[str, ...] = (
    "adj.all", "adj.pert", "adv.all", "noun.Tops", "noun.act", "noun.animal",
    "noun.artifact", "noun.attribute", "noun.body", "noun.cognition",
    "noun.communication", "noun.event", "noun.feeling", "noun.food", "noun.group",
    "noun.location", "noun.motive", "noun.object", "noun.person", "noun.phenomenon",
    "noun.plant", "noun.possession", "noun.process", "noun.quantity", "noun.relation",
    "noun.shape", "noun.state", "noun.substance", "noun.time", "verb.body",
    "verb.change", "verb.cognition", "verb.communication", "verb.competition",
    "verb.consumption", "verb.contact", "verb.creation", "verb.emotion", "verb.motion",
    "verb.perception", "verb.possession", "verb.social", "verb.stative", "verb.weather",
    "adj.ppl",
)  # fmt: skip

_POS_NUMBER = {"adj": 3, "adv": 4, "noun": 1, "verb": 2}

#: Files nltk's reader opens (``index.sense`` is optional: only sense-key look-ups use it).
_REQUIRED_FILES: tuple[str, ...] = tuple(
    f"{kind}.{pos}" for kind in ("data", "index") for pos in ("noun", "verb", "adj", "adv")
) + tuple(f"{pos}.exc" for pos in ("noun", "verb", "adj", "adv"))
_OPTIONAL_FILES: tuple[str, ...] = ("cntlist.rev", "sentidx.vrb", "sents.vrb")
_SS_TYPE_NUMBER = {"n": 1, "v": 2, "a": 3, "r": 4, "s": 5}
_DATA_POS = ("noun", "verb", "adj", "adv")


@dataclass(frozen=True)
class WordNetSetupConfig:
    """Where the WordNet files come from and where they go.

    Attributes:
        source_dir: directory holding Debian's flat WordNet 3.0 files.
        nltk_data_dir: nltk data root to install into (``corpora/wordnet`` is
            created below it). ``None`` picks :func:`default_nltk_data_dir`.
    """

    source_dir: Path = Path("/usr/share/wordnet")
    nltk_data_dir: Path | None = None


def lexnames_text() -> str:
    """Contents of nltk's ``lexnames`` file: ``NN<TAB>name<TAB>pos-number`` per line."""
    lines = []
    for i, name in enumerate(WORDNET_LEXNAMES):
        lines.append(f"{i:02d}\t{name}\t{_POS_NUMBER[name.split('.')[0]]}\n")
    return "".join(lines)


def _check_lex_filenums(data_noun: Path) -> None:
    """Sanity-check that the data file's lex_filenum fields fit the lexnames table."""
    max_seen = -1
    with data_noun.open("r", encoding="latin-1") as fp:
        for line in fp:
            if line.startswith("  "):  # licence header
                continue
            fields = line.split(" ", 3)
            if len(fields) >= 2:
                max_seen = max(max_seen, int(fields[1]))
    if max_seen >= len(WORDNET_LEXNAMES):
        raise WordNetUnavailableError(
            f"{data_noun} uses lexicographer file {max_seen}, beyond the "
            f"{len(WORDNET_LEXNAMES)} WordNet 3.0 names; is this WordNet 3.0?"
        )


def _strip_marker(word: str) -> str:
    """Drop an adjective's syntactic marker: ``galore(ip)`` -> ``galore``."""
    cut = word.find("(")
    return word[:cut] if cut >= 0 else word


def _read_synsets(path: Path) -> dict[int, tuple[int, str, list[tuple[str, int]], int | None]]:
    """Parse a ``data.<pos>`` file: offset -> (lex_filenum, ss_type, [(word, lex_id)], head offset).

    The head offset is the target of a satellite's ``&`` (similar-to) pointer.
    """
    out: dict[int, tuple[int, str, list[tuple[str, int]], int | None]] = {}
    with path.open("r", encoding="latin-1") as fp:
        for line in fp:
            if line.startswith("  "):  # licence header
                continue
            fields = line.split("|", 1)[0].split()
            offset, lex_filenum, ss_type = int(fields[0]), int(fields[1]), fields[2]
            w_cnt = int(fields[3], 16)
            words = [
                (_strip_marker(fields[4 + 2 * i]), int(fields[5 + 2 * i], 16)) for i in range(w_cnt)
            ]
            k = 4 + 2 * w_cnt
            p_cnt = int(fields[k])
            head = None
            for j in range(p_cnt):
                sym, target, tpos = fields[k + 1 + 4 * j], fields[k + 2 + 4 * j], fields[k + 3 + 4 * j]
                if ss_type == "s" and sym == "&" and tpos in ("a", "s") and head is None:
                    head = int(target)
            out[offset] = (lex_filenum, ss_type, words, head)
    return out


def index_sense_text(source_dir: Path) -> str:
    """Generate WordNet 3.0's ``index.sense`` (Debian's ``wordnet-base`` lacks it).

    nltk 3.10 reads it while loading (to map sense keys between versions). Each
    line is ``sense_key synset_offset sense_number tag_cnt``, sorted by key, with
    ``sense_key = lemma%ss_type:lex_filenum:lex_id:head_word:head_id`` as in
    WordNet's ``senseidx(5WN)``; sense numbers come from the ``index.<pos>``
    files and tag counts from ``cntlist.rev`` (0 when absent).
    """
    sense_number: dict[tuple[str, str, int], int] = {}
    for pos in _DATA_POS:
        with (source_dir / f"index.{pos}").open("r", encoding="latin-1") as fp:
            for line in fp:
                if line.startswith("  "):
                    continue
                fields = line.split()
                lemma, pos_letter = fields[0], fields[1]
                synset_cnt, p_cnt = int(fields[2]), int(fields[3])
                offsets = fields[6 + p_cnt : 6 + p_cnt + synset_cnt]
                for i, off in enumerate(offsets):
                    sense_number[(lemma, pos_letter, int(off))] = i + 1
    tag_cnt: dict[str, int] = {}
    cnt_path = source_dir / "cntlist.rev"
    if cnt_path.is_file():
        with cnt_path.open("r", encoding="latin-1") as fp:
            for line in fp:
                parts = line.split()
                if len(parts) == 3:
                    tag_cnt[parts[0]] = int(parts[2])
    lines: list[str] = []
    for pos in _DATA_POS:
        synsets = _read_synsets(source_dir / f"data.{pos}")
        for offset, (lex_filenum, ss_type, words, head) in synsets.items():
            index_pos = "a" if ss_type == "s" else ss_type
            head_word, head_id = "", ""
            if ss_type == "s" and head is not None and head in synsets:
                hw, hid = synsets[head][2][0]
                head_word, head_id = hw.lower(), f"{hid:02d}"
            for word, lex_id in words:
                lemma = word.lower()
                key = (
                    f"{lemma}%{_SS_TYPE_NUMBER[ss_type]}:{lex_filenum:02d}:{lex_id:02d}:"
                    f"{head_word}:{head_id}"
                )
                num = sense_number.get((lemma, index_pos, offset), 0)
                lines.append(f"{key} {offset:08d} {num} {tag_cnt.get(key, 0)}\n")
    lines.sort()
    return "".join(lines)


def install_wordnet(config: WordNetSetupConfig | None = None, force: bool = False) -> Path:
    """Copy the WordNet files into ``<nltk_data>/corpora/wordnet`` and write ``lexnames``.

    Idempotent: a file whose copy already exists with the same size is skipped
    unless ``force``.

    Returns:
        The nltk data root that now holds ``corpora/wordnet``.

    Raises:
        WordNetUnavailableError: the source files are missing (install Debian's
            ``wordnet-base``) or the target is not writable.
    """
    cfg = config or WordNetSetupConfig()
    src = cfg.source_dir
    missing = [name for name in _REQUIRED_FILES if not (src / name).is_file()]
    if missing:
        raise WordNetUnavailableError(
            f"WordNet 3.0 files not found in {src} (missing: {', '.join(missing)}). "
            "Install them with `sudo apt-get install wordnet-base` (Debian/Ubuntu), "
            "or pass --source pointing at a WordNet 3.0 dict directory."
        )
    root = cfg.nltk_data_dir or default_nltk_data_dir()
    dest = root / "corpora" / "wordnet"
    try:
        dest.mkdir(parents=True, exist_ok=True)
        copied = 0
        for name in _REQUIRED_FILES + _OPTIONAL_FILES:
            s = src / name
            if not s.is_file():
                continue
            d = dest / name
            if force or not d.is_file() or d.stat().st_size != s.stat().st_size:
                shutil.copyfile(s, d)
                copied += 1
        sense = dest / "index.sense"
        if force or not sense.is_file() or sense.stat().st_size == 0:
            sense.write_text(index_sense_text(src), encoding="latin-1")
            copied += 1
        lex = dest / "lexnames"
        text = lexnames_text()
        if force or not lex.is_file() or lex.read_text() != text:
            _check_lex_filenums(src / "data.noun")
            lex.write_text(text)
            copied += 1
    except OSError as exc:
        raise WordNetUnavailableError(
            f"cannot write WordNet into {dest}: {exc}. Set NLTK_DATA to a writable directory "
            "or pass --target."
        ) from exc
    logger.info("WordNet ready in %s (%d file(s) written)", dest, copied)
    return root


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: install WordNet for nltk and check it loads."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--source", type=Path, default=WordNetSetupConfig.source_dir,
                        help="directory with Debian's flat WordNet 3.0 files")
    parser.add_argument("--target", type=Path, default=None,
                        help="nltk data root (default: $NLTK_DATA, else <sys.prefix>/nltk_data)")
    parser.add_argument("--force", action="store_true", help="rewrite files even if present")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    cfg = WordNetSetupConfig(source_dir=args.source, nltk_data_dir=args.target)
    try:
        root = install_wordnet(cfg, force=args.force)
        register_nltk_path(root)
        wn = load_wordnet(cfg.nltk_data_dir)
        n = len(wn.synsets("drawer", pos="n"))
    except WordNetUnavailableError as exc:
        logger.error("%s", exc)
        return 1
    logger.info("nltk WordNet %s loads from %s ('drawer': %d noun synsets)", wn.get_version(), root, n)
    return 0


if __name__ == "__main__":
    sys.exit(main())
