"""batch --out keeps to the output policy (docs/outputs.md): an earlier batch's results may be
replaced, any other file only with --force, and earlier results stay whole until the new
ones are."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import REPO

from subsume.batch.commands import is_results_file
from subsume.batch.episodes import EpisodeResult
from subsume.batch.summary import ResultWriter, read_results
from subsume.cli import main

ROBOT4 = str(REPO / "robots" / "robot4.yaml")


def batch(out: Path, *extra: str) -> list[str]:
    return [
        "batch",
        ROBOT4,
        "--episodes",
        "2",
        "--duration",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
        *extra,
    ]


def test_a_file_that_is_not_results_is_refused_and_left_as_it_was(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "notes.csv"
    out.write_text("my,own,numbers\n1,2,3\n")
    assert main(batch(out)) == 2
    assert capsys.readouterr().err.strip() == (
        f"subsume: {out}: exists and is not a subsume batch results file; refusing to"
        " overwrite it (choose another path, or add --force)"
    )
    assert out.read_text() == "my,own,numbers\n1,2,3\n"
    assert main(batch(out, "--force")) == 0
    assert [r.seed for r in read_results(out)] == [0, 1]


def test_an_earlier_batchs_results_are_replaced_without_force(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    assert main(batch(out)) == 0
    assert is_results_file(out)
    assert main([*batch(out), "--seed", "5"]) == 0
    assert [r.seed for r in read_results(out)] == [5, 6]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv"]  # nothing left beside it


def test_earlier_results_stay_whole_while_new_ones_are_written(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    assert main(batch(out)) == 0
    before = out.read_text()
    earlier = read_results(out)
    cols = before.splitlines()[0].split(",")
    result = EpisodeResult(**{**earlier[0].__dict__, "seed": 42})
    with ResultWriter(out, cols) as writer:
        writer.write(result)
        # A batch killed here leaves the earlier results whole, the new rows beside them.
        assert out.read_text() == before
        partial = tmp_path / ".r.partial.csv"
        assert read_results(partial)[0].seed == 42
        writer.finish([result])
    assert [r.seed for r in read_results(out)] == [42]
    assert not partial.exists()


def test_is_results_file_knows_results_from_other_files(tmp_path: Path) -> None:
    text = tmp_path / "a.csv"
    text.write_text("combination,overrides,seed,arena,bulbs_reached\n")
    other = tmp_path / "b.csv"
    other.write_text("x,y\n")
    binary = tmp_path / "c.csv"
    binary.write_bytes(b"\xff\xfe\x00")
    parquet = tmp_path / "d.parquet"
    parquet.write_text("not parquet")
    assert [is_results_file(p) for p in (text, other, binary, parquet)] == [
        True,
        False,
        False,
        False,
    ]
