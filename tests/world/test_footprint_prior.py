"""Category footprint priors: the statistics, the shipped table, and the centre they place."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from r2f.world.footprint_prior import (
    FootprintPrior,
    FootprintPriors,
    default_footprint_priors,
    summarise_footprints,
)
from r2f.world.target import TargetConfig, TargetEstimate, footprint_prior_centre, square_footprint_centre

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data" / "procthor"

# A single bed (2.08 x 1.25 m) and a sofa (2.15 x 0.95 m), as the shipped table has them.
BED = FootprintPrior(long_median=2.08, short_median=1.25, long_low=1.86, count=200)
SOFA = FootprintPrior(long_median=2.15, short_median=0.95, long_low=1.55, count=89)


def face_points(x0: float, x1: float, z: float, heights: tuple[float, float] = (0.1, 0.9)) -> np.ndarray:
    """Points on a vertical face x in [x0, x1] at depth z (the camera looks along -z from z = 5)."""
    xs, ys = np.linspace(x0, x1, 25), np.linspace(*heights, 9)
    return np.array([[x, y, z] for x in xs for y in ys])


CAMERA = np.array([0.0, 1.25, 5.0])


def test_deep_centre_ends_at_a_wall_but_not_at_a_headboard() -> None:
    """A bed seen by its foot (face at z = 0, camera along -z, top 0.9 m): a deep bed's centre lies
    1.21 m behind the face; with a wall 1.5 m behind it (occupied up to 2.5 m) and the cut on, the
    object ends there (centre 0.75 m behind); a headboard (occupied up to 1.3 m, below the band
    0.8-1.2 m over the top) does not cut; nor does anything with the cut off or without a map."""
    from tests.policy.test_state_machine import FakeDetection

    deep_bed = FootprintPrior(2.08, 1.25, 1.86, 200, long_high=2.42, short_high=1.79)
    pts = face_points(-0.62, 0.62, z=0.0)
    det = FakeDetection(
        score=0.9, fired=True, hit=True, point=pts[100], target_points=pts, camera_position=CAMERA
    )

    def behind_up_to(height: float):  # type: ignore[no-untyped-def]
        def occupied(p: np.ndarray) -> np.ndarray:
            p = np.asarray(p, float).reshape(-1, 3)
            return np.asarray((p[:, 2] <= -1.5) & (p[:, 1] > 0.0) & (p[:, 1] <= height))

        return occupied

    def deep_z(occupied, low: float | None) -> float:  # type: ignore[no-untyped-def]
        est = TargetEstimate(TargetConfig(category_footprint_prior=True, deep_wall_low=low))
        est.footprint_prior = deep_bed
        est.begin(pts[100], measured=True)
        est.refine(det)  # type: ignore[arg-type]
        centre = est.deep_centre(occupied)
        assert centre is not None
        return float(centre[2])

    wall, headboard = behind_up_to(2.5), behind_up_to(1.3)
    assert deep_z(wall, 0.8) == pytest.approx(-0.75, abs=0.03)
    assert deep_z(headboard, 0.8) == pytest.approx(-1.21, abs=0.02)
    assert deep_z(wall, None) == pytest.approx(-1.21, abs=0.02)
    assert deep_z(None, 0.8) == pytest.approx(-1.21, abs=0.02)
    with pytest.raises(ValueError, match="deep_wall_low"):
        TargetConfig(deep_wall_low=1.5, deep_wall_high=1.2)
    with pytest.raises(ValueError, match="deep_wall_low"):
        TargetConfig(deep_wall_low=-0.1)


def test_summary_matches_numpy_and_ignores_side_order() -> None:
    rng = np.random.default_rng(0)
    sides = rng.uniform(0.2, 2.5, size=(300, 2))
    prior = summarise_footprints(sides)
    long_side, short_side = sides.max(axis=1), sides.min(axis=1)
    assert prior.long_median == pytest.approx(np.median(long_side))
    assert prior.short_median == pytest.approx(np.median(short_side))
    assert prior.long_low == pytest.approx(np.percentile(long_side, 10.0))
    assert prior.long_high == pytest.approx(np.percentile(long_side, 90.0))
    assert prior.short_high == pytest.approx(np.percentile(short_side, 90.0))
    assert prior.count == 300
    assert summarise_footprints(sides[:, ::-1]) == prior
    with pytest.raises(ValueError, match="no objects"):
        summarise_footprints(np.zeros((0, 2)))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"long_median": float("nan")}, "long_median"),
        ({"short_median": -1.0}, "short_median"),
        ({"long_low": 0.0}, "long_low"),
        ({"short_median": 3.0}, "short_median 3.0 > long_median"),
        ({"count": 0}, "count"),
        ({"long_high": 1.9}, "long_high"),
        ({"short_high": float("inf")}, "short_high"),
    ],
)
def test_bad_prior_is_refused_naming_the_field(kwargs: dict[str, float], field: str) -> None:
    args = {"long_median": 2.0, "short_median": 1.0, "long_low": 1.8, "count": 3} | kwargs
    with pytest.raises(ValueError, match=field):
        FootprintPrior(**args)  # type: ignore[arg-type]


def test_depth_behind_a_face_is_the_other_side() -> None:
    assert BED.depth_behind(1.3) == 2.08  # a single bed's foot: its length is hidden
    assert BED.depth_behind(2.05) == 1.25  # its side: its width is hidden
    assert SOFA.depth_behind(0.95) == 2.15  # a sofa's arm
    # A table made before the high percentiles: the median stands in for them.
    assert BED.depth_behind(1.3, high=True) == 2.08 and BED.depth_behind(2.05, high=True) == 1.25
    deep = FootprintPrior(2.08, 1.25, 1.86, 200, long_high=2.42, short_high=1.79)
    assert deep.depth_behind(1.3, high=True) == 2.42 and deep.depth_behind(2.05, high=True) == 1.79
    assert deep.depth_behind(1.3) == 2.08


def test_deep_centre_spans_the_hidden_depth_a_deep_bed_would_have() -> None:
    """A bed seen by its foot (a 1.25 m face at z = 0, the camera along -z): the expected centre
    lies half the median length's hidden part behind the face, the deep one half the 90th
    percentile's; without a category prior the square prior's centre stands in, and an estimate
    without a measured blob has none."""
    from tests.policy.test_state_machine import FakeDetection

    deep_bed = FootprintPrior(2.08, 1.25, 1.86, 200, long_high=2.42, short_high=1.79)
    pts = face_points(-0.62, 0.62, z=0.0)
    det = FakeDetection(
        score=0.9, fired=True, hit=True, point=pts[100], target_points=pts, camera_position=CAMERA
    )
    est = TargetEstimate(TargetConfig(category_footprint_prior=True))
    est.footprint_prior = deep_bed
    assert est.deep_centre() is None  # no candidate yet
    est.begin(pts[100], measured=True)
    est.refine(det)  # type: ignore[arg-type]
    deep, expected = est.deep_centre(), est.hidden_centre
    assert deep is not None and expected is not None
    assert deep[0] == pytest.approx(0.0, abs=1e-9) and expected[2] == pytest.approx(-1.04, abs=0.02)
    assert deep[2] == pytest.approx(-1.21, abs=0.02)  # 2.42 / 2 behind the face
    square = TargetEstimate(TargetConfig(category_footprint_prior=False))
    square.begin(pts[100], measured=True)
    square.refine(det)  # type: ignore[arg-type]
    assert square.hidden_centre is not None
    assert np.allclose(square.deep_centre(), square.hidden_centre)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("prior", "face", "true_centre_z"),
    [
        (BED, (-0.62, 0.62), -1.04),  # a 1.25 x 2.08 bed seen by its foot at z = 0
        (BED, (-1.04, 1.04), -0.62),  # the same bed seen by its side
        (SOFA, (-0.47, 0.47), -1.07),  # a sofa seen by its arm
        (SOFA, (-1.07, 1.07), -0.47),  # and by its front
    ],
)
def test_prior_centre_lies_half_the_hidden_side_behind_the_face(
    prior: FootprintPrior, face: tuple[float, float], true_centre_z: float
) -> None:
    pts = face_points(*face, z=0.0)
    centre = footprint_prior_centre(pts, CAMERA, 2.0, prior)
    assert centre is not None
    assert centre[0] == pytest.approx(0.0, abs=1e-9)
    assert centre[2] == pytest.approx(true_centre_z, abs=0.08)
    assert centre[1] == pytest.approx(np.median(pts[:, 1]))


def test_prior_beats_the_square_prior_where_the_square_prior_is_wrong() -> None:
    """Seen end-on, a sofa looks 0.95 m wide: the square prior hides 0.95 m behind the arm and
    sends the approach to the sofa's end; the category knows 2.15 m is hidden."""
    arm = face_points(-0.47, 0.47, z=0.0)
    square = square_footprint_centre(arm, CAMERA, 2.0)
    prior = footprint_prior_centre(arm, CAMERA, 2.0, SOFA)
    assert square is not None and prior is not None
    true_z = -1.075
    assert abs(prior[2] - true_z) < 0.1 < abs(square[2] - true_z)


