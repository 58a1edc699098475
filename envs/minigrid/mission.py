"""Missions as fixed-length sequences of word ids, one vocabulary per task space.

The template's words (placeholders excluded), the six colour names and "," form the vocabulary;
id 0 is padding and never produced. Every placeholder is one colour word, so the token length is
fixed per task space and a mission is the template's tokens with colour ids at the slots.
"""

from __future__ import annotations

import re

import jax.numpy as jnp
import numpy as np

from envs.minigrid.schema import COLORS
from mrbt_jax.schema import TaskSpace

_TOKEN = re.compile(r"\{\w+\}|[a-z]+|,")


def tokenize(text: str) -> list[str]:
    toks = _TOKEN.findall(text.lower())
    if "".join(toks) != re.sub(r"\s+", "", text.lower()):
        raise ValueError(f"mission text {text!r} has characters outside words, placeholders and ','")
    return toks


class MissionCodec:
    def __init__(self, task_space: TaskSpace):
        self.task_space = task_space
        self.template_tokens = tokenize(task_space.template)
        self.var_names = tuple(task_space.task_vars)
        words = {t for t in self.template_tokens if not t.startswith("{")}
        self.vocab = ("<pad>",) + tuple(sorted(words | set(COLORS)))
        self._ids = {w: i for i, w in enumerate(self.vocab)}
        self.length = len(self.template_tokens)
        base, slots, slot_vars = [], [], []
        for i, t in enumerate(self.template_tokens):
            if t.startswith("{"):
                name = t[1:-1]
                if name not in self.var_names:
                    raise ValueError(f"template placeholder {t} is not a task variable of {task_space.name}")
                slots.append(i)
                slot_vars.append(self.var_names.index(name))
                base.append(0)
            else:
                base.append(self._ids[t])
        self._base = np.array(base, np.int32)
        self._slots = np.array(slots, np.int32)
        self._slot_vars = np.array(slot_vars, np.int32)
        self._color_ids = np.array([self._ids[c] for c in COLORS], np.int32)
        # per position: whether it is a slot, and which task variable fills it (0 elsewhere)
        self._is_slot = np.zeros(len(base), bool)
        self._is_slot[self._slots] = True
        self._position_var = np.zeros(len(base), np.int32)
        self._position_var[self._slots] = self._slot_vars

    def encode_vars(self, task_vars):
        """Jittable: int32[V] colour indices -> int32[L] word ids."""
        base = jnp.asarray(self._base)
        if len(self._slots) == 0:
            return base
        # a gather and a select, which fuse (a scatter into base would be a kernel of its own)
        words = jnp.asarray(self._color_ids)[jnp.asarray(task_vars)[jnp.asarray(self._position_var)]]
        return jnp.where(jnp.asarray(self._is_slot), words, base)

    def parse_vars(self, text: str) -> np.ndarray:
        """Mission text (as minigrid writes it) -> int32[V] task variables; raises on mismatch."""
        toks = tokenize(text)
        if len(toks) != self.length:
            raise ValueError(f"mission {text!r} does not fit template {self.task_space.template!r}")
        out = np.full(len(self.var_names), -1, np.int32)
        for t, want in zip(toks, self.template_tokens):
            if want.startswith("{"):
                if t not in COLORS:
                    raise ValueError(f"mission {text!r}: {t!r} at {want} is not a colour")
                k = self.var_names.index(want[1:-1])
                if out[k] >= 0 and out[k] != COLORS.index(t):
                    raise ValueError(f"mission {text!r}: {want} takes two values")
                out[k] = COLORS.index(t)
            elif t != want:
                raise ValueError(f"mission {text!r} does not fit template {self.task_space.template!r}")
        return out

    def encode_text(self, text: str) -> np.ndarray:
        return np.asarray(self.encode_vars(self.parse_vars(text)))

    def decode(self, tokens) -> str:
        words = [self.vocab[int(i)] for i in np.asarray(tokens) if int(i) != 0]
        return " ".join(words).replace(" ,", ",")
