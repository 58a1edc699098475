"""The formula language: parser (text -> typed IR) and backends (JAX, plain Python)."""

from mrbt_jax.logic.ir import BOOL, FLOAT, INT, Formula, Type
from mrbt_jax.logic.jax_backend import compile_formula, compile_labeler
from mrbt_jax.logic.parser import FormulaError, parse_formula
from mrbt_jax.logic.py_backend import evaluate

__all__ = [
    "BOOL", "FLOAT", "INT", "Formula", "FormulaError", "Type",
    "compile_formula", "compile_labeler", "evaluate", "parse_formula",
]
