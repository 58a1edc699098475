"""Versioned prompt texts and their rendering from a task space.

The texts live in `llm/prompts/<stage>.<version>.txt` and use `string.Template` placeholders
(`$name`), so the only thing substituted is data we render ourselves: the task space's template,
task variables, predicate schema (`Schema.describe()`), goal and actions. Nothing in a prompt is
formatted with `str.format` (which can reach attributes) and nothing from a model is substituted
into a template except as plain text.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import string

from mrbt_jax.schema import TaskSpace

PROMPT_DIR = pathlib.Path(__file__).parent / "prompts"
STAGES = ("system", "subtasks", "completion", "proximity", "masks", "correction", "debug", "repeat", "inconclusive")
DEFAULT_VERSION = "v1"

#: the JSON shape each stage's reply must have, quoted back in correction requests
EXPECTED_REPLY = {
    "subtasks": '{"subtasks": [{"name": "...", "description": "..."}, ...]}',
    "completion": '{"completion": "<formula>"}',
    "proximity": '{"proximity": "<formula>"}',
    "masks": '{"navigate_mask": ["...", ...], "interact_mask": ["...", ...]}',
}


class PromptError(ValueError):
    """A prompt file is missing or a placeholder has no value."""


@dataclasses.dataclass(frozen=True)
class PromptSet:
    version: str
    texts: dict[str, str]

    @classmethod
    def load(cls, version: str = DEFAULT_VERSION, directory: pathlib.Path = PROMPT_DIR) -> "PromptSet":
        texts = {}
        for stage in STAGES:
            path = directory / f"{stage}.{version}.txt"
            if not path.is_file():
                have = sorted({p.name.split(".")[1] for p in directory.glob("system.*.txt")})
                raise PromptError(f"prompt file {path} not found; prompt versions available: {', '.join(have)}")
            texts[stage] = path.read_text()
        return cls(version, texts)

    def render(self, stage: str, **values) -> str:
        try:
            return string.Template(self.texts[stage]).substitute(values).strip() + "\n"
        except KeyError as e:
            raise PromptError(f"prompt {stage}.{self.version}: no value for placeholder {e}") from None

    # -- stage renderers -------------------------------------------------------------------------
    def system(self, space: TaskSpace) -> str:
        return self.render("system", **task_space_fields(space))

    def subtasks(self, max_subtasks: int) -> str:
        return self.render("subtasks", max_subtasks=max_subtasks)

    def completion(self, index: int, count: int, name: str, description: str) -> str:
        return self.render("completion", index=index, count=count, name=name, description=description)

    def proximity(self, index: int, count: int, name: str, completion: str) -> str:
        return self.render("proximity", index=index, count=count, name=name, completion=completion)

    def masks(self, space: TaskSpace, index: int, count: int, name: str) -> str:
        return self.render("masks", index=index, count=count, name=name, actions=json.dumps(list(space.actions)))

    def correction(self, stage: str, problems: list[str]) -> str:
        text = "\n".join(f"- {p}" for p in problems)
        return self.render("correction", problems=text, expected=EXPECTED_REPLY[stage])

    def debug(self, field: str, index: int, name: str, formula: str, failures: list[str],
              verifier_base: int = 1) -> str:
        """`verifier_base`: the number the verifier's own text gives the first subtask."""
        text = "\n\n".join(failures)
        numbering = ""
        if verifier_base != 1:
            j = index - 1 + verifier_base
            numbering = (f" (the verifier's text numbers subtasks from {verifier_base}: its subtask {j} and "
                         f"psi_{j} / phi_{j} are subtask {index} here)")
        return self.render("debug", field=field, index=index, name=name, formula=formula, failures=text,
                           numbering=numbering)

    def inconclusive(self, detail: str) -> str:
        """Stands in for a debug prompt when a check was inconclusive under inconclusive=reject;
        `detail` names the reason (a timeout after how long, or the solver's own reason)."""
        detail = detail or "solver timeout"
        if "gave up" in detail:
            advice = (" The solver gave up on this formula long before its time limit: that happens with "
                      "arithmetic it cannot decide, e.g. float literals or products mixed with integer "
                      "predicates. Use integer constants and comparisons instead.")
        else:
            advice = " A simpler formula may be decided faster."
        return self.render("inconclusive", detail=detail, advice=advice).strip()

    def repeat(self, debug_text: str) -> str:
        """A debug request for a formula the model had already proposed and seen rejected."""
        return self.render("repeat") + "\n" + debug_text


def task_space_fields(space: TaskSpace) -> dict[str, str]:
    """The task-specific information of the system prompt, from the task space's own declaration."""
    if space.task_vars:
        lines = []
        for var, dom in space.task_vars.items():
            values = ", ".join(v.upper() for v in space.schema.domain(dom).values)
            lines.append(f"- task.{var}: a {dom} ({values})")
        task_vars = "\n".join(lines)
    else:
        task_vars = "- none: every task of this space has the same objects"
    return {
        "task_space": space.name,
        "template": space.template,
        "task_vars": task_vars,
        "description": space.description or "",
        "goal": space.goal,
        "predicates": space.schema.describe(),
        "actions": ", ".join(f"{i}: {a}" for i, a in enumerate(space.actions)),
    }
