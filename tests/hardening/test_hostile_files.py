"""Hostile robot, arena and trace files: alias bombs, deep nesting, tags, special files.

Each gets ``subsume check`` (or ``run``, ``explain``) exiting 2 with one located line, or
loading as YAML says it should, and none of them blocks or takes the machine's memory.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from subsume.cli import main
from subsume.core.files import load_robot
from subsume.schema.loader import MAX_DEPTH, MAX_EXPANDED_VALUES, MAX_FILE_BYTES

REPO = Path(__file__).resolve().parents[2]
ROBOT4 = REPO / "robots" / "robot4.yaml"
LOCATED = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): (?P<field>\S+): (?P<msg>.+)$")


def bomb(levels: int, fanout: int = 10) -> str:
    """``levels`` lists, each of ``fanout`` aliases to the one before: fanout**levels values."""
    lines = ["l0: &l0 [" + ", ".join(["x"] * fanout) + "]"]
    for n in range(1, levels):
        lines.append(f"l{n}: &l{n} [" + ", ".join([f"*l{n - 1}"] * fanout) + "]")
    return "\n".join([*lines, "robot: bomb", ""])


def check(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    capsys.readouterr()
    code = main(["check", str(path)])
    return code, capsys.readouterr().err.splitlines()


def one_located_line(err: list[str], path: Path) -> re.Match[str]:
    assert len(err) == 1, err
    m = LOCATED.match(err[0])
    assert m is not None, err[0]
    assert m["file"] == str(path)
    return m


@pytest.mark.timeout(60)
@pytest.mark.parametrize("levels", [7, 12])
def test_an_alias_bomb_is_refused_at_the_alias_that_expands_too_far(
    levels: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 12 levels would be 10**12 values: only a loader linear in the file's size gets here.
    path = tmp_path / "bomb.yaml"
    path.write_text(bomb(levels))
    assert len(path.read_bytes()) < 1000
    code, err = check(path, capsys)
    assert code == 2
    m = one_located_line(err, path)
    assert m["msg"] == (
        f"aliases expand this to more than {MAX_EXPANDED_VALUES:,} values; use fewer aliases"
    )
    # 10**6 > the cap: the sixth list (l5, line 6) is the first too big.
    assert (m["line"], m["field"]) == ("6", "l5")


def test_the_real_command_line_refuses_the_alias_bomb_quickly(tmp_path: Path) -> None:
    path = tmp_path / "bomb.yaml"
    path.write_text(bomb(7))
    done = subprocess.run(
        [sys.executable, "-m", "subsume.cli", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert done.returncode == 2
    assert "aliases expand this" in done.stderr
    assert "Traceback" not in done.stderr


def test_aliases_within_the_cap_load_as_shared_values(tmp_path: Path) -> None:
    text = ROBOT4.read_text()
    text = text.replace("rate_hz: 20}", "rate_hz: &rate 20}", 1)
    text = text.replace("rate_hz: 10}", "rate_hz: *rate }")
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    assert load_robot(path).sensors["encoder"].rate_hz == 20


@pytest.mark.parametrize("opening", ["[", "{a: ", "- "])
def test_nesting_deeper_than_the_limit_is_one_located_line(
    opening: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    depth = 1000
    if opening == "- ":
        text = "".join("  " * i + "-\n" for i in range(depth))
    else:
        closing = "]" if opening == "[" else "}"
        text = "robot: x\nz: " + opening * depth + "1" + closing * depth + "\n"
    path = tmp_path / "deep.yaml"
    path.write_text(text)
    code, err = check(path, capsys)
    assert code == 2
    m = one_located_line(err, path)
    assert m["msg"] == f"nested more than {MAX_DEPTH} levels deep; flatten the file"


def test_nesting_within_the_limit_is_judged_by_the_schema(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "deep.yaml"
    path.write_text("robot: x\nz: " + "[" * 40 + "1" + "]" * 40 + "\n")
    code, err = check(path, capsys)
    assert code == 2
    assert "nested" not in err[0]


def test_merge_keys_are_supported_and_the_nodes_own_keys_win(tmp_path: Path) -> None:
    text = ROBOT4.read_text().replace(
        "    params: {forward_s: [2.0, 6.0], spin_s: [0.3, 0.8]}",
        "    params:\n      <<: *walk\n      spin_s: [0.5, 1.0]",
    )
    anchor = "x_walk: &walk {forward_s: [1.0, 4.0], spin_s: [0.3, 1.5]}\n"
    text = text.replace("description:", anchor + "description:")
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    from subsume.schema.loader import read_document

    doc = read_document(path)
    walk = next(b for b in doc.data["behaviours"] if b["name"] == "random_walk")
    assert walk["params"] == {"forward_s": [1.0, 4.0], "spin_s": [0.5, 1.0]}


def test_a_key_repeated_in_one_mapping_is_still_a_duplicate_next_to_a_merge(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "dup.yaml"
    path.write_text("base: &b {x: 1}\nrobot: r\nthing:\n  <<: *b\n  y: 1\n  y: 2\n")
    code, err = check(path, capsys)
    assert code == 2
    m = one_located_line(err, path)
    assert (m["line"], m["field"], m["msg"]) == ("6", "thing.y", "duplicate key")


@pytest.mark.parametrize(
    ("value", "tag"),
    [
        ("!custom {a: 1}", "!custom"),
        ("!!set {a, b}", "tag:yaml.org,2002:set"),
        ("!!omap [{a: 1}]", "tag:yaml.org,2002:omap"),
        ("!list [1, 2]", "!list"),
    ],
)
def test_a_tag_on_a_mapping_or_a_list_is_refused_where_it_stands(
    value: str, tag: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "tagged.yaml"
    path.write_text(f"robot: r\nsensors: {value}\n")
    code, err = check(path, capsys)
    assert code == 2
    m = one_located_line(err, path)
    assert (m["line"], m["col"], m["field"]) == ("2", "10", "sensors")
    assert m["msg"] == f"the tag {tag} is not supported here; remove it"


# Special files --------------------------------------------------------------------------


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "pipe.yaml"
    os.mkfifo(path)
    return path


@pytest.mark.timeout(30)
@pytest.mark.parametrize("command", ["check", "explain"])
def test_dev_zero_is_refused(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, "/dev/zero"]) == 2
    err = capsys.readouterr().err
    assert "/dev/zero" in err and "not a regular file" in err


@pytest.mark.timeout(30)
def test_a_fifo_as_robot_file_is_refused_without_blocking(
    fifo: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", str(fifo)]) == 2
    assert capsys.readouterr().err == (
        f"{fifo}:1:1: <root>: not a regular file; give the path of a file\n"
    )
    assert main(["run", str(fifo)]) == 2


@pytest.mark.timeout(30)
def test_a_fifo_or_a_device_as_arena_is_refused_without_blocking(
    fifo: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for arena in (str(fifo), "/dev/zero"):
        assert main(["run", str(ROBOT4), "--duration", "0.1", "--arena", arena]) == 2
        assert "not a regular file" in capsys.readouterr().err


@pytest.mark.timeout(30)
@pytest.mark.parametrize("command", ["explain", "plot"])
def test_a_fifo_as_trace_is_refused_without_blocking(
    command: str, fifo: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([command, str(fifo)]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_a_config_file_larger_than_the_limit_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "huge.yaml"
    with path.open("wb") as f:
        f.write(b"robot: r\n")
        f.write(b"#" * MAX_FILE_BYTES)
    code, err = check(path, capsys)
    assert code == 2
    assert err == [f"{path}:1:1: <root>: file is larger than 8 MiB; not a config file"]


def test_windows_line_ends_still_load(tmp_path: Path) -> None:
    path = tmp_path / "crlf.yaml"
    path.write_bytes(ROBOT4.read_bytes().replace(b"\n", b"\r\n"))
    assert load_robot(path).robot == "robot4"


# Other ways out of the exit-2 contract ------------------------------------------------------


PLUGINS = {
    "raises": "raise RuntimeError('broken plug-in')\n",
    "syntax": "def (\n",
    "exits": "import sys\nsys.exit(0)\n",
}


@pytest.mark.parametrize(
    ("type_name", "message"),
    [
        (":", "':' is not an import path like pkg.module:Name"),
        (".x:Y", "'.x:Y' is not an import path like pkg.module:Name"),
        ("hostile_raises:X", "module 'hostile_raises' failed on import: RuntimeError: broken"),
        ("hostile_syntax:X", "module 'hostile_syntax' failed on import: SyntaxError: invalid"),
        ("hostile_exits:X", "module 'hostile_exits' called sys.exit(0) on import"),
    ],
)
def test_a_bad_behaviour_type_or_plug_in_is_a_located_error(
    type_name: str,
    message: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    for name, source in PLUGINS.items():
        (tmp_path / f"hostile_{name}.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "robot.yaml"
    path.write_text(ROBOT4.read_text().replace("type: random_walk", f"type: '{type_name}'"))
    code, err = check(path, capsys)
    assert code == 2
    m = one_located_line(err, path)
    assert m["field"] == "behaviours.3.type"
    assert m["msg"].startswith(message)


# "inf" is a duration now: until stopped, for paced runs (tests/core/test_run_command.py).
@pytest.mark.parametrize("duration", ["1e308", "1e10", "-inf", "nan"])
def test_an_absurd_duration_is_a_usage_error(
    duration: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # Refused by the option's parser (SystemExit) or by the run command: exit 2 either way.
    try:
        code = main(["run", str(ROBOT4), "--duration", duration])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    assert "--duration" in capsys.readouterr().err


def test_duration_inf_of_a_simulation_not_paced_to_the_clock_is_a_usage_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # inf is "until stopped" (hardware, --realtime); a free-running simulation would never end.
    assert main(["run", str(ROBOT4), "--duration", "inf"]) == 2
    assert "--duration inf" in capsys.readouterr().err


def test_the_runtime_refuses_an_absurd_duration_from_python_too() -> None:
    from subsume.core.result import MAX_DURATION_S
    from subsume.errors import UsageError

    with pytest.raises(UsageError, match="duration must be between"):
        import subsume

        subsume.run(ROBOT4, duration_s=MAX_DURATION_S * 10)


@pytest.fixture(scope="module")
def good_trace(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    path = tmp_path_factory.mktemp("trace") / "good.jsonl"
    assert main(["run", str(ROBOT4), "--duration", "1", "--trace", str(path)]) == 0
    return path.read_text().splitlines()


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("t_nan", "a number that is not finite"),
        ("t_infinity", "a number that is not finite"),
        ("t_1e400", "its time 't' is not a finite number (inf)"),
        ("t_string", "its time 't' is not a finite number ('0.1')"),
        ("nested_100k", "nested too deep"),
    ],
)
@pytest.mark.parametrize("command", ["explain", "plot", "view"])
def test_a_hostile_trace_is_a_one_line_error_in_every_view(
    case: str,
    message: str,
    command: str,
    good_trace: list[str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    lines = list(good_trace)
    bad = {
        "t_nan": '{"type":"event","t":NaN,"kind":"x"}',
        "t_infinity": '{"type":"event","t":-Infinity,"kind":"x"}',
        "t_1e400": '{"type":"event","t":1e400,"kind":"x"}',
        "t_string": '{"type":"event","t":"0.1","kind":"x"}',
        "nested_100k": '{"type":"event","t":0.1,"kind":"x","v":'
        + "[" * 100_000
        + "]" * 100_000
        + "}",
    }[case]
    lines.insert(3, bad)
    path = tmp_path / "bad.jsonl"
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / ("out.html" if command == "view" else "out.png")
    assert (
        main([command, str(path), "-o", str(out)] if command != "explain" else [command, str(path)])
        == 2
    )
    assert (
        capsys.readouterr().err
        == f"subsume: {path}:4: {message}"
        + ("" if "its time" in message else ", not a subsume trace")
        + "\n"
    )


ESC = "\x1b]2;pwned\x07\x1b[2J"


def test_terminal_escapes_in_names_are_printed_escaped_by_check_and_explain(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shown = "\\x1b]2;pwned\\x07\\x1b[2J"
    arena = tmp_path / "arena.yaml"
    arena_text = (REPO / "sims" / "arena.yaml").read_text()
    arena.write_text(arena_text.replace("name: seed", 'name: "a\\e]2;pwned\\a\\e[2J"', 1))
    robot = tmp_path / "robot.yaml"
    key = '"x\\e]2;pwned\\a\\e[2J": 1'
    robot.write_text(ROBOT4.read_text().replace("robot: robot4", f"robot: robot4\n{key}"))
    trace = tmp_path / "t.jsonl"
    assert main(["run", str(ROBOT4), "--duration", "0.5", "--trace", str(trace)]) == 0
    lines = trace.read_text().splitlines()
    lines[0] = lines[0].replace(
        '"robot":"robot4"',
        '"robot":"r4' + ESC.replace("\x1b", "\\u001b").replace("\x07", "\\u0007") + '"',
    )
    trace.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["check", str(arena)]) == 0
    assert main(["check", str(robot)]) == 2
    assert main(["explain", str(trace)]) == 0
    out, err = capsys.readouterr()
    assert "\x1b" not in out + err and "\x07" not in out + err
    assert f"arena 'a{shown}'" in out
    assert f"x{shown}: unknown key" in err
    assert f"r4{shown}" in out


@pytest.mark.timeout(60)
@pytest.mark.parametrize("option", [["--fps", "1e9"], ["--speed", "1e-9"]])
def test_an_animation_of_absurdly_many_frames_is_refused_before_any_is_drawn(
    option: list[str], good_trace: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from subsume.observe.animate import MAX_FRAMES

    trace = tmp_path / "t.jsonl"
    trace.write_text("\n".join(good_trace) + "\n")
    out = tmp_path / "a.gif"
    assert main(["animate", str(trace), "-o", str(out), *option]) == 2
    err = capsys.readouterr().err
    assert f"frames, more than {MAX_FRAMES:,}" in err
    assert not out.exists()


def _widened(good_trace: list[str], path: Path, layers: int) -> Path:
    """The trace with ``layers`` more behaviours in its header (none of them in a record)."""
    header = json.loads(good_trace[0])
    header["behaviours"] += [
        {"name": f"extra{j}", "priority": -1 - j, "type": "RandomWalk"} for j in range(layers)
    ]
    path.write_text("\n".join([json.dumps(header), *good_trace[1:]]) + "\n")
    return path


@pytest.mark.parametrize("command", ["explain", "plot", "view", "animate"])
def test_a_header_listing_too_many_behaviours_is_refused_by_every_view(
    command: str, good_trace: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from subsume.observe.trace_data import MAX_TRACE_BEHAVIOURS

    # 100,000 layers in the header made explain, plot and view run for minutes.
    path = _widened(good_trace, tmp_path / "wide.jsonl", 100_000)
    out = tmp_path / {"view": "o.html", "animate": "o.gif"}.get(command, "o.png")
    args = [command, str(path)] + ([] if command == "explain" else ["-o", str(out)])
    assert main(args) == 2
    assert capsys.readouterr().err == (
        f"subsume: {path}:1: the header lists 100,004 behaviours, more than the"
        f" {MAX_TRACE_BEHAVIOURS:,} a view can show\n"
    )
    assert not out.exists()


@pytest.mark.timeout(60)
def test_a_stack_as_large_as_a_view_shows_is_explained_layer_by_layer(
    good_trace: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from subsume.observe.trace_data import MAX_TRACE_BEHAVIOURS

    path = _widened(good_trace, tmp_path / "wide.jsonl", MAX_TRACE_BEHAVIOURS - 4)
    assert main(["explain", str(path), "--at", "0.5"]) == 0
    out = capsys.readouterr().out
    assert len(re.findall(r"^ [ >]\s*-?\d+  extra\d+\s+silent$", out, re.M)) == 996
    assert main(["explain", str(path)]) == 0
    assert "extra995" in capsys.readouterr().out