def test_nothing_hidden_when_the_points_are_already_deep() -> None:
    top = np.array([[x, 0.5, z] for x in np.linspace(-0.6, 0.6, 13) for z in np.linspace(-2.1, 0.0, 22)])
    assert footprint_prior_centre(top, CAMERA, 2.0, BED) is None
    assert footprint_prior_centre(np.zeros((0, 3)), CAMERA, 2.0, BED) is None


def test_estimate_uses_the_category_prior_only_when_configured() -> None:
    from tests.policy.test_state_machine import FakeDetection

    pts = face_points(-0.47, 0.47, z=0.0)
    det = FakeDetection(
        score=0.9, fired=True, hit=True, point=pts[100], target_points=pts, camera_position=CAMERA
    )
    centres = {}
    for on in (False, True):
        est = TargetEstimate(TargetConfig(category_footprint_prior=on))
        est.footprint_prior = SOFA
        est.begin(pts[100], measured=True)
        est.refine(det)  # type: ignore[arg-type]
        centres[on] = est.hidden_centre
    assert centres[False] is not None and centres[True] is not None
    assert np.allclose(centres[False], square_footprint_centre(pts, CAMERA, 2.0))
    assert np.allclose(centres[True], footprint_prior_centre(pts, CAMERA, 2.0, SOFA))
    # Without a prior for the category the square prior stays.
    est = TargetEstimate(TargetConfig(category_footprint_prior=True))
    est.begin(pts[100], measured=True)
    est.refine(det)  # type: ignore[arg-type]
    assert np.allclose(est.hidden_centre, centres[False])  # type: ignore[arg-type]


