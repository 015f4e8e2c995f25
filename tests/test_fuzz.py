"""Fuzzing every entry point (a fast subset; ``benchmarks/bench_fuzz.py`` runs thousands): only
contactlearn's own errors, never another exception, and what is accepted is usable."""

from __future__ import annotations

import os

import pytest
from fuzz_inputs import (
    _json_text,
    bag_damage,
    check_bag,
    check_camera,
    check_command_line,
    check_csv,
    check_demo_npz,
    check_image_npz,
    check_model,
    check_transforms,
    cli_files,
    command_lines,
    csv_texts,
    demo_npz,
    image_npz,
    model_texts,
    mutated,
    valid_camera,
    valid_model,
    valid_transforms,
    write_base_bags,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

#: Cases per entry point here (the benchmark sets thousands through this variable).
EXAMPLES = int(os.environ.get("CONTACTLEARN_FUZZ_EXAMPLES", "40"))
fuzz = settings(max_examples=EXAMPLES, derandomize=True, database=None, deadline=None,
                suppress_health_check=list(HealthCheck))  # fmt: skip


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def bases(tmp_path_factory):
    return write_base_bags(tmp_path_factory.mktemp("bags"))


@fuzz
@given(text=csv_texts())
def test_csv(folder, text):
    check_csv(text, folder)


@fuzz
@given(arrays=demo_npz())
def test_demo_npz(folder, arrays):
    check_demo_npz(arrays, folder)


@fuzz
@given(arrays=image_npz())
def test_image_npz(folder, arrays):
    check_image_npz(arrays, folder)


@fuzz
@given(text=model_texts(valid_model()))
def test_model_json(folder, text):
    check_model(text, folder)


@fuzz
@given(text=model_texts(valid_camera()))
def test_camera_json(folder, text):
    check_camera(text, folder)


@fuzz
@given(
    text=mutated(valid_transforms()).map(_json_text), key=st.sampled_from([None, "cable", "rake", "", "x:y"])
)
def test_object_to_tcp_json(folder, text, key):
    check_transforms(text, key, folder)


@fuzz
@given(damage=bag_damage())
def test_bag(folder, bases, damage):
    check_bag(damage, bases, folder)


@pytest.fixture(scope="module")
def files(folder):
    return cli_files(folder)


@fuzz
@given(data=st.data())
def test_command_line(files, data):
    check_command_line(data.draw(command_lines(files)))


def test_the_valid_documents_are_accepted(folder, bases):
    import json

    assert check_model(json.dumps(valid_model()), folder) == "accepted"
    assert check_camera(json.dumps(valid_camera()), folder) == "accepted"
    assert check_transforms(json.dumps(valid_transforms()), "cable", folder) == "accepted"
    assert check_bag(("ros1", [(0.0, ord("#"))], None), bases, folder) == "accepted"  # byte 0 is '#' already
