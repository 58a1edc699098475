import pytest

from mrbt_jax.schema import Predicate, TaskSpace, make_schema

ACTIONS = ("a0", "a1", "a2", "a3", "a4")


def bool_space(names, actions=ACTIONS, name="test-bools") -> TaskSpace:
    """A task space whose predicates are plain bools, so a formula `p3` is exactly label p3."""
    return TaskSpace(name=name, template="", task_vars={},
                     schema=make_schema([Predicate(n, "bool") for n in names], []),
                     actions=tuple(actions), goal=names[0])


@pytest.fixture
def bools():
    return bool_space
