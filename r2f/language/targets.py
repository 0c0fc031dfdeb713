"""The texts a target is searched for: its phrase, its name without adjectives, and their
compound spellings.

A target phrase such as "large plant" embeds far from what a label or an image
region is called ("house plant": 0.588 in all-MiniLM-L6-v2 text space, below
the detection threshold; "plant": 0.726), and "armchair" far from "arm chair"
(0.635). Size, colour and material words cannot be checked by a category-level
detector anyway, so the target is scored as the best of several forms:

1. the phrase itself ("large wooden armchair"),
2. its name without adjectival and numeric modifiers (:attr:`NounPhrase.name`,
   "armchair"; noun compounds stay: "coffee table", never "table"),
3. the other spelling of a compound noun ending either of them ("arm chair";
   :mod:`r2f.language.compounds`).

WordNet synonyms are deliberately not used for the target: "toilet" has the
synonym "stool", and detecting stools as toilets is worse than missing a rare
synonym.
"""

from __future__ import annotations

from r2f.language.compounds import CompoundConfig, compound_spellings
from r2f.language.parser import NounPhrase


def target_forms(
    target: NounPhrase | str, config: CompoundConfig | None = None, spellings: bool = True
) -> list[str]:
    """Unique lower-case forms of a target (see the module docstring), the phrase first.

    A plain string (an ObjectNav category) has no parse: its forms are the string and its
    compound spellings. ``spellings=False`` leaves out the compound spellings (and needs no
    WordNet). Raises ``ValueError`` for an empty target.
    """
    if isinstance(target, NounPhrase):
        bases = [target.text, target.name]
    else:
        bases = [" ".join(target.lower().split())]
    if not bases[0]:
        raise ValueError("empty target phrase")
    out: list[str] = []
    for base in bases:
        for form in (base, *(compound_spellings(base, config) if spellings else ())):
            if form and form not in out:
                out.append(form)
    return out
