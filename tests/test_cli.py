"""mrbt_jax.cli, the key=value parsing of every command: what is accepted, and how each bad
command line is reported (the bad argument, key or value, and what is valid; exit status 2)."""

import pytest

from mrbt_jax import cli


def test_key_values_in_order():
    assert cli.key_value_pairs(["a=1", "b= x=y ", "c="]) == [("a", "1"), ("b", "x=y"), ("c", "")]
    assert cli.key_values(["b=2", "a=1"], ("a", "b")) == {"a": "1", "b": "2"}


@pytest.mark.parametrize("argv, message", [
    (["lockedroom"], "argument 'lockedroom' is not key=value; valid keys: a, b"),
    (["=3"], "argument '=3' is not key=value; valid keys: a, b"),
    (["c=1"], "unknown key 'c'; valid keys: a, b"),
    (["a=1", "b=0", "a=2"], "a= given twice ('1' and '2'); give it once"),
    (["a=1", " a =1"], "a= given twice ('1' and '1'); give it once"),
    ([], "missing a=; valid keys: a, b"),
])
def test_bad_command_lines_name_the_argument_and_the_valid_keys(argv, message):
    with pytest.raises(cli.UsageError) as e:
        cli.key_values(argv, ("a", "b"), required=("a",))
    assert e.value.code == 2 and str(e.value) == f"error: {message}"


@pytest.mark.parametrize("parse, args, value", [
    (cli.parse_bool, ("g", "Yes"), True),
    (cli.parse_bool, ("g", "0"), False),
    (cli.parse_int, ("n", " 7 "), 7),
    (cli.parse_int, ("n", "0", 0), 0),
    (cli.parse_float, ("t", "1e-3"), 1e-3),
    (cli.parse_choice, ("m", "run", ("run", "none")), "run"),
    (cli.parse_int_list, ("s", "0, 2,,5"), [0, 2, 5]),
])
def test_values_parse(parse, args, value):
    assert parse(*args) == value


@pytest.mark.parametrize("parse, args, message", [
    (cli.parse_bool, ("greedy", "maybe"), "greedy must be true or false, got 'maybe'"),
    (cli.parse_int, ("horizon", "abc"), "horizon must be an int, got 'abc'"),
    (cli.parse_int, ("episodes", "0", 1), "episodes must be a positive int, got '0'"),
    (cli.parse_int, ("gif_run", "-1", 0), "gif_run must be an int >= 0, got '-1'"),
    (cli.parse_float, ("timeout_s", "soon"), "timeout_s must be a number, got 'soon'"),
    (cli.parse_choice, ("masks", "some", ("run", "none")), "masks='some'; valid: run, none"),
    (cli.parse_int_list, ("seeds", "1,x"), "seeds must be a comma list of ints, got '1,x'"),
])
def test_bad_values_name_the_key_and_what_it_must_be(parse, args, message):
    with pytest.raises(cli.UsageError, match="^error: " + message.replace("(", r"\(").replace(")", r"\)") + "$"):
        parse(*args)


def test_run_prints_usage_errors_and_help_and_passes_statuses(capsys):
    def main(argv):
        args = cli.key_values(argv, ("x",))
        return int(args.get("x", "0"))

    assert cli.run(main, ["x=3"], doc="usage: python -m tool") == 3
    assert cli.run(main, ["y=1"], doc="usage: python -m tool") == 2
    assert capsys.readouterr().err == "error: unknown key 'y'; valid keys: x\n"
    assert cli.run(main, ["--help"], doc="  usage: python -m tool\n") == 0
    assert capsys.readouterr().out == "usage: python -m tool\n"
    assert cli.run(lambda argv: {"a": 1}, []) == 0  # a main that returns a result, not a status
