"""Offline Z3 verification of MRBT specs: symbolic environment models, the paper's five logic
specifications, counterexamples and debug prompts, demonstration checks, CLI (`python -m verify.run`)."""

from verify.api import Report, VerifyConfig, load_report, verify_spec
from verify.properties import SPEC_NAMES, CheckResult

__all__ = ["CheckResult", "Report", "SPEC_NAMES", "VerifyConfig", "load_report", "verify_spec"]
