"""Mapping configuration: paper defaults, the authors' preset, validation."""

from __future__ import annotations

import math

import pytest

from r2f.mapping.config import FrontierConfig, MappingConfig, OccupancyConfig, RegionConfig


def test_paper_defaults():
    c = MappingConfig.preset("paper")
    assert c.occupancy.voxel_size == 0.1 and c.occupancy.r_max == 3.5
    assert (c.frontier.k_unknown, c.frontier.k_free) == (3, 1)
    assert c.frontier.downsample_cell is None
    assert c.region.merge_radius == 0.8
    assert (c.region.invalidation_radius, c.region.visited_filter) == (1.0, 2.0)
    assert c.occupancy.log_odds_hit == pytest.approx(math.log(0.7 / 0.3))


def test_authors_code_preset():
    c = MappingConfig.authors_code()
    assert c.frontier.k_free == 2 and c.frontier.k_unknown == 3
    assert (c.frontier.band_min, c.frontier.band_max) == (0.3, 1.5)
    assert c.frontier.downsample_cell == 0.5
    with pytest.raises(ValueError, match="unknown mapping preset"):
        MappingConfig.preset("nope")


@pytest.mark.parametrize(
    "make",
    [
        lambda: OccupancyConfig(voxel_size=0.0),
        lambda: OccupancyConfig(block_size=6),
        lambda: OccupancyConfig(tau_free=1.0, tau_occ=0.0),
        lambda: OccupancyConfig(method="splat"),  # type: ignore[arg-type]
        lambda: OccupancyConfig(log_odds_miss=0.2),
        lambda: FrontierConfig(k_unknown=7),
        lambda: FrontierConfig(band_min=2.0, band_max=1.0),
        lambda: RegionConfig(merge_radius=0.0),
    ],
)
def test_invalid_values_raise(make):
    with pytest.raises(ValueError):
        make()
