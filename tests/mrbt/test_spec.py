"""Spec files: round trip, and malformed files give errors that name the field."""

import json

import pytest
import yaml

import envs  # noqa: F401  (registers the task spaces the specs name)
from mrbt_jax.spec import Provenance, SpecError, load_spec, save_spec
from mrbt_jax.spec_files import shipped_spec_path

GOOD = {
    "format": "mrbt-spec/1",
    "task_space": "lockedroom",
    "provenance": {"source": "hand-written", "date": "2026-12-13"},
    "subtasks": [
        {"name": "open key-room door",
         "completion": "door_state[task.room_color] == OPEN or missing(door_state[task.room_color])",
         "proximity": "manhattan(agent_pos, door_pos[task.room_color]) <= 1 or missing(door_pos[task.room_color])",
         "navigate_mask": ["left", "right", "forward"], "interact_mask": ["left", "right", "toggle"]},
        {"name": "pick up key", "completion": "carrying_type == KEY and carrying_color == task.key_color",
         "proximity": "adjacent(agent_pos, key_pos[task.key_color])",
         "navigate_mask": ["left", "right", "forward"], "interact_mask": ["left", "right", "pickup"]},
    ],
}


def variant(path, value):
    d = json.loads(json.dumps(GOOD))
    *head, last = path
    cur = d
    for p in head:
        cur = cur[p]
    if value is KeyError:
        del cur[last]
    else:
        cur[last] = value
    return d


def test_round_trip_yaml_and_json(tmp_path):
    spec = load_spec(GOOD)
    assert spec.k == 2 and spec.provenance == Provenance(source="hand-written", date="2026-12-13")
    for suffix in (".yaml", ".json"):
        p = save_spec(spec, tmp_path / f"s{suffix}")
        assert load_spec(p) == spec
    assert [f.source for f in spec.formulas()[1]] == [GOOD["subtasks"][1]["completion"],
                                                      GOOD["subtasks"][1]["proximity"]]


BAD = [
    (("subtasks", 1, "navigate_mask", 2), "jump", "subtasks[1].navigate_mask[2]", "unknown action 'jump'"),
    (("subtasks", 0, "completion"), "door_state[task.room_color] == OPN", "subtasks[0].completion", "OPN"),
    (("subtasks", 0, "proximity"), "__import__('os')", "subtasks[0].proximity", "__import__"),
    (("subtasks", 1, "interact_mask"), [], "subtasks[1].interact_mask", "at least one action"),
    (("subtasks", 1, "interact_mask"), ["left", "left"], "subtasks[1].interact_mask[1]", "twice"),
    (("subtasks", 1, "proximity"), KeyError, "subtasks[1].proximity", "missing"),
    (("subtasks", 0, "extra"), 1, "subtasks[0]", "unknown key"),
    (("subtasks",), [], "subtasks", "non-empty"),
    (("subtasks",), [GOOD["subtasks"][0]] * 17, "subtasks", "at most 16"),
    (("task_space",), "lockroom", "task_space", "unknown task space"),
    (("format",), "mrbt-spec/9", "format", "unsupported format"),
    (("provenance", "source"), "llm", "provenance.source", "must be one of"),
    (("provenance", "source"), "generated", "provenance.model", "must name the model"),
    (("colour",), "red", "spec", "unknown key"),
]


@pytest.mark.parametrize("path,value,field,words", BAD)
def test_malformed_spec_names_the_field(path, value, field, words):
    with pytest.raises(SpecError) as e:
        load_spec(variant(path, value))
    assert e.value.field == field
    assert words in str(e.value)


def test_unparseable_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("task_space: [lockedroom\n")
    with pytest.raises(SpecError, match="invalid YAML at line 2"):
        load_spec(p)
    p2 = tmp_path / "list.yaml"
    p2.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(SpecError, match="mapping at the top level"):
        load_spec(p2)
    with pytest.raises(SpecError, match="file not found"):
        load_spec(tmp_path / "nope.yaml")


@pytest.mark.parametrize("name", ["doorkey", "lockedroom", "dronesupplier", "pickandplace", "pickandplace2"])
def test_shipped_specs_load(name):
    path = shipped_spec_path(name)
    if not path.exists():
        pytest.skip(f"{path.name} not shipped yet")
    spec = load_spec(path)
    assert spec.task_space == name and spec.k >= 2
    assert spec.provenance.source in ("hand-written", "generated")
