"""mrbt_jax.spec_files: which spec file a task space, a config or a CLI's `spec=` name uses."""

import pytest

import envs  # noqa: F401  (registers the task spaces the specs name)
from mrbt_jax.spec import load_spec
from mrbt_jax.spec_files import (
    CONFIG_DIR,
    SPEC_DIR,
    config_spec,
    known_names,
    resolve_spec_file,
    spec_for_config,
    spec_for_name,
    spec_for_task_space,
)


def test_a_task_space_uses_its_shipped_spec_else_its_familys():
    assert spec_for_task_space("lockedroom") == SPEC_DIR / "lockedroom.yaml"
    assert spec_for_task_space("doorkey-6x6") == SPEC_DIR / "doorkey.yaml"
    with pytest.raises(FileNotFoundError, match=r"no MRBT spec for task space 'nosuch'.*nosuch\.yaml.*pass spec="):
        spec_for_task_space("nosuch")


def test_an_explicit_spec_resolves_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert spec_for_config("experiments/specs/doorkey_drop_safe.yaml", "doorkey") == SPEC_DIR / "doorkey_drop_safe.yaml"
    assert spec_for_config("experiments/specs/doorkey_drop_safe.yaml", "doorkey").is_absolute()
    assert spec_for_config(None, "doorkey") == SPEC_DIR / "doorkey.yaml"
    mine = tmp_path / "experiments" / "specs" / "doorkey.yaml"  # a file of that name here wins
    mine.parent.mkdir(parents=True)
    mine.write_text("x")
    assert resolve_spec_file("experiments/specs/doorkey.yaml").resolve() == mine
    # a path that exists nowhere stays as written, so the loader's error shows what the user typed
    assert resolve_spec_file("no/such.yaml") == __import__("pathlib").Path("no/such.yaml")


def test_a_name_is_a_file_a_shipped_spec_or_an_experiment_config(tmp_path):
    own = tmp_path / "mine.yaml"
    own.write_text("x")
    assert spec_for_name(str(own)) == (own, None)
    assert spec_for_name("doorkey_drop_safe") == (SPEC_DIR / "doorkey_drop_safe.yaml", None)
    path, cfg = spec_for_name("doorkey_stochastic")  # its spec: key, a repo-relative path
    assert path.resolve() == SPEC_DIR / "doorkey_drop_safe.yaml"
    assert (cfg.config, cfg.env, cfg.stochastic) == ("doorkey_stochastic", "doorkey", True)
    with pytest.raises(FileNotFoundError, match="known: .*doorkey_drop_safe.*lockedroom_stochastic"):
        spec_for_name("nosuch")


@pytest.mark.parametrize("config", sorted(p.stem for p in CONFIG_DIR.glob("*.yaml")))
def test_every_experiment_config_names_a_spec_that_loads_for_its_task_space(config):
    cfg = config_spec(config)
    spec = load_spec(cfg.spec)
    assert spec.task_space == cfg.env
    assert config in known_names()
