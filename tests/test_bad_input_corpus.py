"""A corpus of bad inputs (issue 29): spec files, formulas, configs, command lines, LLM replies and
HTTP responses. Every entry must end in the project's own error (a SpecError, FormulaError,
ConfigError, ReplyError, LLM error, or a tool's exit status with one `error:` line), never a
traceback; the message must match the entry's pattern, be one line and short, and come within a
time bound. Add an entry for every bad input found in the wild.

Entries are (id, input, expected status or error type, pattern). The command-line tools run
in-process through their main functions; nothing here trains or runs Z3 beyond loading a spec.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import time
from pathlib import Path

import pytest

import envs  # noqa: F401  (registers the task spaces)
from experiments import evaluate as evaluate_cli
from experiments import plots as plots_cli
from experiments import render as render_cli
from experiments import report as report_cli
from experiments import run as run_cli
from experiments import transfer as transfer_cli
from experiments.config import ConfigError, resolve_config
from llm import generate as generate_cli
from llm.client import ChatRequest, LLMRequestError, LLMUnavailableError, OpenAIChatClient, ServerSettings
from llm.config import ConfigError as LLMConfigError
from llm.config import load_config as load_llm_config
from llm.replies import ReplyError, parse_formula_reply, parse_masks, parse_subtasks
from mrbt_jax import cli
from mrbt_jax.logic import FormulaError, parse_formula
from mrbt_jax.schema import get_task_space
from mrbt_jax.spec import SpecError, load_spec
from mrbt_jax.spec_files import REPO_ROOT
from tests.llm.chat_server import ScriptedChatServer
from verify import run as verify_cli
from verify import stochastic_search as search_cli

#: a message longer than this is not one readable line
MAX_MESSAGE = 500
#: seconds an entry may take (the slowest load a spec and build the study's env)
TIME_BOUND = 5.0

DOORKEY_SPEC = (REPO_ROOT / "experiments" / "specs" / "doorkey.yaml").read_text()
DOORKEY = str(REPO_ROOT / "experiments" / "specs" / "doorkey.yaml")


# -- inputs that are hard to write inline ----------------------------------------------------------

def billion_laughs(levels: int = 9, width: int = 10) -> str:
    """The classic alias bomb as one flow list: `width ** levels` strings from about 1.5 KB."""
    parts = ['&l0 ["lol"' + ', "lol"' * (width - 1) + "]"]
    for i in range(1, levels):
        parts.append(f"&l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]")
    return "[" + ", ".join(parts) + "]"


def binary_bomb(levels: int = 40) -> str:
    """Two aliases per level: 2**40 values from under 1 KB (an alias count limit alone misses it)."""
    parts = ['&b0 ["x", "x"]'] + [f"&b{i} [*b{i - 1}, *b{i - 1}]" for i in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


def spec_with(old: str, new: str) -> str:
    assert old in DOORKEY_SPEC, old
    return DOORKEY_SPEC.replace(old, new, 1)


BLOCK_DEEP = "".join("  " * i + "k:\n" for i in range(400)) + "  " * 400 + "v\n"

# -- spec files: (id, file content (str or bytes), suffix, pattern) ---------------------------------
SPEC_FILES = [
    ("flow nested 5000 deep", "task_space: " + "[" * 5000 + "]" * 5000 + "\n", ".yaml", r"nested deeper than 64 levels"),
    ("block nested 400 deep", BLOCK_DEEP, ".yaml", r"nested deeper than 64 levels at line 6\d"),
    ("billion laughs in notes", spec_with("  notes: >-", f"  notes: {billion_laughs()}\n  x: >-"), ".yaml",
     r"aliases expand to more than 100000 values .*alias bomb"),
    ("billion laughs in a subtask name", spec_with("- name: acquire key", f"- name: {billion_laughs()}"), ".yaml",
     r"alias bomb"),
    ("binary alias bomb", "task_space: doorkey\nprovenance: {notes: " + binary_bomb() + "}\n", ".yaml", r"alias bomb"),
    ("recursive alias", "task_space: &a [*a]\n", ".yaml", r"refers to the value that contains it"),
    ("recursive mapping alias", "provenance: &p {notes: *p}\n", ".yaml", r"refers to the value that contains it"),
    ("duplicate top-level key", spec_with("task_space: doorkey", "task_space: doorkey\ntask_space: lockedroom"),
     ".yaml", r"duplicate key 'task_space' at line 3, column 1 \(first at line 2\)"),
    ("duplicate provenance key", spec_with("  source: hand-written", "  source: hand-written\n  source: generated"),
     ".yaml", r"duplicate key 'source' at line 5"),
    ("duplicate subtask key", spec_with('    completion: "carrying_type', '    proximity: x\n    completion: "carrying_type'),
     ".yaml", r"duplicate key 'proximity'"),
    ("duplicate flow key", "task_space: doorkey\nprovenance: {notes: a, notes: b}\n", ".yaml", r"duplicate key 'notes'"),
    ("invalid UTF-8 byte", DOORKEY_SPEC.encode()[:100] + b"\xff" + DOORKEY_SPEC.encode()[100:], ".yaml",
     r"not UTF-8 text: byte 0xff at byte offset 100"),
    ("truncated UTF-8 sequence", b"task_space: doorkey\nprovenance: {notes: \xe2\x82}\n", ".yaml",
     r"not UTF-8 text: byte 0xe2 at byte offset 40"),
    ("UTF-16 file", DOORKEY_SPEC.encode("utf-16"), ".yaml", r"not UTF-8 text: byte 0xff at byte offset 0"),
    ("latin-1 file", "task_space: doorkey\nprovenance: {notes: caf\xe9}\n".encode("latin-1"), ".yaml",
     r"not UTF-8 .*byte offset"),
    ("NUL byte", "task_space: doorkey\x00\n", ".yaml", r"unacceptable character #x0000 at character offset 19"),
    ("bell character", "task_space: door\x07key\n", ".yaml", r"unacceptable character #x0007"),
    ("larger than 1 MB", "task_space: doorkey\n" + "#" * 1_100_000 + "\n", ".yaml", r"at most 1000000 \(1 MB\)"),
    ("empty file", "", ".yaml", r"expected a mapping at the top level, got NoneType"),
    ("a list", "- a\n- b\n", ".yaml", r"expected a mapping at the top level, got list"),
    ("a scalar", "doorkey\n", ".yaml", r"expected a mapping at the top level, got str"),
    ("two documents", "task_space: doorkey\n---\ntask_space: doorkey\n", ".yaml", r"but found another document"),
    ("tab indentation", "provenance:\n\tsource: x\n", ".yaml", r"invalid YAML at line 2.*'\\t'"),
    ("unclosed quote", "task_space: 'doorkey\n", ".yaml", r"invalid YAML at line 2.*quoted scalar"),
    ("unclosed flow list", "subtasks: [a, b\n", ".yaml", r"invalid YAML at line 2.*flow sequence from line 1"),
    ("python tag", "task_space: !!python/object/apply:os.system [echo hi]\n", ".yaml",
     r"could not determine a constructor for the tag"),
    ("unhashable key", "{[1]: 2}\n", ".yaml", r"found unhashable key"),
    ("unknown top key", spec_with("task_space: doorkey", "task_space: doorkey\nsubtask: []"), ".yaml",
     r"unknown key\(s\) \['subtask'\]; valid keys"),
    ("unsupported format", spec_with("format: mrbt-spec/1", "format: mrbt-spec/2"), ".yaml",
     r"format: unsupported format 'mrbt-spec/2'"),
    ("missing task_space", spec_with("task_space: doorkey\n", ""), ".yaml", r"task_space: missing"),
    ("unknown task_space", spec_with("task_space: doorkey", "task_space: doorkeys"), ".yaml",
     r"task_space: unknown task space 'doorkeys'"),
    ("task_space a list", spec_with("task_space: doorkey", "task_space: [doorkey]"), ".yaml",
     r"task_space: expected a non-empty string, got \['doorkey'\]"),
    ("provenance a list", "task_space: doorkey\nprovenance: [a]\n", ".yaml", r"provenance: expected a mapping"),
    ("provenance unknown key", spec_with("  source: hand-written", "  source: hand-written\n  author: me"), ".yaml",
     r"provenance: unknown key\(s\) \['author'\]"),
    ("provenance source invalid", spec_with("  source: hand-written", "  source: handwritten"), ".yaml",
     r"provenance.source: must be one of \('hand-written', 'generated'\)"),
    ("generated without model", spec_with("  source: hand-written", "  source: generated"), ".yaml",
     r"provenance.model: a generated spec must name the model"),
    ("no subtasks", "task_space: doorkey\nsubtasks: []\n", ".yaml", r"subtasks: expected a non-empty list"),
    ("subtasks a mapping", "task_space: doorkey\nsubtasks: {a: 1}\n", ".yaml", r"subtasks: expected a non-empty list"),
    ("17 subtasks", "task_space: doorkey\nsubtasks: [" + ", ".join(["{}"] * 17) + "]\n", ".yaml",
     r"17 subtasks; at most 16"),
    ("subtask a string", "task_space: doorkey\nsubtasks: [open the door]\n", ".yaml",
     r"subtasks\[0\]: expected a mapping with keys completion"),
    ("subtask missing proximity", spec_with('    proximity: "adjacent(agent_pos, key_pos[YELLOW])"\n', ""), ".yaml",
     r"subtasks\[0\].proximity: missing"),
    ("subtask unknown key", spec_with("- name: acquire key", "- name: acquire key\n    reward: 1"), ".yaml",
     r"subtasks\[0\]: unknown key\(s\) \['reward'\]"),
    ("empty subtask name", spec_with("- name: acquire key", "- name: ''"), ".yaml",
     r"subtasks\[0\].name: expected a non-empty string, got ''"),
    ("huge subtask name list", spec_with("- name: acquire key", "- name: [" + ", ".join(["x" * 50] * 500) + "]"),
     ".yaml", r"subtasks\[0\].name: expected a non-empty string, got \['x+', .*\.\.\."),
    ("completion an int", spec_with('    completion: "carrying_type == KEY or door_state[YELLOW] != LOCKED"',
                                    "    completion: 1"), ".yaml",
     r"subtasks\[0\].completion: expected a non-empty string, got 1"),
    ("completion fullwidth letter", spec_with('completion: "carrying_type', 'completion: "c\uff41rrying_type'), ".yaml",
     r"subtasks\[0\].completion: invalid formula: column 2: non-ASCII character .*U\+FF41.*hint: retype it as "
     r"'carrying_type'"),
    ("proximity float literal", spec_with('    proximity: "adjacent(agent_pos, key_pos[YELLOW])"',
                                          "    proximity: agent_pos[0] * 1.0 > 100.0"), ".yaml",
     r"subtasks\[0\].proximity: invalid formula: .*float.*hint:"),
    ("navigate_mask a string", spec_with("    navigate_mask: [left, right, forward]", "    navigate_mask: left"),
     ".yaml", r"navigate_mask: expected a list of action names, got 'left'"),
    ("empty interact_mask", spec_with("    interact_mask: [left, right, pickup]", "    interact_mask: []"), ".yaml",
     r"interact_mask: an action mask must allow at least one action"),
    ("unknown action", spec_with("    interact_mask: [left, right, pickup]", "    interact_mask: [left, right, grab]"),
     ".yaml", r"interact_mask\[2\]: unknown action 'grab'; valid actions: left, right, forward, pickup"),
    ("fullwidth action name", spec_with("    interact_mask: [left, right, pickup]",
                                        "    interact_mask: [left, right, \uff50ickup]"), ".yaml",
     r"interact_mask\[2\]: unknown action .*U\+FF50; names are ASCII; did you mean 'pickup'\?"),
    ("two subtasks of one name", spec_with("- name: open door", "- name: acquire key"), ".yaml",
     r"subtasks\[1\].name: 'acquire key' is also subtasks\[0\]'s name; names must differ"),
    ("names differing only in outer spaces", spec_with("- name: open door", "- name: ' acquire key '"), ".yaml",
     r"subtasks\[1\].name: ' acquire key ' is also subtasks\[0\]'s name"),
    ("action listed twice", spec_with("    navigate_mask: [left, right, forward]",
                                      "    navigate_mask: [left, left, forward]"), ".yaml",
     r"navigate_mask\[1\]: action 'left' listed twice"),
    ("action as number", spec_with("    navigate_mask: [left, right, forward]", "    navigate_mask: [0, 1, 2]"),
     ".yaml", r"navigate_mask\[0\]: unknown action 0"),
    ("JSON not valid", '{"task_space": "doorkey",}', ".json", r"invalid JSON at line 1, column 26: Expecting property name"),
    ("JSON duplicate key", '{"task_space": "doorkey", "task_space": "lockedroom"}', ".json",
     r"duplicate key 'task_space'"),
    ("JSON NaN", '{"task_space": "doorkey", "provenance": {"notes": NaN}}', ".json", r"NaN is not valid JSON"),
    ("JSON nested 5000 deep", '{"task_space": ' + "[" * 5000 + "]" * 5000 + "}", ".json",
     r"nested deeper than 64 levels"),
    ("JSON invalid UTF-8", b'{"task_space": "door\xc3key"}', ".json", r"not UTF-8 text: byte 0xc3 at byte offset 20"),
]

# -- formulas: (id, task space, formula, pattern) ---------------------------------------------------
FORMULAS = [
    ("fullwidth a", "doorkey", "c\uff41rrying_type == KEY", r"column 2: non-ASCII character 'ａ' \(U\+FF41 FULLWIDTH LATIN SMALL LETTER A\) in the name 'cａrrying_type'"),
    ("cyrillic a", "doorkey", "c\u0430rrying_type == KEY", r"U\+0430 CYRILLIC SMALL LETTER A"),
    ("cyrillic o in constant", "doorkey", "door_state[YELLOW] != L\u041eCKED", r"column 24: non-ASCII.*U\+041E"),
    ("ligature fi", "lockedroom", "carrying_type == KEY and \ufb01 == 1", r"U\+FB01 LATIN SMALL LIGATURE FI.*'fi'"),
    ("zero-width space", "doorkey", "carrying_type\u200b == KEY", r"column 14: .*U\+200B ZERO WIDTH SPACE.*hint: formulas are written in ASCII"),
    ("non-breaking space", "doorkey", "carrying_type ==\u00a0KEY", r"column 17: non-ASCII character '\\xa0' \(U\+00A0 NO-BREAK SPACE\) in `"),
    ("superscript two", "doorkey", "agent_pos[0]\u00b2 > 1", r"U\+00B2 SUPERSCRIPT TWO.*hint: retype it as '2'"),
    ("fullwidth digit", "doorkey", "agent_pos[0] > \uff11", r"U\+FF11 FULLWIDTH DIGIT ONE.*retype it as '1'"),
    ("fullwidth equals", "doorkey", "carrying_type \uff1d\uff1d KEY", r"U\+FF1D FULLWIDTH EQUALS"),
    ("unicode minus", "doorkey", "agent_pos[0] > \u22121", r"U\+2212 MINUS SIGN"),
    ("smart quotes", "doorkey", "carrying_type == \u201cKEY\u201d", r"U\+201C LEFT DOUBLE QUOTATION MARK"),
    ("float meets int", "doorkey", "agent_pos[0] * 1.0 > 100.0", r"float literal 1.0 in an integer formula.*hint: .*write 1 instead of 1.0"),
    ("int32 overflow", "doorkey", "carrying_type * 65536 * 65536 == KEY * 65536 * 65536",
     r"integer overflow: `carrying_type \* 65536 \* 65536` ranges over \[-4294967296, 42949672960\]"),
    ("literal outside int32", "doorkey", "agent_pos[0] > 99999999999", r"integer literal 99999999999 is outside int32"),
    ("unknown name", "doorkey", "carrying == KEY", r"column 1: unknown name 'carrying' in `carrying == KEY`; hint: did you mean 'carrying_type'"),
    ("unknown function", "doorkey", "near(agent_pos, key_pos[YELLOW])", r"column 1: unknown function 'near' in .*hint: functions: abs"),
    ("lambda", "doorkey", "(lambda: 1)() == 1", r"only the built-in formula functions can be called"),
    ("dunder attribute", "doorkey", "agent_pos.__class__ == 1", r"attribute access `.__class__` is not allowed"),
    ("dunder import", "doorkey", "__import__('os') == 1", r"unknown function '__import__'"),
    ("string constant", "doorkey", "carrying_type == 'KEY'", r"str constants are not allowed"),
    ("list literal", "doorkey", "agent_pos == [1, 2]", r"not allowed in formulas"),
    ("comprehension", "doorkey", "any([x for x in agent_pos])", r"column 1: unknown function 'any'"),
    ("walrus", "doorkey", "(x := 1) == 1", r"assignment expressions \(:=\) are not allowed"),
    ("f-string", "doorkey", "f'{agent_pos}' == 1", r"f-strings are not allowed"),
    ("syntax error", "doorkey", "carrying_type == == KEY", r"syntax error: invalid syntax"),
    ("statement", "doorkey", "import os", r"syntax error"),
    ("two statements", "doorkey", "carrying_type == KEY; 1", r"syntax error"),
    ("empty", "doorkey", "", r"^empty formula$"),
    ("whitespace only", "doorkey", "   \n  ", r"empty formula"),
    ("longer than 4000 characters", "doorkey", "carrying_type == KEY or " * 200 + "True",
     r"formula longer than 4000 characters"),
    ("nested 100 deep", "doorkey", "not " * 100 + "carrying_type == KEY", r"nested deeper than 64 levels"),
    ("not a bool", "doorkey", "agent_pos[0] + 1", r"the formula is of type int, expected bool in `agent_pos\[0\] \+ 1`; hint: compare"),
    ("task alone", "lockedroom", "task == 1", r"`task` must be followed by a task variable"),
    ("unknown task variable", "lockedroom", "task.colour == 1", r"unknown task variable 'colour'"),
    ("bitwise xor", "doorkey", "(agent_pos[0] ^ 1) == 0", r"operator \^ is not allowed.*hint: only \+, - and \*"),
    ("keyword argument", "doorkey", "adjacent(a=agent_pos, b=key_pos[YELLOW])", r"adjacent\(\) takes no keyword arguments"),
    ("not a string", "doorkey", 42, r"a formula must be a string, got int"),
]

# -- experiment config files: (id, file content, extra arguments, pattern) -------------------------
XCONFIGS = [
    ("invalid YAML", "env: [doorkey\n", [], r"config file .*: invalid YAML at line 2"),
    ("duplicate key", "env: doorkey\ntotal_steps: 1000\ntotal_steps: 2000\n", [],
     r"duplicate key 'total_steps' at line 3"),
    ("alias bomb", "env: doorkey\nname: " + billion_laughs() + "\n", [], r"alias bomb"),
    ("nested 5000 deep", "env: " + "[" * 5000 + "]" * 5000 + "\n", [], r"nested deeper than 64"),
    ("invalid UTF-8", b"env: doorkey\nname: \xff\n", [], r"not UTF-8 text: byte 0xff at byte offset 19"),
    ("a list", "- env\n", [], r"a config file must be a mapping"),
    ("unknown key", "env: doorkey\nlearning_rate: 0.1\n", [], r"unknown key 'learning_rate'; valid keys: config, env"),
    ("sets config", "env: doorkey\nconfig: other\n", [], r"may not set 'config'"),
    ("ppo not a mapping", "env: doorkey\nppo: 0.1\n", [], r"ppo must be a mapping"),
    ("ppo unknown field", "env: doorkey\nppo: {learning_rate: 0.1}\n", [], r"unknown key 'ppo.learning_rate'"),
    ("ppo total_steps", "env: doorkey\nppo: {total_steps: 5}\n", [], r"set total_steps at the top level"),
    ("lr NaN", "env: doorkey\nppo: {lr: .nan}\n", [], r"lr must be a finite number \(got nan\)"),
    ("clip_eps infinite", "env: doorkey\nppo: {clip_eps: .inf}\n", [], r"clip_eps must be a finite number \(got inf\)"),
    ("stochastic maybe", "env: doorkey\nstochastic: maybe\n", [], r"stochastic must be true or false, got 'maybe'"),
    ("stochastic 1", "env: doorkey\nstochastic: 1\n", [], r"stochastic must be true or false, got 1"),
    ("seeds true", "env: doorkey\nseeds: true\n", [], r"seeds must be a positive int or 'auto', got True"),
    ("total_steps negative", "env: doorkey\ntotal_steps: -5\n", [], r"total_steps must be a positive int, got -5"),
    ("env_kwargs a list", "env: doorkey\nenv_kwargs: [1]\n", [], r"env_kwargs must be a mapping"),
    ("ablation unknown", "env: doorkey\nablation: MRBT\n", [], r"ablation='MRBT'; valid: task, procedure, rbt, mrbt, all"),
    ("logger unknown", "env: doorkey\nlogger: tb\n", [], r"logger='tb'; valid: none, tensorboard, wandb"),
    ("seed a bool", "env: doorkey\nseed: false\n", [], r"seed must be an int, got False"),
    ("name a number", "env: doorkey\nname: 7\n", [], r"name must be a string, got 7"),
    ("out empty", "env: doorkey\nout: ''\n", [], r"out is empty; leave it out for its default 'results'"),
    ("spec blank", "env: doorkey\nspec: '  '\n", [], r"spec is empty; leave it out$"),
    ("name emptied", "env: doorkey\n", ["name="], r"name is empty; leave it out$"),
    ("no env", "total_steps: 1000\n", [], r"no environment: pass config=<name>"),
    ("overridden badly", "env: doorkey\n", ["ppo.gamma=1.5"], r"gamma must be in \[0, 1\]"),
]

# -- LLM config files: (id, file content, pattern) --------------------------------------------------
LLM_CONFIGS = [
    ("invalid YAML", "llm: {mode: replay\n", r"config file .*: invalid YAML at line 2"),
    ("duplicate key", "task_space: doorkey\ntask_space: lockedroom\n", r"duplicate key 'task_space' at line 2"),
    ("alias bomb", "task_space: doorkey\nout: " + billion_laughs() + "\n", r"alias bomb"),
    ("a list", "- llm\n", r"expected a mapping at the top level"),
    ("unknown key", "task_space: doorkey\nllm: {modle: x}\n", r"unknown key 'llm.modle' \(did you mean 'llm.mode'\?\); valid keys: task_space"),
    ("timeout infinite", "task_space: doorkey\nllm: {timeout_s: .inf}\n", r"llm.timeout_s must be a finite number"),
    ("max_retries text", "task_space: doorkey\nllm: {max_retries: many}\n",
     r"llm.max_retries must be an integer, got 'many'"),
    ("scripted maybe", "task_space: doorkey\nllm: {scripted: maybe}\n", r"llm.scripted must be true/false, got 'maybe'"),
    ("mode unknown", "task_space: doorkey\nllm: {mode: offline}\n", r"llm.mode must be one of live, record, replay"),
    ("invalid UTF-8", b"task_space: door\xfekey\n", r"not UTF-8 text: byte 0xfe at byte offset 16"),
]

# -- command lines: (id, tool, argv, exit status, pattern); {tmp} is a scratch folder ---------------
V = [f"spec={DOORKEY}"]
R = ["config=doorkey", "out={tmp}/runs", "progress=false"]
#: a live LLM configuration whose server is never reached (the errors come first)
LLM_LIVE = ["task_space=doorkey", "llm.base_url=http://127.0.0.1:9/v1", "llm.model=m", "out={tmp}/llm"]
CLI = [
    # verify.stochastic_search (the trap search)
    ("search dynamics unknown", "search", ["env=doorkey", "dynamics=bogus"], 2,
     r"dynamics='bogus'; valid: stochastic, deterministic"),
    ("search env unknown", "search", ["env=nope"], 2, r"env=nope: unknown environment 'nope'; known: doorkey"),
    ("search env without explicit states", "search", ["env=pickandplace", "dynamics=deterministic"], 2,
     r"env=pickandplace: .* has no step_with_draw: the search needs a MiniGrid env"),
    ("search seeds text", "search", ["env=doorkey", "seeds=x"], 2, r"seeds must be a comma list of ints, got 'x'"),
    ("search max_states=0", "search", ["env=doorkey", "max_states=0"], 2, r"max_states must be a positive int"),
    ("search seeds empty", "search", ["env=doorkey", "seeds=,"], 2, r"seeds is empty; give the reset seeds"),
    ("search spec empty", "search", ["env=doorkey", "spec="], 2, r"spec is empty; leave it out for the env's shipped spec"),
    ("search out empty", "search", ["env=doorkey", "out="], 2, r"out is empty; give the path to write to"),
    ("search spec missing", "search", ["env=doorkey", "spec={tmp}/none.yaml"], 2, r"file not found: .*none.yaml"),
    # a key given twice, whichever command parses it
    ("run config twice", "run", ["config=lockedroom", "config=doorkey"], 2,
     r"config= given twice \('lockedroom' and 'doorkey'\); give it once"),
    ("run ppo key twice", "run", ["config=doorkey", "ppo.lr=1e-3", "ppo.lr=2e-3"], 2,
     r"ppo.lr= given twice \('1e-3' and '2e-3'\)"),
    ("verify config twice", "verify", ["config=doorkey", "config=doorkey"], 2, r"config= given twice"),
    ("search env twice", "search", ["env=doorkey", "env=lockedroom"], 2, r"env= given twice"),
    ("plots run twice", "plots", ["run={tmp}/badrun", "run={tmp}/badrun2"], 2, r"run= given twice"),
    # experiments.render, experiments.plots
    ("render out empty", "render", V + ["format=svg", "out= "], 2, r"out is empty; give the path to write to"),
    ("plots not a run folder", "plots", ["run={tmp}/badrun"], 2,
     r"run=.*badrun: not a run folder of experiments.run \(no metrics.csv\)"),
    ("plots run missing", "plots", ["run={tmp}/none"], 2, r"run=.*none: not a run folder"),
    # experiments.transfer
    ("transfer not a run folder", "transfer", ["run={tmp}/none"], 2, r"not a run folder of experiments.run"),
    ("transfer episodes=0", "transfer", ["run={tmp}", "episodes=0"], 2, r"episodes must be a positive int, got 0"),
    ("transfer workers=0", "transfer", ["run={tmp}", "workers=0"], 2, r"workers must be a positive int, got 0"),
    ("transfer out empty", "transfer", ["run={tmp}", "out="], 2, r"out is empty; leave it out for <run>/transfer"),
    ("transfer layout empty", "transfer", ["run={tmp}", "layout= "], 2, r"layout is empty; leave it out$"),
    ("transfer masks unknown", "transfer", ["run={tmp}", "masks=all"], 2, r"masks must be paper \| mrbt \| none"),
    ("transfer settings unknown", "transfer", ["run={tmp}", "settings=windy"], 2,
     r"settings='windy': a comma list of deterministic, stochastic"),
    # verify.run
    ("verify only=bogus", "verify", V + ["only=bogus"], 2, r"unknown specification 'bogus'; known: completion_correctness"),
    ("verify out empty", "verify", V + ["out="], 2, r"out is empty; give the path to write to"),
    ("verify only=,", "verify", V + ["only=,"], 2, r"only=',' names no check"),
    ("verify only=:0", "verify", V + ["only=:0"], 2, r"unknown specification ''"),
    ("verify only index text", "verify", V + ["only=completion_correctness:x"], 2, r"the subtask index must be an int"),
    ("verify only index -1", "verify", V + ["only=completion_correctness:-1"], 2, r"must be an int >= 0, got '-1'"),
    ("verify only index 99", "verify", V + ["only=completion_correctness:99"], 2, r"subtask index in 0..2, got 99"),
    ("verify only global with index", "verify", V + ["only=maximal_reward:0"], 2, r"maximal_reward is checked over all"),
    ("verify timeout_s=inf", "verify", V + ["timeout_s=inf"], 2, r"timeout_s must be a finite number, got 'inf'"),
    ("verify timeout_s=nan", "verify", V + ["timeout_s=nan"], 2, r"timeout_s must be a finite number, got 'nan'"),
    ("verify timeout_s=-1", "verify", V + ["timeout_s=-1"], 2, r"timeout_s must be > 0"),
    ("verify timeout_s=soon", "verify", V + ["timeout_s=soon"], 2, r"timeout_s must be a number, got 'soon'"),
    ("verify horizon=1", "verify", V + ["horizon=1"], 2, r"horizon must be >= 2"),
    ("verify horizon=1e3", "verify", V + ["horizon=1e3"], 2, r"horizon must be an int, got '1e3'"),
    ("verify n_distinct=0", "verify", V + ["n_distinct=0"], 2, r"n_distinct must be >= 1"),
    ("verify inconclusive=maybe", "verify", V + ["inconclusive=maybe"], 2, r"inconclusive must be one of"),
    ("verify distinct=all", "verify", V + ["distinct=all"], 2, r"distinct must be 'initial' or 'trajectory'"),
    ("verify symmetry=on", "verify", V + ["symmetry=on"], 2, r"symmetry must be 'auto' or 'off'"),
    ("verify induction=maybe", "verify", V + ["induction=maybe"], 2, r"induction must be true or false, got 'maybe'"),
    ("verify seed=1.5", "verify", V + ["seed=1.5"], 2, r"seed must be an int, got '1.5'"),
    ("verify trap_seeds text", "verify", V + ["trap_seeds=abc"], 2, r"trap_seeds must be an int, got 'abc'"),
    ("verify trap_seeds=-1", "verify", V + ["trap_seeds=-1"], 2, r"trap_seeds must be >= 0"),
    ("verify trap_seeds=true", "verify", V + ["trap_seeds=true"], 2, r"trap_seeds must be an int, got 'true'"),
    ("verify trap_max_states=0", "verify", V + ["trap_max_states=0"], 2, r"trap_max_states must be >= 1"),
    ("verify only=mask_traps:0", "verify", V + ["only=mask_traps:0"], 2, r"mask_traps is one check of the whole tree"),
    ("verify unknown key", "verify", V + ["horizn=5"], 2, r"unknown key 'horizn'; valid keys: config, spec, out"),
    ("verify not key=value", "verify", ["doorkey"], 2, r"argument 'doorkey' is not key=value"),
    ("verify spec and config", "verify", V + ["config=doorkey"], 2, r"give exactly one of config="),
    ("verify neither", "verify", [], 2, r"give exactly one of config="),
    ("verify spec a directory", "verify", ["spec={tmp}"], 2, r"spec file .* is a directory; give a file"),
    ("verify spec missing", "verify", ["spec={tmp}/none.yaml"], 2, r"spec file not found: .*none.yaml"),
    ("verify config unknown", "verify", ["config=doorkeys"], 2, r"no spec file, shipped spec or experiment config named"),
    ("verify config a directory", "verify", ["config={tmp}"], 2, r"no spec file, shipped spec or experiment config"),
    ("verify spec invalid YAML", "verify", ["spec={tmp}/invalid.yaml"], 2, r"invalid YAML at line 2"),
    ("verify config invalid YAML", "verify", ["config={tmp}/invalid.yaml"], 2, r"spec file .*invalid.yaml: invalid YAML"),
    ("verify config alias bomb", "verify", ["config={tmp}/bomb.yaml"], 2, r"alias bomb"),
    ("verify spec alias bomb", "verify", ["spec={tmp}/bomb.yaml"], 2, r"alias bomb"),
    ("verify spec nested deep", "verify", ["spec={tmp}/deep.yaml"], 2, r"nested deeper than 64 levels"),
    ("verify spec invalid UTF-8", "verify", ["spec={tmp}/latin1.yaml"], 2, r"not UTF-8 text: byte 0xe9"),
    ("verify out a directory", "verify", V + ["out={tmp}"], 2, r"out=.* is a directory; give the report's file name"),
    ("verify out under a file", "verify", V + ["out={tmp}/afile/r.json"], 2, r"afile is not a folder"),
    ("verify out unwritable", "verify", V + ["out=/proc/nope/r.json"], 2, r"out=/proc/nope/r.json: cannot write there"),
    # experiments.run
    ("run ppo.lr=nan", "run", R + ["ppo.lr=nan"], 2, r"lr must be a finite number \(got nan\)"),
    ("run ppo.clip_eps=inf", "run", R + ["ppo.clip_eps=inf"], 2, r"clip_eps must be a finite number \(got inf\)"),
    ("run ppo.lr=-1", "run", R + ["ppo.lr=-1"], 2, r"lr must be positive \(got -1\)"),
    ("run ppo.lr=fast", "run", R + ["ppo.lr=fast"], 2, r"lr must be a number \(got 'fast'\)"),
    ("run ppo.num_envs=2.5", "run", R + ["ppo.num_envs=2.5"], 2, r"num_envs must be an int \(got 2.5\)"),
    ("run seeds=true", "run", R + ["seeds=true"], 2, r"seeds must be a positive int or 'auto', got True"),
    ("run seeds=0", "run", R + ["seeds=0"], 2, r"seeds must be a positive int or 'auto', got 0"),
    ("run stochastic=maybe", "run", R + ["stochastic=maybe"], 2, r"stochastic must be true or false, got 'maybe'"),
    ("run progress=2", "run", ["config=doorkey", "out={tmp}/runs", "progress=2"], 2, r"progress must be true or false, got 2"),
    ("run eval_greedy=sometimes", "run", R + ["eval_greedy=sometimes"], 2, r"eval_greedy must be true or false"),
    ("run total_steps=1e6", "run", R + ["total_steps=1e6"], 2, r"total_steps must be a positive int, got 1000000.0"),
    ("run ablation=MRBT", "run", R + ["ablation=MRBT"], 2, r"ablation='MRBT'; valid: task, procedure, rbt, mrbt"),
    ("run preset=slow", "run", R + ["preset=slow"], 2, r"preset='slow'; valid: paper"),
    ("run devices=0", "run", R + ["devices=0"], 2, r"devices must be a positive int or 'all', got 0"),
    ("run unknown key", "run", R + ["lr=0.1"], 2, r"unknown key 'lr'; valid keys: config, env"),
    ("run unknown ppo key", "run", R + ["ppo.learning_rate=0.1"], 2, r"unknown key 'ppo.learning_rate'"),
    ("run not key=value", "run", ["doorkey"], 2, r"argument 'doorkey' is not key=value"),
    ("run out empty", "run", ["config=doorkey", "out="], 2, r"out is empty; leave it out for its default 'results'"),
    ("run mission table too small", "run", R + ["ppo.mission_vocab=5"], 2,
     r"mission token id \d+ >= mission_vocab 5; set ppo.mission_vocab >= \d+"),
    ("run config unknown", "run", ["config=doorkeys"], 2, r"no config 'doorkeys' .*known configs: doorkey"),
    ("run config invalid YAML", "run", ["config={tmp}/invalid.yaml"], 2, r"invalid YAML at line 2"),
    ("run config alias bomb", "run", ["config={tmp}/bomb.yaml"], 2, r"alias bomb"),
    ("run config a directory", "run", ["config={tmp}/folder.yaml"], 2, r"config file .*folder.yaml is a directory"),
    ("run env_kwargs unknown", "run", R + ["env_kwargs.colour=1"], 2, r"env_kwargs.colour: env doorkey has no such"),
    ("run resume not a run", "run", ["resume={tmp}"], 2, r"no config.yaml there \(not a run folder\)"),
    ("run resume bad run config", "run", ["resume={tmp}/badrun"], 2, r"run config .*badrun/config.yaml: invalid YAML at line 2"),
    ("run spec a directory", "run", R + ["spec={tmp}"], 2, r"spec file .* is a directory"),
    ("run spec invalid UTF-8", "run", R + ["spec={tmp}/latin1.yaml"], 2, r"not UTF-8 text"),
    # experiments.report
    ("report unknown key", "report", ["table=print"], 2, r"unknown key 'table'; valid keys: add, command"),
    ("report not key=value", "report", ["tables"], 2, r"argument 'tables' is not key=value"),
    ("report command without add", "report", ["command=x"], 2, r"command= goes with add="),
    ("report add nothing", "report", ["add=,"], 2, r"add= names no run folder; give add=<run folder>"),
    ("report nothing to do", "report", ["data={tmp}/data"], 2, r"nothing to do: give add=<run folder>, figures="),
    ("report tables empty", "report", ["tables="], 2, r"tables is empty; give the path \(or tables=print\)"),
    ("report figures empty", "report", ["figures= "], 2, r"figures is empty; give the path$"),
    ("report data empty", "report", ["data=", "tables=print"], 2, r"data is empty; give the path$"),
    ("report add missing folder", "report", ["add={tmp}/none", "data={tmp}/data"], 2, r"none: no such folder"),
    ("report add not a run", "report", ["add={tmp}", "data={tmp}/data"], 2, r"not a run folder of experiments.run"),
    ("report add bad run config", "report", ["add={tmp}/badrun2", "data={tmp}/data"], 2,
     r"run config .*: duplicate key 'seeds'"),
    # llm.generate
    ("llm unknown key", "llm", ["task_space=doorkey", "llm.modle=x"], 2, r"unknown key 'llm.modle'"),
    ("llm mode unknown", "llm", ["task_space=doorkey", "llm.mode=offline"], 2, r"llm.mode must be one of live"),
    ("llm timeout nan", "llm", ["task_space=doorkey", "llm.timeout_s=.nan"], 2, r"llm.timeout_s must be a finite"),
    ("llm timeout text", "llm", ["task_space=doorkey", "llm.timeout_s=nan"], 2, r"llm.timeout_s must be an integer or a number, got 'nan'"),
    ("llm max_rounds text", "llm", ["task_space=doorkey", "pipeline.max_rounds=x"], 2,
     r"pipeline.max_rounds must be an integer, got 'x'"),
    ("llm config missing", "llm", ["config=nonesuch"], 2, r"config 'nonesuch': .* not found; configs: doorkey"),
    ("llm config invalid YAML", "llm", ["config={tmp}/invalid.yaml"], 2, r"invalid YAML at line 2"),
    ("llm config a directory", "llm", ["config={tmp}/folder.yaml"], 2, r"is a directory, not a file"),
    ("llm value alias bomb", "llm", ["task_space=doorkey", "out=" + billion_laughs()], 2, r"alias bomb"),
    ("llm value duplicate key", "llm", ["task_space=doorkey", "out={a: 1, a: 2}"], 2, r"duplicate key 'a'"),
    ("llm no task space", "llm", [], 2, r"no task space: give config=<name>"),
    ("llm temperature -5", "llm", ["task_space=doorkey", "pipeline.temperature=-5"], 2,
     r"pipeline.temperature must be in \[0, 2\] or null, got -5"),
    ("llm max_tokens 0", "llm", ["task_space=doorkey", "pipeline.max_tokens=0"], 2, r"pipeline.max_tokens must be >= 1"),
    ("llm backoff negative", "llm", LLM_LIVE + ["llm.backoff_s=-1"], 2, r"llm.backoff_s must be >= 0, got -1"),
    ("llm max_rounds 0", "llm", ["task_space=doorkey", "pipeline.max_rounds=0"], 2, r"pipeline.max_rounds must be >= 1"),
    ("llm unknown check", "llm", ["task_space=doorkey", "pipeline.completion_checks=[bogus]"], 2,
     r"unknown check\(s\) \['bogus'\]; valid: \['completion_correctness'"),
    ("llm verify horizon 1", "llm", LLM_LIVE + ["verify.horizon=1"], 2, r"verify settings: horizon must be >= 2"),
    ("llm prompt version", "llm", ["task_space=doorkey", "pipeline.prompt_version=v9"], 2,
     r"prompt versions available: v1"),
    ("llm replay transcript not JSON", "llm", ["task_space=doorkey", "llm.mode=replay", "llm.transcript={tmp}/bomb.yaml"],
     2, r"transcript .*bomb.yaml: invalid JSON at line 1"),
    ("llm not key=value", "llm", ["doorkey"], 2, r"argument 'doorkey' is not key=value"),
    ("llm unknown task space", "llm", ["task_space=doorkeys", "llm.mode=replay"], 2, r"doorkeys"),
    # experiments.evaluate
    ("evaluate no run", "evaluate", ["run={tmp}/none"], 2, r"not a run folder of experiments.run \(no config.yaml\)"),
    ("evaluate episodes=0", "evaluate", ["run={tmp}", "episodes=0"], 2, r"episodes must be a positive int, got '0'"),
    ("evaluate greedy=maybe", "evaluate", ["run={tmp}", "greedy=maybe"], 2, r"greedy must be true or false"),
    ("evaluate bad run config", "evaluate", ["run={tmp}/badrun"], 2, r"run config .*: invalid YAML"),
]

# -- LLM replies: (id, stage, reply text, pattern) --------------------------------------------------
REPLIES = [
    ("empty", "subtasks", "", r"the reply was empty"),
    ("prose", "subtasks", "First open the door, then pick up the key.", r"no JSON object found in the reply"),
    ("truncated", "subtasks", '{"subtasks": [{"name": "a", "descr', r"malformed or incomplete"),
    ("JSON array", "subtasks", "[1, 2]", r"the reply's JSON is a list, not an object"),
    ("subtasks a string", "subtasks", '{"subtasks": "open the door"}', r"'subtasks' must be a list, got a string"),
    ("no subtasks", "subtasks", '{"subtasks": []}', r"'subtasks' has 0 entries; give between 1 and 8"),
    ("too many subtasks", "subtasks", json.dumps({"subtasks": [{"name": f"s{i}", "description": "d"} for i in range(9)]}),
     r"has 9 entries"),
    ("subtask a number", "subtasks", '{"subtasks": [3]}', r"subtasks\[0\] must be an object"),
    ("repeated name", "subtasks", json.dumps({"subtasks": [{"name": "a", "description": "d"}] * 2}),
     r"repeats an earlier subtask name"),
    ("name too long", "subtasks", json.dumps({"subtasks": [{"name": "n" * 200, "description": "d"}]}),
     r"name is longer than 80 characters"),
    ("extra key", "subtasks", json.dumps({"subtasks": [{"name": "a", "description": "d", "reward": 1}]}),
     r"unexpected key\(s\) 'reward'"),
    ("huge reply", "subtasks", "x" * 100_001, r"the reply is 100001 characters long"),
    ("cut off", "subtasks", '{"subtasks": [', r"finish_reason=length"),
    ("formula fullwidth", "completion", json.dumps({"completion": "c\uff41rrying_type == KEY"}), r"non-ASCII character"),
    ("formula not a string", "completion", '{"completion": 5}', r"'completion' must be a string holding one formula"),
    ("formula constant", "completion", '{"completion": "True"}', r"reads no state predicate"),
    ("formula python code", "completion", json.dumps({"completion": "__import__('os').system('x')"}), r"not valid"),
    ("formula wrong key", "completion", '{"psi": "carrying_type == KEY"}', r"'completion'"),
    ("masks a string", "masks", '{"navigate_mask": "left", "interact_mask": ["pickup"]}',
     r"'navigate_mask' must be a list of action names"),
    ("masks unknown action", "masks", '{"navigate_mask": ["left"], "interact_mask": ["grab"]}',
     r"interact_mask\[0\] is the unknown action 'grab'"),
    ("masks fullwidth action", "masks", json.dumps({"navigate_mask": ["left"], "interact_mask": ["\uff50ickup"]}),
     r"interact_mask\[0\] is the unknown action 'ｐickup' \(did you mean 'pickup' written with non-ASCII characters\?\)"),
    ("masks huge action name", "masks", json.dumps({"navigate_mask": ["x" * 50_000], "interact_mask": ["pickup"]}),
     r"navigate_mask\[0\] is the unknown action 'x+\.\.\.x+'; valid actions"),
    ("masks repeated action", "masks", '{"navigate_mask": ["left", "left"], "interact_mask": ["pickup"]}',
     r"repeats the action 'left'"),
    ("masks empty", "masks", '{"navigate_mask": [], "interact_mask": ["pickup"]}', r"'navigate_mask' is empty"),
    ("masks missing key", "masks", '{"navigate_mask": ["left"]}', r"interact_mask"),
]

# -- HTTP responses of the chat server: (id, scripted steps, error type, pattern) -------------------
HTTP = [
    ("200 HTML body", [{"raw": b"<html>maintenance</html>"}] * 2, LLMUnavailableError,
     r"HTTP 200 whose body is not JSON \(Expecting value.*\) \(2 times\)"),
    ("200 HTML as text/html", [{"raw": b"<html>x</html>", "content_type": "text/html"}] * 2, LLMUnavailableError,
     r"HTTP 200 whose body is not a chat completion"),
    ("200 empty body", [{"raw": b""}] * 2, LLMUnavailableError, r"HTTP 200 whose body is not JSON"),
    ("200 truncated JSON", [{"raw": b'{"choices": [{"mess'}] * 2, LLMUnavailableError, r"not JSON"),
    ("200 invalid UTF-8", [{"raw": b"\xff\xfe\x00"}] * 2, LLMUnavailableError, r"not JSON"),
    ("200 choices a string", [{"raw": b'{"choices": "x"}'}] * 2, LLMUnavailableError, r"choices is str, not a list"),
    ("200 no choices", [{"no_choices": True}] * 2, LLMUnavailableError, r"response without choices \(2 times\)"),
    ("200 choice without message", [{"raw": b'{"choices": [1]}'}] * 2, LLMUnavailableError,
     r"a choice without a message"),
    ("200 content a number", [{"body": {"choices": [{"index": 0, "message": {"role": "assistant", "content": 5}}]}}] * 2,
     LLMUnavailableError, r"message content is int, not text"),
    ("500 twice", [{"status": 500}] * 2, LLMUnavailableError, r"HTTP 500"),
    ("503 twice", [{"status": 503}] * 2, LLMUnavailableError, r"HTTP 503"),
    ("429 twice", [{"status": 429}] * 2, LLMUnavailableError, r"HTTP 429"),
    ("400", [{"status": 400}], LLMRequestError, r"the server refused the request: HTTP 400"),
    ("401", [{"status": 401}], LLMRequestError, r"HTTP 401"),
    ("404", [{"status": 404}], LLMRequestError, r"HTTP 404"),
    ("timeouts", [{"sleep": 0.6, "content": "late"}] * 2, LLMUnavailableError, r"timed out after 0.3s \(2 times\)"),
]


def test_the_corpus_is_large_and_diverse():
    sizes = {"spec files": len(SPEC_FILES), "formulas": len(FORMULAS), "experiment configs": len(XCONFIGS),
             "LLM configs": len(LLM_CONFIGS), "command lines": len(CLI), "LLM replies": len(REPLIES),
             "HTTP responses": len(HTTP) + len(LLM_SERVER)}
    assert sum(sizes.values()) >= 150, sizes
    assert min(sizes.values()) >= 10, sizes
    for group in (SPEC_FILES, FORMULAS, XCONFIGS, LLM_CONFIGS, CLI, REPLIES, HTTP):
        names = [e[0] for e in group]
        assert len(names) == len(set(names)), [n for n in names if names.count(n) > 1]


def check_message(message: str, pattern: str, seconds: float) -> None:
    assert "Traceback" not in message
    assert "\n" not in message.strip(), f"not one line: {message!r}"
    assert len(message) < MAX_MESSAGE, f"{len(message)} characters: {message[:200]}..."
    assert re.search(pattern, message), f"{pattern!r} not in {message!r}"
    assert seconds < TIME_BOUND, f"took {seconds:.1f} s"


def write(path: Path, content) -> Path:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


@pytest.mark.parametrize("case", SPEC_FILES, ids=[c[0] for c in SPEC_FILES])
def test_spec_files(tmp_path, case):
    _, content, suffix, pattern = case
    path = write(tmp_path / f"spec{suffix}", content)
    t0 = time.monotonic()
    with pytest.raises(SpecError) as e:
        load_spec(path)
    check_message(str(e.value), pattern, time.monotonic() - t0)


@pytest.mark.parametrize("case", FORMULAS, ids=[c[0] for c in FORMULAS])
def test_formulas(case):
    _, space, text, pattern = case
    t0 = time.monotonic()
    with pytest.raises(FormulaError) as e:
        parse_formula(text, get_task_space(space))
    check_message(e.value.one_line(), pattern, time.monotonic() - t0)


@pytest.mark.parametrize("case", XCONFIGS, ids=[c[0] for c in XCONFIGS])
def test_experiment_config_files(tmp_path, case):
    _, content, extra, pattern = case
    path = write(tmp_path / "cfg.yaml", content)
    t0 = time.monotonic()
    with pytest.raises(ConfigError) as e:
        resolve_config([f"config={path}", *extra])
    check_message(str(e.value), pattern, time.monotonic() - t0)


@pytest.mark.parametrize("case", LLM_CONFIGS, ids=[c[0] for c in LLM_CONFIGS])
def test_llm_config_files(tmp_path, case):
    _, content, pattern = case
    path = write(tmp_path / "llm.yaml", content)
    t0 = time.monotonic()
    with pytest.raises(LLMConfigError) as e:
        load_llm_config([f"config={path}"])
    check_message(str(e.value), pattern, time.monotonic() - t0)


def _stop_before_training(*_, **__):
    raise AssertionError("the command line was accepted: experiments.run went on to train")


TOOLS = {
    "verify": verify_cli.exit_code,
    "run": lambda argv: cli.run(run_cli.main, argv),
    "report": report_cli.main,
    "llm": lambda argv: cli.run(generate_cli.main, argv),
    "evaluate": lambda argv: cli.run(evaluate_cli.main, argv),
    "search": lambda argv: cli.run(search_cli.main, argv),
    "transfer": transfer_cli.main,
    "render": lambda argv: cli.run(render_cli.main, argv),
    "plots": lambda argv: cli.run(plots_cli.main, argv),
}


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """Files the command lines name, and a working folder of their own (default outputs land there)."""
    write(tmp_path / "invalid.yaml", "task_space: [doorkey\nenv: x\n")
    write(tmp_path / "bomb.yaml", "task_space: doorkey\nprovenance: {notes: " + billion_laughs() + "}\n")
    write(tmp_path / "deep.yaml", "task_space: " + "[" * 5000 + "]" * 5000 + "\n")
    write(tmp_path / "latin1.yaml", "task_space: doorkey\nprovenance: {notes: caf\xe9}\n".encode("latin-1"))
    write(tmp_path / "afile", "")
    (tmp_path / "folder.yaml").mkdir()
    (tmp_path / "badrun").mkdir()
    write(tmp_path / "badrun" / "config.yaml", "config: [\n")
    (tmp_path / "badrun2").mkdir()
    for name in ("config.yaml", "summary.json", "final_eval.json", "metrics.csv"):
        write(tmp_path / "badrun2" / name, "{}")
    write(tmp_path / "badrun2" / "config.yaml", "config: {}\nseeds: 1\nseeds: 2\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(run_cli.ThreadPoolExecutor, "__init__", _stop_before_training)
    return tmp_path


@pytest.mark.parametrize("case", CLI, ids=[c[0] for c in CLI])
def test_command_lines(scratch, case):
    _, tool, argv, status, pattern = case
    argv = [a.replace("{tmp}", str(scratch)) for a in argv]
    out, err = io.StringIO(), io.StringIO()
    t0 = time.monotonic()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = TOOLS[tool](argv)
        except SystemExit as e:  # what Python would print and exit with
            code = e.code
            if isinstance(code, str):
                print(code, file=sys_stderr())
                code = 1
    seconds = time.monotonic() - t0
    lines = [line for line in err.getvalue().splitlines() if line.strip()]
    assert code == status, f"exit status {code}, expected {status}; stderr: {err.getvalue()[-300:]!r}"
    assert len(lines) == 1, f"stderr is not one line: {err.getvalue()[-600:]!r}"
    assert lines[0].startswith("error: "), lines[0]
    check_message(lines[0], pattern, seconds)


def sys_stderr():
    import sys

    return sys.stderr


PARSERS = {
    "subtasks": lambda text, space: parse_subtasks(text, 8, "length" if text.endswith("[") else None),
    "completion": lambda text, space: parse_formula_reply(text, "completion", space),
    "masks": lambda text, space: parse_masks(text, space),
}


@pytest.mark.parametrize("case", REPLIES, ids=[c[0] for c in REPLIES])
def test_llm_replies(case):
    """Reply problems go back to the model as a correction request; a formula's problem may quote
    it with a caret line, so only the first line of each problem is held to one-line rules."""
    _, stage, text, pattern = case
    t0 = time.monotonic()
    with pytest.raises(ReplyError) as e:
        PARSERS[stage](text, get_task_space("doorkey"))
    seconds = time.monotonic() - t0
    assert e.value.problems and all(p.strip() for p in e.value.problems)
    first_lines = "; ".join(p.splitlines()[0] for p in e.value.problems)
    check_message(first_lines, pattern, seconds)


@pytest.mark.parametrize("case", HTTP, ids=[c[0] for c in HTTP])
def test_http_responses(case):
    _, steps, error, pattern = case
    t0 = time.monotonic()
    with ScriptedChatServer(list(steps)) as server:
        client = OpenAIChatClient(ServerSettings(server.base_url, "k", "m"), timeout_s=0.3,
                                  max_retries=len(steps) - 1, backoff_s=0.0)
        with pytest.raises(error) as e:
            client.complete(ChatRequest((("user", "hi"),)))
    assert server.exhausted == 0
    check_message(str(e.value), pattern, time.monotonic() - t0)


# -- llm.generate end to end against a broken server: (id, scripted steps, pattern) ---------------
LLM_SERVER = [
    ("generate 200 HTML", [{"raw": b"<html>"}] * 2, r"error: LLMUnavailableError: .*HTTP 200 whose body is not JSON"),
    ("generate 200 no choices", [{"no_choices": True}] * 2, r"response without choices \(2 times\)"),
    ("generate 401", [{"status": 401}], r"error: LLMRequestError: the server refused the request: HTTP 401"),
]


@pytest.mark.parametrize("case", LLM_SERVER, ids=[c[0] for c in LLM_SERVER])
def test_llm_generate_against_a_broken_server(tmp_path, monkeypatch, case):
    _, steps, pattern = case
    monkeypatch.setenv("OPENAI_API_KEY", "test-key")
    out, err = io.StringIO(), io.StringIO()
    t0 = time.monotonic()
    with ScriptedChatServer(list(steps)) as server, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.run(generate_cli.main, ["task_space=doorkey", f"llm.base_url={server.base_url}", "llm.model=m",
                                           f"llm.max_retries={len(steps) - 1}", "llm.backoff_s=0",
                                           "verify.enabled=false", f"out={tmp_path}"])
    lines = [line for line in err.getvalue().splitlines() if line.strip()]  # progress goes to stderr too
    errors = [line for line in lines if line.startswith("error: ")]
    assert code == 2 and errors == lines[-1:], err.getvalue()[-600:]
    check_message(errors[0], pattern, time.monotonic() - t0)
