"""The compiled decoders against cantools itself (the reference): the same values and the same
range verdicts on random frames of every message of the station's DBC."""

import random

import pytest
from hil_devices.can_frames import Decoder, decode, load_dbc

from hil import profile

DB = load_dbc(profile.PROFILE_DIR / "gantry.dbc")


def out_of_range(message, values):
    for s in message.signals:
        v = values[s.name]
        if (s.minimum is not None and v < s.minimum) or (s.maximum is not None and v > s.maximum):
            return s.name
    return None


@pytest.mark.parametrize("message", DB.messages, ids=lambda m: m.name)
def test_the_compiled_decoder_gives_what_cantools_gives(message):
    decoder = Decoder(message)
    assert decoder.compiled  # every signal of this DBC is little-endian integer
    rng = random.Random(message.frame_id)
    for _ in range(3000):
        data = bytes(rng.randrange(256) for _ in range(message.length))
        reference = decode(message, data)
        values, problem = decoder.decode(bytearray(data))
        bad = out_of_range(message, reference)
        if bad is None:
            assert problem is None and values == reference
        else:
            assert problem is not None and f" {bad} " in problem
            assert f"frame 0x{message.frame_id:03X} {message.name}:" in problem


def test_a_signed_scaled_signal_round_trips_through_the_dbc():
    push = DB.get_message_by_name("EMULATOR_PUSH")
    values, problem = Decoder(push).decode(push.encode({"push_x": -12.3, "push_y": 60.0}))
    assert problem is None
    assert values == pytest.approx({"push_x": -12.3, "push_y": 60.0})