def test_shipped_table_has_the_objectnav_categories() -> None:
    table = default_footprint_priors()
    for name in ("bed", "chair", "sofa", "toilet", "plant", "tv", "arm chair", "television"):
        assert name in table, name
    bed, chair = table.get("bed"), table.get("chair")
    assert bed is not None and chair is not None
    assert 1.8 < bed.long_median < 2.4 and bed.short_median < bed.long_median
    assert bed.long_high is not None and bed.long_median < bed.long_high < 2.6
    assert chair.long_median < 0.8
    assert table.first_of(["nothing like it", "BED "]) == bed
    assert table.first_of(["nothing like it"]) is None
    assert "--houses" in table.source  # which houses it was measured on


def test_table_round_trip_and_bad_files(tmp_path: Path) -> None:
    table = FootprintPriors({"Bed": BED, "sofa": SOFA}, "test")
    path = tmp_path / "t.json"
    path.write_text(json.dumps(table.to_json()))
    back = FootprintPriors.load(path)
    assert back.get("bed") == BED and back.get("SOFA") == SOFA and back.source == "test"
    deep = FootprintPrior(2.08, 1.25, 1.86, 200, long_high=2.42, short_high=1.79)
    path.write_text(json.dumps(FootprintPriors({"bed": deep}).to_json()))
    assert FootprintPriors.load(path).get("bed") == deep
    path.write_text("{not json")
    with pytest.raises(ValueError, match="cannot read footprint prior table"):
        FootprintPriors.load(path)
    path.write_text(json.dumps({"categories": {"bed": {"long_median": 2.0}}}))
    with pytest.raises(ValueError, match="bad entry 'bed'"):
        FootprintPriors.load(path)
    path.write_text(json.dumps([1, 2]))
    with pytest.raises(ValueError, match="'categories'"):
        FootprintPriors.load(path)


