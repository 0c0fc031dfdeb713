"""File names made from ids: distinct ids never share a name, and any id gives a usable name."""

from __future__ import annotations

from pathlib import Path

from r2f.files import MAX_STEM, file_stem


def test_distinct_ids_get_distinct_usable_names(tmp_path: Path) -> None:
    ids = [("s#0", "a/b"), ("s#0", "a_b"), ("s#0", "a:b"), ("s#1", "a_b"), ("x", "0-1"), ("y", "0-1"),
           ("s#0", "x" * 5000), ("s#0", "x" * 4999), ("s#0", ".."), ("s#0", ""), ("s#0", "é")]  # fmt: skip
    stems = [file_stem(*i) for i in ids]
    assert len(set(stems)) == len(ids)
    for stem in stems:
        assert 0 < len(stem) <= MAX_STEM and "/" not in stem and stem not in (".", "..")
        (tmp_path / f"{stem}.rrd").write_text("ok")  # the file system takes it
    assert file_stem("0-1") == "0-1" and file_stem("a_b") == "a_b"  # plain ids stay readable
    assert file_stem("s#0", "a/b") == file_stem("s#0", "a/b")  # stable
