import json

import pytest

from pourgen.errors import UserError
from pourgen.variants import (
    TRAJECTORIES,
    VARIANTS,
    VIEWPOINTS,
    get_variant,
    render_space_size,
    select_variants,
)


def test_81_distinct_variants():
    assert len(VARIANTS) == 81
    assert len({v.id for v in VARIANTS}) == 81
    assert {v.pourer for v in VARIANTS} == {"cup", "bottle", "mug"}
    assert {v.target for v in VARIANTS} == {"bowl", "dog-dish", "fruit-bowl"}
    assert {v.fill for v in VARIANTS} == {0.3, 0.6, 0.9}
    assert {v.trajectory for v in VARIANTS} == {"slow", "fast", "partial"}
    assert get_variant("cup-bowl-f60-slow").fill == 0.6


def test_trajectories_match_the_authors():
    slow, fast, partial = TRAJECTORIES["slow"], TRAJECTORIES["fast"], TRAJECTORIES["partial"]
    assert slow.tilt_deg(5.0) == pytest.approx(45.0)
    assert slow.tilt_deg(11.0) == pytest.approx(99.0) and slow.tilt_deg(15.0) == pytest.approx(99.0)
    assert fast.tilt_deg(5.0) == pytest.approx(90.0) and fast.tilt_deg(12.0) == pytest.approx(180.0)
    assert partial.tilt_deg(5.0) == pytest.approx(100.0) and partial.tilt_deg(7.0) == pytest.approx(100.0)
    assert partial.tilt_deg(9.0) == pytest.approx(60.0) and partial.tilt_deg(12.0) == 0.0


def test_render_space_is_the_papers():
    assert len(VIEWPOINTS) == 48
    assert render_space_size(with_negatives=False) == 82_944
    assert render_space_size() == 165_888


def test_selection_and_errors():
    assert len(select_variants(["all"])) == 81
    assert len(select_variants(["cup-*-f60-*"])) == 9
    with pytest.raises(UserError, match="matches none"):
        select_variants(["plate-*"])
    with pytest.raises(UserError, match="unknown variant"):
        get_variant("cup-bowl-f50-slow")


def test_cli_json_lists_the_81(run_cli):
    result = run_cli("variants", "--json")
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)
    assert len(rows) == 81
    assert {"id", "pourer", "target", "fill", "trajectory"} <= set(rows[0])
    assert rows[0]["id"] == "cup-bowl-f30-slow"
