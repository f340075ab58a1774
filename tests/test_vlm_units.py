"""VLM backend settings, retries and reply validation, without a server."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from greenscapes.errors import ConfigError
from greenscapes.layout.vlm_config import ApiKey, VlmSettings, check_reachable, resolve_backend
from greenscapes.layout.vlm_retry import (
    PassFailedError,
    PassLog,
    PermanentError,
    ReplyError,
    RetryPolicy,
    TransientError,
    run_pass,
)
from greenscapes.layout.vlm_validate import (
    EditLimits,
    ViewpointRules,
    boxes_from_reply,
    check_edit,
    encode_png,
    parse_json,
    viewpoints_from_reply,
)
from greenscapes.site.raster import PALETTE_RGB
from tests.vlm_replies import Recorded, recorded
from tests.vlm_server import VlmServer

pytestmark = pytest.mark.vlm
NOWHERE = {"GREENSCAPES_VLM_CONFIG": "", "XDG_CONFIG_HOME": "/nonexistent-greenscapes-test"}


def test_api_key_hides_itself() -> None:
    key = ApiKey("abc-SECRET")
    assert "SECRET" not in repr(key) and "SECRET" not in str(key) and "SECRET" not in f"{key}"
    assert key.reveal() == "abc-SECRET"


def test_key_from_env_then_config_file(tmp_path: Path) -> None:
    config = tmp_path / "vlm.toml"
    config.write_text('timeout_s = 5\n[gemini]\napi_key = "from-file"\nimage_model = "m-file"\n')
    settings = VlmSettings(backend="gemini", config_file=config)
    from_file = resolve_backend(settings, NOWHERE)
    assert from_file is not None and from_file.key.reveal() == "from-file"
    assert from_file.image_model == "m-file" and from_file.timeout_s == 5.0 and from_file.attempts == 3
    from_env = resolve_backend(settings, NOWHERE | {"GEMINI_API_KEY": "from-env"})
    assert from_env is not None and from_env.key.reveal() == "from-env"
    given = resolve_backend(VlmSettings(backend="gemini", image_model="m-cli", config_file=config), NOWHERE)
    assert given is not None and given.image_model == "m-cli"
    assert "from-file" not in json.dumps(from_file.describe())


def test_offline_and_errors(tmp_path: Path) -> None:
    assert resolve_backend(VlmSettings(), NOWHERE) is None
    with pytest.raises(ConfigError, match="GEMINI_API_KEY"):
        resolve_backend(VlmSettings(backend="gemini"), NOWHERE)
    with pytest.raises(ConfigError, match="not found"):
        resolve_backend(VlmSettings(backend="gemini", config_file=tmp_path / "missing.toml"), NOWHERE)
    bad = tmp_path / "bad.toml"
    bad.write_text("[gemini\n")
    with pytest.raises(ConfigError, match="cannot read the VLM config"):
        resolve_backend(VlmSettings(backend="gemini", config_file=bad), NOWHERE)
    with pytest.raises(ConfigError, match="without --base-url needs an API key: set OPENAI_API_KEY"):
        resolve_backend(VlmSettings(backend="openai"), NOWHERE)
    with pytest.raises(ConfigError, match="attempts"):
        resolve_backend(VlmSettings(backend="openai", attempts=0), NOWHERE)


def test_missing_extra_names_the_pip_command(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "google.genai", None)
    with pytest.raises(ConfigError, match=r"pip install 'greenscapes\[vlm\]'"):
        resolve_backend(VlmSettings(backend="gemini"), NOWHERE | {"GEMINI_API_KEY": "k"})


def test_reachability() -> None:
    server = VlmServer()
    with server.running():
        check_reachable(server.url + "/v1")
    with pytest.raises(ConfigError, match="unreachable"):
        check_reachable(server.url + "/v1")  # closed now
    with pytest.raises(ConfigError, match="expected http"):
        check_reachable("localhost:8000")


def test_retry_policy_delays() -> None:
    policy = RetryPolicy(attempts=4, base_delay_s=1.0, max_delay_s=3.0)
    assert [policy.delay_s(n, None) for n in (1, 2, 3)] == [1.0, 2.0, 3.0]
    assert policy.delay_s(1, 0.5) == 0.5 and policy.delay_s(1, 60.0) == 3.0


def test_run_pass_counts_and_stops() -> None:
    waits: list[float] = []
    replies: list[Exception | str] = [TransientError("HTTP 503"), ReplyError("bad JSON"), "ok"]

    def attempt() -> str:
        item = replies.pop(0)
        if isinstance(item, Exception):
            raise item
        return item

    log = PassLog()
    assert run_pass(attempt, RetryPolicy(attempts=3, base_delay_s=0.1), log, waits.append) == "ok"
    assert log.attempts == 3 and log.errors == ["HTTP 503", "bad JSON"] and waits == [0.1]

    def refuse() -> str:
        raise PermanentError("HTTP 401")

    log = PassLog()
    with pytest.raises(PassFailedError, match=r"HTTP 401 \(after 1 attempt\)"):
        run_pass(refuse, RetryPolicy(attempts=3), log, waits.append)
    assert log.attempts == 1


def test_parse_json() -> None:
    assert parse_json('```json\n[{"a": 1}]\n```') == [{"a": 1}]
    for text in ("", "nope", '[{"box_2d": [1, 2'):
        with pytest.raises(ReplyError):
            parse_json(text)


@pytest.fixture(scope="module")
def rec() -> Recorded:
    return recorded()


def test_box_schema(rec: Recorded) -> None:
    shape = rec.inputs.masks.grid.shape
    boxes = json.loads(rec.boxes_json)
    found, counts = boxes_from_reply({"boxes": boxes}, shape)
    assert len(found) == len(boxes) and counts == {"returned": len(boxes), "dropped": 0}
    broken = [{"box_2d": [1, 2, 3]}, {"label": "oak"}, *boxes[:3]]
    with pytest.raises(ReplyError, match="2 of 5 boxes are invalid"):
        boxes_from_reply(broken, shape)
    with pytest.raises(ReplyError, match="expected a JSON list"):
        boxes_from_reply("boxes", shape)


def test_edit_validation(rec: Recorded) -> None:
    base, editable = rec.inputs.base, rec.inputs.masks.editable
    rgba = np.dstack([rec.offline.image, np.full(base.shape[:2], 255, np.uint8)])
    ok = check_edit(encode_png(rgba), base, editable, EditLimits())
    assert ok.mode == "RGBA" and np.array_equal(ok.image, rec.offline.image) and ok.canopy_fraction > 0
    rng = np.random.default_rng(0)
    noisy = rng.integers(0, 256, (64, 3), dtype=np.uint8)[rng.integers(0, 64, base.shape[:2])]  # a render
    with pytest.raises(ReplyError, match="off the palette"):
        check_edit(encode_png(noisy), base, editable, EditLimits())
    with pytest.raises(ReplyError, match="no vegetation"):
        check_edit(encode_png(base), base, editable, EditLimits())
    with pytest.raises(ReplyError, match="does not decode"):
        check_edit(b"\x89PNG garbage", base, editable, EditLimits())
    shaded = rec.offline.image.astype(np.int16) + 6  # a little shading stays within ΔE 20
    tinted = check_edit(encode_png(np.clip(shaded, 0, 255).astype(np.uint8)), base, editable, EditLimits())
    assert tinted.changed_fraction == 0.0 and np.array_equal(tinted.image, rec.offline.image)
    assert set(map(tuple, tinted.image.reshape(-1, 3))) <= set(PALETTE_RGB.values())


def test_viewpoint_snapping(rec: Recorded) -> None:
    masks = rec.inputs.masks
    rows, cols = masks.grid.shape
    distance_m = distance_transform_edt(~masks.paths) * masks.grid.resolution_m
    off = np.argwhere((distance_m > 1.0) & (distance_m < 2.0))[0]  # just off a path, within 3 m
    points = [{"point": [1000 * (off[0] + 0.5) / rows, 1000 * (off[1] + 0.5) / cols], "azimuth_deg": 370}] * 4
    views, counts = viewpoints_from_reply(points, masks, ViewpointRules())
    assert counts == {"returned": 4, "snapped": 4, "dropped": 0}
    assert np.allclose(views.azimuth_deg, 10.0)
    u, v = masks.grid.world_to_pixel(views.xy_m)[0]
    assert masks.paths[int(v), int(u)]
