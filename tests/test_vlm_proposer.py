"""The VLM route against a local server speaking the Gemini and OpenAI wire formats.

Recorded replies from the demo site: a good edit, an edit that paints over paths, garbage and
truncated JSON, a wrong image size, a timeout, 429 and 5xx. Each outcome (accepted, restored,
rejected, fallen back), the attempts and the records are checked.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Iterator

import numpy as np
import pytest

from greenscapes.layout import vlm
from greenscapes.layout.vlm import Candidate, VlmProposer, annotation_prompts, propose_many
from greenscapes.layout.vlm_config import ApiKey, Backend
from greenscapes.layout.vlm_gemini import GeminiClient
from greenscapes.layout.vlm_openai import OpenAIClient
from greenscapes.layout.vlm_retry import RetryPolicy
from greenscapes.layout.vlm_validate import decode_image, encode_png
from tests.vlm_replies import Recorded, recorded
from tests.vlm_server import Reply, VlmServer, gemini_error, openai_error

pytestmark = pytest.mark.vlm

KEY = "test-key-0123456789-SECRET"
TIMEOUT_S = 0.5
ATTEMPTS = 2


@pytest.fixture(scope="module")
def rec() -> Recorded:
    return recorded()


@pytest.fixture(scope="module")
def server() -> Iterator[VlmServer]:
    srv = VlmServer()
    with srv.running():
        yield srv


class Harness:
    """A proposer on the server, with its warnings and waits recorded."""

    def __init__(self, server: VlmServer, name: str, image_edit: bool = True) -> None:
        url = server.url if name == "gemini" else server.url + "/v1"
        backend = Backend(
            name, "image-model", "annotation-model", url, image_edit, TIMEOUT_S, ATTEMPTS, ApiKey(KEY)
        )
        client = GeminiClient(backend) if name == "gemini" else OpenAIClient(backend)
        self.warnings: list[str] = []
        self.waits_s: list[float] = []
        policy = RetryPolicy(attempts=ATTEMPTS, base_delay_s=0.05, max_delay_s=0.3)
        self.proposer = VlmProposer(client, policy, self.warnings.append, sleep=self.waits_s.append)

    def propose(self, rec: Recorded, seed: int = 0) -> Candidate:
        return self.proposer.propose(rec.inputs, seed)


def good_script(rec: Recorded) -> dict[str, list[Reply]]:
    return {
        "edit": [Reply(image_png=rec.good_png)],
        "boxes": [Reply(text=rec.boxes_json)],
        "dots": [Reply(text=rec.dots_json)],
        "viewpoints": [Reply(text=rec.viewpoints_json)],
    }


def assert_offline_fallback(c: Candidate, rec: Recorded, needle: str) -> None:
    assert c.record["backend"] == "offline" and c.record["requested_backend"] == "gemini"
    assert needle in c.record["fallback_reason"]
    assert np.array_equal(c.image, rec.offline.image) and len(c.instances) == len(rec.offline.instances)
    assert c.viewpoints is None and c.layer_counts == rec.offline.layer_counts


def test_good_edit_boxes_and_viewpoints(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    server.script(**good_script(rec))
    c = h.propose(rec, seed=5)
    assert server.kinds() == ["edit", "boxes", "viewpoints"] and not h.warnings and not h.waits_s
    edit_request = server.log[0]
    assert edit_request.path == "/v1beta/models/image-model:generateContent"
    assert edit_request.headers["x-goog-api-key"] == KEY
    assert server.log[1].path == "/v1beta/models/annotation-model:generateContent"
    body = json.loads(edit_request.body)
    parts = body["contents"][0]["parts"]
    sent_b64 = next(p for p in parts if "inlineData" in p)["inlineData"]["data"]
    sent = decode_image(base64.urlsafe_b64decode(sent_b64))[0]  # the SDK sends base64url
    assert np.array_equal(sent, rec.inputs.base)
    assert any(p.get("text") == rec.inputs.style.prompt for p in parts)
    assert body["generationConfig"]["seed"] == 5
    assert json.loads(server.log[1].body)["generationConfig"]["responseMimeType"] == "application/json"
    r = c.record
    assert r["backend"] == "gemini" and r["fallback_reason"] is None and r["instances_from"] == "boxes"
    assert r["edit"]["status"] == "accepted" and r["edit"]["attempts"] == 1
    assert r["edit"]["model"] == "image-model" and r["edit"]["prompt"] == rec.inputs.style.prompt
    assert r["edit"]["validation"]["changed_fraction"] == 0.0
    assert r["annotation"]["prompt"] == annotation_prompts()["boxes"] and r["annotation"]["dropped"] == 0
    assert np.array_equal(c.image, rec.offline.image)
    assert len(c.instances) == len(json.loads(rec.boxes_json))
    assert np.allclose(c.instances.uv_px, rec.offline.instances.uv_px, atol=1.5)
    assert c.viewpoints is not None and len(c.viewpoints) == 8
    assert r["viewpoints"]["dropped"] == rec.viewpoints_off_path
    assert KEY not in json.dumps(r)


def test_edit_over_paths_is_restored(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    server.script(**good_script(rec) | {"edit": [Reply(image_png=rec.small_path_edit_png)]})
    c = h.propose(rec)
    validation = c.record["edit"]["validation"]
    assert c.record["backend"] == "gemini"
    assert validation["changed_fraction"] == pytest.approx(rec.small_path_changed_fraction, rel=1e-3)
    assert np.array_equal(c.image, rec.offline.image)  # the paths are back


def test_edit_over_all_paths_is_rejected(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    server.script(**good_script(rec) | {"edit": [Reply(image_png=rec.paths_painted_png)]})
    c = h.propose(rec)
    assert_offline_fallback(c, rec, "outside the grass")
    assert server.kinds() == ["edit"] * ATTEMPTS and c.record["edit"]["attempts"] == ATTEMPTS
    assert h.waits_s == []  # an invalid reply is retried at once
    assert len(h.warnings) == 1 and "gemini" in h.warnings[0] and "offline engine" in h.warnings[0]


def test_wrong_image_size_is_rejected(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    server.script(**good_script(rec) | {"edit": [Reply(image_png=rec.wrong_size_png)]})
    assert_offline_fallback(h.propose(rec), rec, "the edited image is 511×502 px")


@pytest.mark.parametrize("text", ["this is not JSON at all", None], ids=["garbage", "truncated"])
def test_bad_annotation_json_falls_back_to_image_extraction(
    server: VlmServer, rec: Recorded, text: str | None
) -> None:
    h = Harness(server, "gemini")
    reply = text if text is not None else rec.boxes_json[: len(rec.boxes_json) // 2]
    server.script(**good_script(rec) | {"boxes": [Reply(text=reply)]})
    c = h.propose(rec)
    r = c.record
    assert r["backend"] == "gemini" and r["instances_from"] == "image"
    assert r["annotation"]["status"] == "failed" and r["annotation"]["attempts"] == ATTEMPTS
    assert all("not valid JSON" in e for e in r["annotation"]["errors"])
    assert len(c.instances) == len(rec.offline.instances)
    assert len(h.warnings) == 1 and "boxes annotation failed" in h.warnings[0]


def test_boxes_outside_the_image_are_dropped(server: VlmServer, rec: Recorded) -> None:
    boxes = json.loads(rec.boxes_json)
    boxes[0]["box_2d"] = [900, 900, 1100, 1100]
    h = Harness(server, "gemini")
    server.script(**good_script(rec) | {"boxes": [Reply(text=f"```json\n{json.dumps(boxes)}\n```")]})
    c = h.propose(rec)
    assert c.record["instances_from"] == "boxes" and c.record["annotation"]["dropped"] == 1
    assert len(c.instances) == len(boxes) - 1


def test_timeout_then_fallback(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    server.script(**good_script(rec) | {"edit": [Reply(image_png=rec.good_png, delay_s=TIMEOUT_S + 0.5)]})
    c = h.propose(rec)
    assert_offline_fallback(c, rec, "timed out")
    assert c.record["edit"]["attempts"] == ATTEMPTS and h.waits_s == [0.05]


def test_429_then_success_honours_retry_delay(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    limited = Reply(status=429, error=gemini_error(429, "RESOURCE_EXHAUSTED", "0.2s"))
    server.script(**good_script(rec) | {"edit": [limited, Reply(image_png=rec.good_png)]})
    c = h.propose(rec)
    assert c.record["backend"] == "gemini" and c.record["edit"]["attempts"] == 2
    assert c.record["edit"]["errors"] == ["HTTP 429 RESOURCE_EXHAUSTED"] and h.waits_s == [0.2]


def test_persistent_429_falls_back_and_caps_the_wait(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    limited = Reply(status=429, error=gemini_error(429, "RESOURCE_EXHAUSTED", "30s"))
    server.script(**good_script(rec) | {"edit": [limited]})
    assert_offline_fallback(h.propose(rec), rec, "HTTP 429")
    assert h.waits_s == [0.3]  # 30 s asked, capped


@pytest.mark.parametrize("status", [500, 503])
def test_5xx_then_success_and_persistent(server: VlmServer, rec: Recorded, status: int) -> None:
    h = Harness(server, "gemini")
    failing = Reply(status=status, error=gemini_error(status, "UNAVAILABLE"))
    server.script(**good_script(rec) | {"edit": [failing, Reply(image_png=rec.good_png)]})
    assert h.propose(rec).record["edit"]["attempts"] == 2
    server.script(**good_script(rec) | {"edit": [failing]})
    assert_offline_fallback(h.propose(rec), rec, f"HTTP {status}")


def test_permanent_error_is_not_retried(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    server.script(
        **good_script(rec) | {"edit": [Reply(status=400, error=gemini_error(400, "INVALID_ARGUMENT"))]}
    )
    c = h.propose(rec)
    assert_offline_fallback(c, rec, "HTTP 400")
    assert c.record["edit"]["attempts"] == 1 and server.kinds() == ["edit"]


def test_dot_variant_for_large_sites(
    server: VlmServer, rec: Recorded, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(vlm, "DOTS_ABOVE", 10)
    h = Harness(server, "gemini")
    server.script(**good_script(rec))
    c = h.propose(rec)
    assert server.kinds() == ["edit", "dots", "viewpoints"] and c.record["instances_from"] == "dots"
    assert np.allclose(c.instances.uv_px, rec.offline.instances.uv_px, atol=1.5)
    assert np.allclose(c.instances.radius_px, rec.offline.instances.radius_px, atol=1.5)


def test_too_few_viewpoints_use_the_path_network(server: VlmServer, rec: Recorded) -> None:
    points = json.loads(rec.viewpoints_json)
    h = Harness(server, "gemini")
    server.script(**good_script(rec) | {"viewpoints": [Reply(text=json.dumps(points[:2] + points[-1:]))]})
    c = h.propose(rec)
    assert c.viewpoints is None and c.record["viewpoints"]["status"] == "failed"
    assert "only 2 of 3 viewpoints" in c.record["viewpoints"]["errors"][0]


def test_k_proposals_are_separate_calls(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "gemini")
    server.script(**good_script(rec))
    found = propose_many(h.proposer, rec.inputs, 7, 2)
    assert [c.record["seed"] for c in found] == [7, 8] and server.kinds().count("edit") == 2


def test_openai_annotates_the_offline_image_without_image_edit(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "openai", image_edit=False)
    server.script(**good_script(rec))
    c = h.propose(rec)
    assert server.kinds() == ["boxes", "viewpoints"]
    request = server.log[0]
    assert request.path == "/v1/chat/completions" and request.headers["authorization"] == f"Bearer {KEY}"
    content = json.loads(request.body)["messages"][0]["content"]
    url = next(p["image_url"]["url"] for p in content if p["type"] == "image_url")
    assert url.startswith("data:image/png;base64,")
    assert np.array_equal(decode_image(base64.b64decode(url.split(",", 1)[1]))[0], rec.offline.image)
    r = c.record
    assert r["backend"] == "openai" and r["edit"]["backend"] == "offline" and r["instances_from"] == "boxes"
    assert c.layer_counts == rec.offline.layer_counts


def test_openai_image_edit_and_rate_limit(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "openai")
    limited = Reply(
        status=429, error=openai_error("slow down", "rate_limit_error"), headers={"retry-after": "0.1"}
    )
    server.script(**good_script(rec) | {"edit": [limited, Reply(image_png=rec.good_png)]})
    c = h.propose(rec)
    assert server.log[0].path == "/v1/images/edits" and h.waits_s == [0.1]
    assert c.record["backend"] == "openai" and c.record["edit"]["attempts"] == 2
    assert np.array_equal(c.image, rec.offline.image)


def test_openai_5xx_and_garbage(server: VlmServer, rec: Recorded) -> None:
    h = Harness(server, "openai")
    server.script(
        **good_script(rec)
        | {"edit": [Reply(status=502, error=openai_error("bad gateway", "server_error"))],
           "boxes": [Reply(text="{]")]}
    )  # fmt: skip
    c = h.propose(rec)
    assert c.record["backend"] == "offline" and "HTTP 502" in c.record["fallback_reason"]
    h = Harness(server, "openai", image_edit=False)
    c = h.propose(rec)
    assert c.record["instances_from"] == "image" and c.record["annotation"]["attempts"] == ATTEMPTS


def test_png_round_trip(rec: Recorded) -> None:
    assert np.array_equal(decode_image(encode_png(rec.offline.image))[0], rec.offline.image)
