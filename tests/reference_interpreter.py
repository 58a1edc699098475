"""Plain-Python reference interpreter of the MRBT tick (tests only).

A literal reading of the node semantics in mrbt_jax/tree/nodes.py: recursive ticking, explicit
halting of skipped children, lazy leaf updates. Independent of the compiled JAX tick.
"""

from __future__ import annotations

from mrbt_jax.tree.nodes import Fallback, Leaf, Sequence, Status


class ReferenceMRBT:
    def __init__(self, tree, actions):
        self.tree = tree
        self.actions = tuple(actions)
        self.state: dict[tuple, Status] = {}
        self.memory: dict[tuple, int] = {}
        self._init(tree, ())

    def _init(self, node, path):
        if isinstance(node, Leaf):
            self.state[path] = node.machine.init
        else:
            if node.memory:
                self.memory[path] = 0
            for j, c in enumerate(node.children):
                self._init(c, path + (j,))

    def leaf_states(self) -> list[Status]:
        return [self.state[p] for p in sorted(self.state)]  # paths sort in depth-first order

    def _halt(self, node, path):
        if isinstance(node, Leaf):
            return  # halting never changes an MBRM's state
        if node.memory:
            self.memory[path] = 0
        for j, c in enumerate(node.children):
            self._halt(c, path + (j,))

    def tick(self, truth):
        """truth(formula_text_or_None) -> bool. Returns (reward, mask as tuple of bools, ticked paths)."""
        self._reward = 0.0
        self._ticked: list[tuple] = []
        self._last: Leaf | None = None
        self._tick(self.tree, (), truth)
        mask = self._last.mask
        allowed = tuple(True for _ in self.actions) if mask is None else tuple(a in mask for a in self.actions)
        return self._reward, allowed, list(self._ticked)

    def _tick(self, node, path, truth) -> Status:
        if isinstance(node, Leaf):
            lab = int(bool(truth(node.formula))) if node.formula is not None else 0
            old = self.state[path]
            new = node.machine.next_state[old][lab]
            self._reward += node.machine.reward[old][lab]
            self.state[path] = Status(new)
            self._ticked.append(path)
            self._last = node
            return Status(new)
        passes = Status.SUCCESS if isinstance(node, Sequence) else Status.FAILURE
        assert isinstance(node, (Sequence, Fallback))
        start = self.memory[path] if node.memory else 0
        result, ran, j = passes, set(), start
        for j in range(start, len(node.children)):
            s = self._tick(node.children[j], path + (j,), truth)
            ran.add(j)
            if s != passes:
                result = s
                break
        if node.memory:
            self.memory[path] = j if result == Status.RUNNING else 0
        for i, c in enumerate(node.children):
            if i not in ran:
                self._halt(c, path + (i,))
        return result
