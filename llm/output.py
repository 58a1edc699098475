"""Files a pipeline run leaves: the spec with provenance, the verification and pipeline reports.

    <out>/spec.yaml               the spec (`mrbt_jax.spec` format), only when the run succeeded;
                                  provenance.source = generated (hand-written when the replies
                                  were scripted by people), the answering model(s), the date, the
                                  transcript path and the verification report path
    <out>/draft.yaml              what the model had proposed, when the run failed (not loadable
                                  as a spec when incomplete; kept for inspection)
    <out>/verification.json       the verifier's report of the full-spec check (when one ran)
    <out>/pipeline_report.json    status, rounds, corrections, every verdict, what still fails
"""

from __future__ import annotations

import json
import pathlib

import yaml

from llm.pipeline import PipelineResult
from mrbt_jax.spec import load_spec, save_spec


def display_path(path: str | pathlib.Path | None) -> str | None:
    """A path relative to the working directory when it lies below it (portable provenance)."""
    if path is None:
        return None
    p = pathlib.Path(path).resolve()
    try:
        return str(p.relative_to(pathlib.Path.cwd().resolve()))
    except ValueError:
        return str(p)


def write_outputs(result: PipelineResult, out_dir: str | pathlib.Path, transcript: str | None,
                  live_llm: bool, extra_notes: str = "") -> dict[str, str]:
    """Write the run's files; returns {kind: path}. `live_llm`: the replies came from a model
    (live, recorded or a replay of such a recording), never from a hand-written script."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, str] = {}

    report_path = None
    if result.final_verification is not None:
        report_path = out / "verification.json"
        body = result.final_verification.report or result.final_verification.to_json()
        report_path.write_text(json.dumps(body, indent=1, default=str) + "\n")
        paths["verification"] = str(report_path)

    (out / "pipeline_report.json").write_text(json.dumps(result.report(), indent=1, default=str) + "\n")
    paths["report"] = str(out / "pipeline_report.json")

    notes = (f"llm.generate, prompts {result.prompt_version}; status {result.status} ({result.reason}); "
             f"{result.requests} requests, {result.corrections} correction(s), "
             f"{result.report()['refinement_rounds']} refinement round(s); verifier: {result.verifier or 'none'}")
    if not live_llm:
        notes += "; replies written by hand (scripted server or transcript), not by an LLM"
    if extra_notes:
        notes += "; " + extra_notes
    provenance = {
        # replies scripted by people make a hand-written spec, whatever pipeline carried them
        "source": "generated" if live_llm else "hand-written",
        "model": ", ".join(result.models) or "unknown",
        "date": result.date,
        "transcript": display_path(transcript),
        "verification_report": display_path(report_path),
        "notes": notes,
    }
    complete = result.subtasks and all(s.complete for s in result.subtasks)
    if result.ok and complete:
        spec = load_spec(result.spec_dict(provenance))  # validates before anything is written
        paths["spec"] = str(save_spec(spec, out / "spec.yaml"))
    else:
        draft = out / "draft.yaml"
        draft.write_text(yaml.safe_dump(result.spec_dict(provenance), sort_keys=False, width=1000))
        paths["draft"] = str(draft)
    return paths
