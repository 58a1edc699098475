"""Counterexample pictures in the debug prompt (llm.images=true): the request a failed check sends
back carries the PNG as an image_url data URL; off by default."""

import base64

import imageio.v3 as iio
import numpy as np
import pytest
import yaml

from llm.client import ChatRequest, OpenAIChatClient, ServerSettings
from llm.config import ConfigError, load_config
from llm.pipeline import LoopSettings, Pipeline
from llm.prompts import PromptSet
from llm.verifier import CheckOutcome, Verification, Z3Verifier
from tests.llm.chat_server import ScriptedChatServer
from tests.llm.fakes import LOCKEDROOM, PSI1_WRONG, PassingVerifier, good_script

PROMPTS = PromptSet.load("v1")


class PictureVerifier(PassingVerifier):
    """The first check fails with a picture of its counterexample; every later one passes."""

    def __init__(self, png):
        super().__init__()
        self.png = str(png)

    def check(self, spec, checks):
        if self.calls:
            return super().check(spec, checks)
        self.calls.append((spec, checks))
        return Verification(False, (CheckOutcome("completion_correctness", 0, "fail", debug_prompt="psi_0 wrong (test)",
                                                 images=(self.png,)),))


@pytest.fixture
def png(tmp_path):
    path = tmp_path / "cx.png"
    iio.imwrite(path, np.arange(8 * 12 * 3, dtype=np.uint8).reshape(8, 12, 3))
    return path


def run_over_http(png, **settings):
    with ScriptedChatServer(good_script(psi1_first=PSI1_WRONG)) as server:
        client = OpenAIChatClient(ServerSettings(server.base_url, "k", "m"), timeout_s=5.0, max_retries=0)
        result = Pipeline(LOCKEDROOM, client, PictureVerifier(png), PROMPTS, LoopSettings(**settings)).run()
    assert result.status == "verified", result.reason
    return server.requests


def test_debug_request_carries_the_counterexample_png(png):
    bodies = run_over_http(png, images=True)
    # request 3 is the debug prompt after psi_1's failed check
    user = [m for m in bodies[2]["messages"] if m["role"] == "user"][-1]
    assert isinstance(user["content"], list)
    text, image = user["content"]
    assert text["type"] == "text" and "psi_0 wrong (test)" in text["text"]
    assert image["type"] == "image_url"
    prefix = "data:image/png;base64,"
    assert image["image_url"]["url"].startswith(prefix)
    assert base64.b64decode(image["image_url"]["url"][len(prefix):]) == png.read_bytes()
    # requests before the failure carry no image; the conversation keeps it afterwards
    assert all(isinstance(m["content"], str) for b in bodies[:2] for m in b["messages"])
    assert all(any(isinstance(m["content"], list) for m in b["messages"]) for b in bodies[2:])


def test_images_are_off_by_default(png):
    bodies = run_over_http(png)
    assert all(isinstance(m["content"], str) for b in bodies for m in b["messages"])
    assert "psi_0 wrong (test)" in [m for m in bodies[2]["messages"] if m["role"] == "user"][-1]["content"]


def test_a_request_with_images_round_trips_through_json(png):
    from llm.client import with_images

    req = ChatRequest((("system", "s"), ("user", with_images("look", [png]))))
    back = ChatRequest.from_json(req.to_json())
    assert back == req and back.key() == req.key() and back.last_user_message == "look"
    assert ChatRequest((("system", "s"), ("user", "look"))).key() != req.key()


def test_llm_images_must_be_a_boolean():
    with pytest.raises(ConfigError, match="llm.images"):
        load_config(["config=lockedroom", "llm.images=maybe"])
    assert load_config(["config=lockedroom", "llm.images=true"])["llm.images"] is True
    assert load_config(["config=lockedroom"])["llm.images"] is False


def test_z3_verifier_names_the_pictures_it_draws(tmp_path):
    spec = yaml.safe_load(open("experiments/specs/doorkey.yaml"))
    spec["subtasks"][2]["proximity"] = "False"  # psi_2 turns true without phi_2: a 25-step witness
    v = Z3Verifier(timeout_s=60, images_dir=str(tmp_path / "pics"))
    (o,) = v.check(spec, [("proximity_correctness", 2)]).outcomes
    assert o.verdict == "fail" and len(o.images) == 1
    img = iio.imread(o.images[0])
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 1000  # a strip of frames
    (p,) = Z3Verifier(timeout_s=60).check(spec, [("proximity_correctness", 2)]).outcomes
    assert p.images == ()
