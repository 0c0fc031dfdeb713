"""The diagnostic oracle frontier policy (benchmarks/oracle_frontier.py): ground-truth goal choice."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.oracle_frontier import POLICY_NAME, OracleGoal
from r2f.eval.metrics import success_points
from r2f.policy.registry import policy_spec
from r2f.policy.types import Candidate
from r2f.scene.procthor import load_scene
from r2f.sim.navigation import NavGrid
from tests.sim.houses import two_rooms


def _candidate(rid: int, x: float, z: float, agent: np.ndarray) -> Candidate:
    p = np.array([x, 0.0, z])
    return Candidate(rid, p, p, path_length=math.dist(p[[0, 2]], agent[[0, 2]]))


def test_oracle_takes_the_frontier_nearest_the_goal_not_the_agent() -> None:
    nav = NavGrid(load_scene(two_rooms(door_u=(1.0, 2.0))))
    agent = np.array([2.0, 0.0, 3.5])
    goal = success_points(nav, np.array([[6.0, 0.0, 3.5]]), radius=0.3, spacing=0.1)
    oracle = OracleGoal()
    oracle.reset(None)
    oracle.ground_truth = lambda: (nav, goal)
    # Nearest first, as FrontierCandidates.collect sorts them: a corner of room A, then the door.
    cands = [_candidate(1, 1.0, 3.5, agent), _candidate(2, 3.6, 1.5, agent)]
    chosen = oracle.choose(None, None, cands)  # type: ignore[arg-type]
    assert chosen is not None and chosen.region_id == 2 and chosen.reason == "oracle"
    onward = nav.grid_distances_to(goal, np.stack([c.target for c in cands]))
    assert chosen.score == pytest.approx(-(cands[1].path_length + onward[1]))
    assert cands[0].path_length + onward[0] > cands[1].path_length + onward[1]
    assert oracle.choose(None, None, []) is None  # type: ignore[arg-type]


def test_oracle_without_ground_truth_fails_clearly_and_is_registered() -> None:
    assert policy_spec(POLICY_NAME).summary.startswith("diagnostic")
    oracle = OracleGoal()
    oracle.reset(None)
    with pytest.raises(RuntimeError, match="ground truth"):
        oracle.choose(None, None, [_candidate(1, 1.0, 1.0, np.zeros(3))])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--episodes", "/no/such/episodes.json.gz"], "cannot read file"),
        (["--episodes", "x.json.gz", "--workers", "0"], "must be >= 1"),
    ],
)
def test_bad_input_is_one_error_line_and_exit_2(
    argv: list[str],
    message: str,
    tmp_path: object,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from benchmarks import oracle_frontier

    monkeypatch.setattr("sys.argv", ["oracle_frontier", *argv, "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as exit_info:
        oracle_frontier.main()
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1] and "Traceback" not in "\n".join(err)
