"""The messages' msgspec types say exactly what their validators do (issue 16).

``decode`` lets msgspec decode first and the validators decide whatever msgspec refuses. That
is only sound if msgspec never accepts what the validators refuse, and gives the same values
when both accept: checked here on every message's sample, on hypothesis' mutations of its
fields and bytes, and on the cases msgspec alone gets wrong (a payload without ``"v"``).
"""

from __future__ import annotations

import msgpack
import msgspec
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.twin.protocol.test_wire import (
    FAST,
    MESSAGE_CLASSES,
    MSGPACK_VALUE,
    edit_bytes,
    mutate_field,
    sample,
)
from twin.protocol import message
from twin.protocol import wire as W

EXACT = tuple(c for c in MESSAGE_CLASSES if c.WIRE_EXACT)


def _by_msgspec(cls, payload: bytes):
    """msgspec's verdict alone: the message, or None if it refuses."""
    dec = message._msgspec_decoder(cls)
    try:
        return dec.decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None


def _by_validators(cls, payload: bytes):
    try:
        return cls.from_msgpack(payload)
    except W.WireError:
        return None


def _agree(cls, payload: bytes) -> None:
    fast = _by_msgspec(cls, payload)
    if fast is not None:
        slow = _by_validators(cls, payload)
        assert slow is not None, f"msgspec accepted what the validators refuse: {fast}"
        assert fast == slow and type(fast) is type(slow)
        assert [type(getattr(fast, f)) for f in cls.__struct_fields__] == [
            type(getattr(slow, f)) for f in cls.__struct_fields__
        ]


def test_the_hot_messages_have_exact_types():
    """The messages of every control step and the telemetry are decoded by msgspec."""
    assert {W.SenseFrame, W.Act, W.Peer, W.AgentState, W.Event} <= set(EXACT)
    # a record that lets unknown keys through has no exact msgspec form: validators only
    assert not W.WorldState.WIRE_EXACT and message._msgspec_decoder(W.WorldState) is None


@pytest.mark.parametrize("cls", EXACT, ids=lambda c: c.__name__)
def test_msgspec_decodes_every_valid_sample_as_the_validators_do(cls):
    payload = sample(cls).to_msgpack()
    fast = _by_msgspec(cls, payload)
    assert fast is not None, "a valid message missed the fast path"
    assert fast == sample(cls) == cls.from_msgpack(payload)
    assert msgspec.msgpack.encode(fast) == payload  # the same bytes as the senders' encoding


@pytest.mark.parametrize("cls", MESSAGE_CLASSES, ids=lambda c: c.__name__)
def test_msgspec_encodes_every_message_as_msgpack_does_its_map(cls):
    msg = sample(cls)
    assert msg.to_msgpack() == msgpack.packb(msg.to_dict(), use_bin_type=True)
    assert list(msgpack.unpackb(msg.to_msgpack())) == ["v", *cls.SCHEMA]  # the version first


def test_a_numpy_value_is_still_encoded():
    """msgspec refuses numpy scalars, which msgpack takes as the floats they are."""
    import numpy as np

    msg = sample(W.Act)
    msg.wheel_mps = [np.float64(0.1), 0.2]
    assert msg.to_msgpack() == msgpack.packb(msg.to_dict(), use_bin_type=True)
    assert W.decode(W.Act, msg.to_msgpack()).wheel_mps == [0.1, 0.2]


@pytest.mark.parametrize("cls", EXACT, ids=lambda c: c.__name__)
def test_a_payload_without_the_version_is_refused_though_msgspec_would_take_it(cls):
    d = sample(cls).to_dict()
    del d["v"]
    payload = msgpack.packb(d, use_bin_type=True)
    assert _by_msgspec(cls, payload) is not None  # (a tag msgspec does not require)
    with pytest.raises(W.WireError, match=r"\.v: unknown schema version None"):
        W.decode(cls, payload)


@pytest.mark.parametrize("cls", EXACT, ids=lambda c: c.__name__)
def test_the_version_anywhere_in_the_map_is_still_accepted(cls):
    d = sample(cls).to_dict()
    d["v"] = d.pop("v")  # last, as another encoder might put it
    assert W.decode(cls, msgpack.packb(d, use_bin_type=True)) == sample(cls)


@FAST
@given(data=st.data(), cls=st.sampled_from(EXACT))
def test_msgspec_and_the_validators_agree_on_mutated_fields(data, cls):
    _, d = mutate_field(data, cls)
    if data.draw(st.booleans(), label="extra field"):
        d[data.draw(st.text(max_size=8), label="key")] = data.draw(MSGPACK_VALUE, label="extra")
    _agree(cls, msgpack.packb(d, use_bin_type=True))


@FAST
@given(data=st.data(), cls=st.sampled_from(EXACT))
def test_msgspec_and_the_validators_agree_on_edited_bytes(data, cls):
    _agree(cls, edit_bytes(data, cls))
