"""Per-encoder calibrated thresholds (detector tau_g, VLN landmark tau_l, synonym tau_syn).

Similarity ranges differ per embedding space, so each encoder carries its own
:class:`~r2f.perception.base.EncoderThresholds`.
"""

from __future__ import annotations

from r2f.perception.base import EncoderThresholds

NARADIO_THRESHOLDS = EncoderThresholds(
    tau_g=0.14,
    tau_l=0.11,
    tau_syn=0.60,
    source="R2F paper, Sec. III Implementation Details (NA-RADIO, SigLIP space)",
)
"""NA-RADIO (RADIO v2.5 + SigLIP adaptor), the paper's values; SigLIP-space similarities of
informative patches lie in [-0.10, 0.15] (paper, caption of the NA-RADIO feature-map figure).

============  =====  =====================================================================
threshold     paper  authors' released code (MIT, linked from lab-rococo-sapienza.github.io/r2f)
============  =====  =====================================================================
tau_g         0.14   0.14 (max patch similarity for 3 frames)
tau_l         0.11   0.10 (landmark threshold; needs >= ceil(0.6 n) landmarks)
tau_syn       0.60   unknown: no synonym threshold found in the released code
============  =====  =====================================================================

The preset follows the paper. Neither the paper nor the code says which RADIO v2.5 size (B, L
or H) or input resolution the values were tuned for; whether they carry over between sizes
is unknown. None of them has been measured here (no RADIO weights on the development
machines).
"""

NACLIP_THRESHOLDS = EncoderThresholds(
    tau_g=0.14,
    tau_l=0.11,
    tau_syn=0.60,
    source="unknown for CLIP ViT-B/16: placeholders (the SigLIP values) so the pipeline runs; "
    "calibrate with real weights before trusting detections",
)
"""NACLIP (open_clip ViT-B-16, CLIP space): all three values are unknown. The paper uses NA-RADIO
only, the authors' code has no CLIP preset, and no CLIP weights are on the development machines
to measure them. The numbers are the SigLIP ones, kept only so the encoder can be run; CLIP
patch/text similarities lie in another range, so detections with them mean nothing until the
thresholds are measured (e.g. with an adaptation of ``benchmarks/calibration.py``).
"""

LABEL_MINILM_THRESHOLDS = EncoderThresholds(
    tau_g=0.723,
    tau_l=0.758,
    tau_syn=0.651,
    source="measured: python scripts/calibrate_label_encoder.py --json "
    "(ProcTHOR asset DB, 109 objectTypes + structure; all-MiniLM-L6-v2)",
)
"""Label encoder (all-MiniLM-L6-v2 text space), measured 2026-12-12 with
``python scripts/calibrate_label_encoder.py --houses <procthor_tiny_train.jsonl.gz> --json``.

tau_g = 0.723 (balanced accuracy 1.0 over the six ObjectNav queries, but a thin margin):
pure-patch similarity of each query to its targets vs the best non-target category:

======  =====================================  ====================================
query   targets (pure patch)                   best non-targets
======  =====================================  ====================================
chair   Chair 1.000, ArmChair 0.830            Sofa 0.610, Desk 0.601, Stool 0.598
bed     Bed 1.000                              DogBed 0.666, Pillow 0.540
toilet  Toilet 1.000                           ToiletPaper 0.720, Stool 0.669
sofa    Sofa 1.000                             Chair 0.610, Ottoman 0.533
plant   HousePlant 0.726 ("house plant")       Tomato 0.570, Pot 0.510
tv      Television 0.958                       TVStand 0.629, Watch 0.493
======  =====================================  ====================================

The ObjectNav words differ from the objectTypes but still match: plant ~ "house plant"
0.726 (the weakest target; "houseplant" as one word would give only 0.480, hence the
camel-case split), tv ~ "television" 0.958. The tightest pair is plant/HousePlant 0.726
against toilet/ToiletPaper 0.720. Blended boundary patches (target fraction f mixed with
wall/floor) at f = 0.75 / 0.5 / 0.25: Chair+Wall 0.961 / 0.807 / 0.555, ArmChair+Wall
0.834 / 0.730 / 0.518, Toilet+Wall 0.965 / 0.836 / 0.624, HousePlant+Wall 0.737 / 0.674 /
0.535, Television+Wall 0.941 / 0.842 / 0.666: half-covered patches of most targets pass
tau_g, plants need >= ~3/4 coverage. "chair" ranks ArmChair 0.830 > Sofa 0.610 > Bed 0.360.

tau_l = 0.758 (balanced accuracy 0.882 over 31 VLN landmark words): best similarity to a
matching category vs the best non-matching one. Misses: picture~Painting 0.405,
nightstand~SideTable 0.351, chest of drawers~Dresser 0.592, armchair~"arm chair" 0.635,
shelf~ShelvingUnit 0.690; false matches above it: door~Doorway 0.798, towel~TowelHolder
0.785.

tau_syn = 0.651 (balanced accuracy only 0.624): WordNet lemmas of a word's first
noun.artifact sense (keep, e.g. couch~sofa 0.856, trash can~garbage can 0.889) vs lemmas of
its non-object senses (reject, e.g. chair~chairwoman 0.719, sink~sinkhole 0.792). MiniLM
text similarity separates WordNet senses poorly; the value is the best split measured.
"""

PRESETS: dict[str, EncoderThresholds] = {
    "naradio": NARADIO_THRESHOLDS,
    "naclip": NACLIP_THRESHOLDS,
    "label": LABEL_MINILM_THRESHOLDS,
}
"""Thresholds by encoder name."""