@pytest.mark.skipif(not (SHARED / "procthor_tiny_train.jsonl.gz").exists(), reason="needs ../shared")
def test_build_script_summarises_the_houses_objects(tmp_path: Path) -> None:
    from r2f.perception.label import category_text
    from r2f.scene.procthor import load_scene

    main = _build_script_main()

    houses = SHARED / "procthor_tiny_train.jsonl.gz"
    out = tmp_path / "fp.json"
    assert main([str(houses), "--houses", "0:6", "--out", str(out), "--min-count", "1"]) == 0
    table = FootprintPriors.load(out)
    logging.disable(logging.WARNING)
    try:
        objects = [o for i in range(6) for o in load_scene(f"{houses}#{i}").objects]
    finally:
        logging.disable(logging.NOTSET)
    by_type: dict[str, list[tuple[float, float]]] = {}
    for o in objects:
        by_type.setdefault(o.category, []).append((float(o.size[0]), float(o.size[2])))
    assert by_type
    for category, sides in by_type.items():
        if category == "Chair":
            continue  # "chair" is the ObjectNav category: Chair and ArmChair pooled
        got = table.get(category_text(category))
        assert got is not None, category
        want = summarise_footprints(np.array(sides))
        assert got.count == want.count
        assert got.long_median == pytest.approx(want.long_median, abs=5e-4)
        assert got.short_median == pytest.approx(want.short_median, abs=5e-4)
        assert got.long_high == pytest.approx(want.long_high, abs=5e-4)


def test_policy_gives_the_estimate_the_query_categorys_prior() -> None:
    from r2f.language.query import TargetQuery
    from r2f.policy.config import PolicyConfig
    from r2f.policy.r2f_policy import r2f_policy
    from tests.policy.test_state_machine import StraightLinePlanner

    on = PolicyConfig(target=TargetConfig(category_footprint_prior=True))
    policy = r2f_policy(StraightLinePlanner(), on)
    policy.reset(TargetQuery("bed", ("bed",)))
    assert policy.approach.target.footprint_prior == default_footprint_priors().get("bed")
    policy.reset(TargetQuery("a zebra", ("zebra",)))
    assert policy.approach.target.footprint_prior is None
    off = r2f_policy(StraightLinePlanner(), PolicyConfig())
    off.reset(TargetQuery("bed", ("bed",)))
    assert off.approach.footprint_priors is None and off.approach.target.footprint_prior is None


def _build_script_main():  # type: ignore[no-untyped-def]
    import runpy

    script = Path(__file__).resolve().parents[2] / "scripts" / "build_footprint_priors.py"
    return runpy.run_path(str(script))["main"]


def test_build_script_refuses_bad_houses_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import gzip

    main = _build_script_main()
    out = tmp_path / "fp.json"
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "missing.jsonl.gz"), "--out", str(out)])
    assert e.value.code == 2 and "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.jsonl.gz"
    with gzip.open(bad, "wt") as f:
        f.write("not json\n")
    with pytest.raises(SystemExit) as e:
        main([str(bad), "--out", str(out)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "invalid JSON" in err and "Traceback" not in err
    assert not out.exists()
