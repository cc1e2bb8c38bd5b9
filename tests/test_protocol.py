"""The protocol module: one schema, documented completely, strict at the boundary."""

from pathlib import Path

import pytest
from pydantic import ValidationError

from mss_client import protocol as p
from mss_client import protocol_doc


def test_docs_protocol_md_is_generated_from_the_code():
    page = (Path(__file__).parent.parent / "docs" / "protocol.md").read_text()
    assert page == protocol_doc.render(), "regenerate: python -m mss_client.protocol_doc > docs/protocol.md"


def test_every_request_and_reply_is_documented():
    # AnyRequest is Annotated[Union[...], discriminator]: its first argument is the Union.
    assert set(p.AnyRequest.__args__[0].__args__) == set(protocol_doc.REQUESTS)
    assert set(p.AnyReply.__args__[0].__args__) == set(protocol_doc.REPLIES)
    page = protocol_doc.render()
    for model in protocol_doc.REQUESTS + protocol_doc.REPLIES:
        assert f"`{model.model_fields['type'].default}` ({model.__name__})" in page
        for field in model.model_fields:
            assert f"| `{field}` |" in page


def test_unknown_fields_and_kinds_are_rejected():
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        p.REQUEST_ADAPTER.validate_python({"id": 1, "type": "hello", "colour": "red"})
    with pytest.raises(ValidationError, match="does not match any of the expected tags"):
        p.REQUEST_ADAPTER.validate_python({"id": 1, "type": "fly"})


def test_requests_and_replies_round_trip_through_json():
    req = p.CreateCamera(id=3, camera=p.CameraSpec(name="a", type="ptz", passes=["rgb", "depth"]))
    assert p.REQUEST_ADAPTER.validate_json(req.model_dump_json()) == req
    rep = p.ErrorReply(id=3, code="name_taken", message="x")
    assert p.REPLY_ADAPTER.validate_json(rep.model_dump_json()) == rep


def test_topics_do_not_prefix_each_other():
    assert not p.frame_topic("ab").startswith(p.frame_topic("a"))
