"""``type: keep_clear``: the shield's memory of what the rangefinders saw.

That it keeps agents off buckets is tests/gym/test_shield.py; here, its configuration.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from subsume.cli import main

SHIELD = Path(__file__).resolve().parents[2] / "examples" / "06_learned_layer" / "shield.yaml"


def shield_with(tmp_path: Path, old: str, new: str) -> Path:
    text = SHIELD.read_text()
    assert old in text
    path = tmp_path / "shield.yaml"
    path.write_text(text.replace(old, new).replace("../../sims/", f"{SHIELD.parents[2]}/sims/"))
    return path


def test_the_example_shield_checks() -> None:
    assert main(["check", str(SHIELD)]) == 0


def test_one_angle_is_needed_for_each_rangefinder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = shield_with(
        tmp_path, "angles_deg: [30, 0, -30], ticks_per_m", "angles_deg: [30], ticks_per_m"
    )
    assert main(["check", str(robot)]) == 2
    err = capsys.readouterr().err
    assert "params.angles_deg: 1 angle for 3 rangefinders; give one for each" in err
    assert "Traceback" not in err


def test_an_encoder_input_needs_its_ticks_per_metre(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = shield_with(tmp_path, ", ticks_per_m: 400,", ",")
    assert main(["check", str(robot)]) == 2
    assert "params.ticks_per_m: an encoder input needs ticks_per_m" in capsys.readouterr().err
