"""pymunk's private parts are used in one module, and its fast paths work on this pymunk."""

from __future__ import annotations

import re

import pymunk
import pytest
from conftest import REPO

from subsume.backends.sim import _chipmunk

#: pymunk's cffi module, or a pymunk object's handle to its chipmunk struct.
PRIVATE = re.compile(r"_chipmunk_cffi|getattr\([^)]*\"_(space|body|shape)\"|\._space\._space")


def test_the_fast_paths_are_there_on_the_pinned_pymunk() -> None:
    # Without them every run is about a third slower; a pymunk release that moved its cffi
    # module must be noticed here, not in a benchmark.
    assert _chipmunk.FAST, f"pymunk {pymunk.version} has no _chipmunk_cffi module"
    space = pymunk.Space()
    body = pymunk.Body(1.0, 1.0)
    body.position = (1.0, 2.0)
    space.add(body, pymunk.Circle(body, 0.1))
    space.step(0.01)
    step = _chipmunk.fast_space_step(space)
    assert step is not space.step
    step(0.01)
    access = _chipmunk.BodyAccess(body)
    position = access.get_position(access.handle)
    assert (position.x, position.y) == (1.0, 2.0)
    # The drive's calls: a force and a torque for one step, then read back the velocities.
    access.set_force(access.handle, (1.0, 0.0))
    access.set_torque(access.handle, 1.0)
    step(0.01)
    velocity = access.get_velocity(access.handle)
    assert velocity.x == pytest.approx(0.01) and velocity.y == 0.0
    assert access.get_angular_velocity(access.handle) == pytest.approx(0.01)


def test_no_other_module_touches_pymunk_s_private_parts() -> None:
    offenders = []
    for path in sorted((REPO / "subsume").rglob("*.py")):
        if path.name == "_chipmunk.py":
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            code = line.split("#", 1)[0]
            if "_chipmunk_cffi" in code or re.search(
                r"getattr\([^)]*\"_(space|body|shape)\"", code
            ):
                offenders.append(f"{path.relative_to(REPO)}:{n}: {line.strip()}")
    assert offenders == []
