"""The paper's-stack MRBT: the template ticked in plain Python, formulas by `logic.evaluate`.

Same semantics as the compiled tick (mrbt_jax/tree/nodes.py, docs/reference.md "MRBT semantics"), written for the
template only, as the original's per-step Python tree is: the root Sequence visits subtask i's
Fallback; its condition MB(psi_i) is ticked (Failure <-> Success, +-0.5 on a switch); if it
succeeds the tick moves on to subtask i+1, otherwise the go-to leaf MB(phi_i) is ticked
(Running <-> Success, +-0.5) and, when it succeeds, the interaction leaf MB(bottom) (always
Running, pays nothing). The tick stops at the first Running subtree; the mask is that of the last
ticked leaf, all actions once every condition holds. Leaves not ticked keep their state (lazy).
Formulas are evaluated only when their leaf is ticked, one call each: `logic.evaluate` by default,
or any `evaluate(formula, preds, task) -> bool`, e.g. `z3_labels.Z3Labels` (the authors' Z3 check
per label).
"""

from __future__ import annotations

from mrbt_jax.logic import evaluate

SUCCESS, RUNNING, FAILURE = 0, 1, 2  # mrbt_jax.tree.Status values
SWITCH = 0.5


class PythonMRBT:
    def __init__(self, spec, evaluate=evaluate):
        self.evaluate = evaluate
        actions = tuple(spec.space.actions)
        self.formulas = spec.formulas()  # [(completion psi_i, proximity phi_i)]
        self.full_mask = (True,) * len(actions)
        self.masks = [(tuple(a in st.navigate_mask for a in actions), tuple(a in st.interact_mask for a in actions))
                      for st in spec.subtasks]
        self.k = len(self.formulas)
        self.init()

    def init(self):
        self.cond = [FAILURE] * self.k
        self.nav = [RUNNING] * self.k

    def reset(self, preds, task):
        """Init, then one tick on the initial state whose reward is discarded. Returns the mask."""
        self.init()
        return self.tick(preds, task)[1]

    def tick(self, preds, task):
        """One tick on the state's predicates -> (reward, mask tuple of bools)."""
        reward = 0.0
        for i, (psi, phi) in enumerate(self.formulas):
            done = bool(self.evaluate(psi, preds, task))
            if done and self.cond[i] != SUCCESS:
                reward += SWITCH
            elif not done and self.cond[i] == SUCCESS:
                reward -= SWITCH
            self.cond[i] = SUCCESS if done else FAILURE
            if done:
                continue  # the Fallback succeeds: the root Sequence ticks the next subtask
            near = bool(self.evaluate(phi, preds, task))
            if near and self.nav[i] != SUCCESS:
                reward += SWITCH
            elif not near and self.nav[i] == SUCCESS:
                reward -= SWITCH
            self.nav[i] = SUCCESS if near else RUNNING
            # near: the interaction leaf runs (always Running, no reward) and its mask applies
            return reward, self.masks[i][1] if near else self.masks[i][0]
        return reward, self.full_mask
