"""CLI: generate, verify and refine an MRBT spec with an LLM.

    python -m llm.generate config=lockedroom [llm.mode=live|record|replay] [key=value ...]

Modes:
  live    ask the configured OpenAI-compatible server; the transcript goes to <out>/transcript.json
  record  the same, and the transcript goes to llm.transcript (default llm/transcripts/<space>.json)
          so that it can be replayed offline
  replay  serve replies from llm.transcript; any request it does not hold is an error
Server settings: llm.base_url / MRBT_LLM_BASE_URL, llm.model / MRBT_LLM_MODEL, and the API key in
MRBT_LLM_API_KEY or OPENAI_API_KEY (or the variable named by llm.api_key_env).
Progress goes to stderr, one line per step; the output paths and the status go to stdout.
Exit status: 0 spec written (verified, or unverified with verify.enabled=false), 1 the loop
stopped with checks still failing, 2 configuration or client error.
"""

from __future__ import annotations

import pathlib
import sys

from llm.client import LLMConfigError, LLMError, OpenAIChatClient, resolve_server
from llm.config import ConfigError, load_config
from llm.output import write_outputs
from llm.pipeline import LoopSettings, Pipeline
from llm.prompts import PromptError, PromptSet
from llm.transcript import RecordingClient, ReplayClient
from llm.verifier import Z3Verifier
from mrbt_jax.cli import run

TRANSCRIPT_DIR = pathlib.Path(__file__).parent / "transcripts"


def _progress(stage: str, message: str) -> None:
    print(f"[{stage}] {message}", file=sys.stderr, flush=True)


def build(cfg: dict):
    """(task space, client, verifier, prompts, settings, transcript path, scripted) from a config."""
    import envs  # the project's task spaces

    try:
        space = envs.task_space(cfg["task_space"])
    except KeyError as e:
        raise ConfigError(str(e.args[0])) from None
    prompts = PromptSet.load(cfg["pipeline.prompt_version"])
    try:
        settings = LoopSettings(
            max_subtasks=cfg["pipeline.max_subtasks"], max_corrections=cfg["pipeline.max_corrections"],
            max_rounds=cfg["pipeline.max_rounds"], require_task_vars=cfg["pipeline.require_task_vars"],
            completion_checks=tuple(cfg["pipeline.completion_checks"]),
            proximity_checks=tuple(cfg["pipeline.proximity_checks"]), final_check=cfg["pipeline.final_check"],
            temperature=cfg["pipeline.temperature"], seed=cfg["pipeline.seed"],
            max_tokens=cfg["pipeline.max_tokens"], json_mode=cfg["pipeline.json_mode"],
            images=cfg["llm.images"], max_images=cfg["llm.max_images"])
    except ValueError as e:
        raise ConfigError(str(e)) from None
    out = pathlib.Path(cfg["out"] or f"results/llm/{space.name}")
    mode = cfg["llm.mode"]
    scripted = cfg["llm.scripted"]
    if mode == "replay":
        transcript = pathlib.Path(cfg["llm.transcript"] or TRANSCRIPT_DIR / f"{space.name}.json")
        if not transcript.is_file():
            raise ConfigError(f"llm.mode=replay: transcript {transcript} not found (the project ships "
                              f"{', '.join(p.name for p in sorted(TRANSCRIPT_DIR.glob('*.json'))) or 'none'}); "
                              "record one with llm.mode=record, or give llm.transcript=<path>")
        client = ReplayClient(transcript)
        scripted = scripted or client.scripted
    else:
        server = resolve_server(cfg["llm.base_url"], cfg["llm.model"], cfg["llm.api_key_env"])
        live = OpenAIChatClient(server, timeout_s=cfg["llm.timeout_s"], max_retries=cfg["llm.max_retries"],
                                backoff_s=cfg["llm.backoff_s"], log=lambda m: _progress("client", m))
        if mode == "record":
            transcript = pathlib.Path(cfg["llm.transcript"] or TRANSCRIPT_DIR / f"{space.name}.json")
        else:
            transcript = out / "transcript.json"
        client = RecordingClient(live, transcript, notes=f"llm.generate task_space={space.name} "
                                 f"prompts={prompts.version}", scripted=scripted)
    verifier = None
    if cfg["verify.enabled"]:
        try:
            verifier = Z3Verifier(cfg["verify.horizon"], cfg["verify.n_distinct"], float(cfg["verify.timeout_s"]),
                                  cfg["verify.inconclusive"], progress=lambda m: _progress("verify", m),
                                  distinct=cfg["verify.distinct"], induction=cfg["verify.induction"],
                                  symmetry=cfg["verify.symmetry"], seed=cfg["verify.seed"],
                                  images_dir=str(out / "pictures") if cfg["llm.images"] else None)
        except ValueError as e:
            raise ConfigError(f"verify settings: {e}") from None
        except ImportError as e:
            raise ConfigError(f"the verifier is not available ({e}); verify.enabled=false skips verification "
                              "(the spec is then written as unverified)") from None
    return space, client, verifier, prompts, settings, out, transcript, scripted


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        cfg = load_config(argv)
        space, client, verifier, prompts, settings, out, transcript, scripted = build(cfg)
    except (ConfigError, LLMConfigError, PromptError, LLMError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    _progress("start", f"task space {space.name}, mode {cfg['llm.mode']}, model {client.model or 'from transcript'}, "
              f"prompts {prompts.version}, verifier {verifier.describe() if verifier else 'off'}")
    result = Pipeline(space, client, verifier, prompts, settings, _progress).run()
    paths = write_outputs(result, out, str(transcript), live_llm=not scripted,
                          extra_notes=f"mode {cfg['llm.mode']}")
    print(f"status: {result.status} ({result.reason})")
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    if result.status == "error":
        print(f"error: {result.reason}", file=sys.stderr)
        return 2
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(run(main, doc=__doc__))
