"""The wire protocol: keys, message validation, the codec and its signatures."""

from __future__ import annotations

import dataclasses
import json

import pytest

from rampnet.common.errors import ConfigError, ProtocolError
from rampnet.common.wire.protocol import (
    SCHEMA_VERSION,
    Applied,
    BoundaryPrediction,
    Codec,
    CoordinatorStatus,
    EndOfRun,
    Keys,
    Layout,
    NetworkState,
    Plan,
    RampMeasurement,
    key_chunk,
    load_key,
)

KEY = bytes(range(32))


def measurement(**changes) -> RampMeasurement:
    values = dict(k=3, t_s=840.0, sender="bridge", meter="CA-134E OR #1", occupancy_pct=17.5,
                  flow_veh_h=5400.0, queue_veh=12.0, rate_veh_h=900.0,
                  activation_occupancy_pct=29.4, activation_flow_veh_h=5400.0)  # fmt: skip
    values.update(changes)
    return RampMeasurement(**values)


def plan(**changes) -> Plan:
    values = dict(k=3, t_s=840.0, sender="coordinator", incarnation="3f9a", seq=10, status="ok",
                  meter_ids=("M1", "M2"), rates_veh_h=(600.0, 1200.0), detail="solved",
                  sources=("hero-master", "hero-slave"))  # fmt: skip
    values.update(changes)
    return Plan(**values)


MESSAGES = [
    measurement(),
    NetworkState(k=-1, t_s=120.0, sender="bridge", occupancy_pct=(1.0, 99.5),
                 flow_veh_h=(0.0, 7000.0), speed_m_s=(None, 12.5), queue_veh=(0.0,),
                 rate_veh_h=(1800.0,),
                 backlog_veh=(3.0,), served_veh_h=(1650.0,)),
    plan(),
    plan(status="no_plan", rates_veh_h=(), detail="collecting", sources=()),
    Applied(k=3, t_s=840.0, sender="agent:M1", meter="M1", rate_veh_h=650.5, source="mpc",
            note="", plan_wait_s=0.004),
    EndOfRun(k=0, t_s=0.0, sender="bridge", reason="completed"),
    Layout(k=-2, t_s=0.0, sender="bridge", scenario="corridor:2", scenario_file="/s.toml",
           station_ids=("S1", "S2"), target_occupancy_pct=(15.0, 18.0), meter_ids=("M1",),
           meter_stations=("S2",), storage_veh=(40.0,), interval_s=120.0, first_k=-2, steps=8),
    CoordinatorStatus(k=3, t_s=840.0, sender="coordinator", incarnation="3f9a",
                      phase="controlling", planner="mpc", model_version=2, refits_accepted=2,
                      refits_rejected=1, note="step 3: candidate accepted"),
    BoundaryPrediction(k=3, t_s=840.0, sender="district:D1", district="D1", iteration=2,
                       station_ids=("S3", "S4"),
                       occupancy_pct=((12.0, 30.5), (13.0, 29.0), (14.5, 27.0)),
                       meter_ids=("M4",), input_veh_h=((900.0,), (850.5,))),
]  # fmt: skip


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: m.TYPE)
@pytest.mark.parametrize("key", [None, KEY], ids=["unsigned", "signed"])
def test_every_message_round_trips(message, key) -> None:
    codec = Codec(key)
    payload = codec.encode(message)
    assert codec.decode(payload) == message
    assert codec.decode(payload, type(message)) == message


def test_meter_ids_become_safe_key_chunks() -> None:
    keys = Keys("rampnet/site-a")
    assert keys.measurement("CA-134E OR #1") == "rampnet/site-a/measurement/CA-134E~20OR~20~231"
    assert keys.applied("M1") == "rampnet/site-a/applied/M1"
    assert keys.alive("agent", "a/b*") == "rampnet/site-a/alive/agent/a~2fb~2a"
    assert keys.parse_alive("rampnet/site-a/alive/coordinator/main") == ("coordinator", "main")
    assert keys.parse_alive("rampnet/other/alive/coordinator/main") is None
    assert key_chunk("x") != key_chunk("~78")  # escaping is not ambiguous for ordinary ids
    for bad in ("", "a//b", "a/*", "has space"):
        with pytest.raises(ConfigError, match="prefix"):
            Keys(bad)
    with pytest.raises(ConfigError, match="unknown role"):
        keys.alive("rogue", "x")


def _raw(doc: dict) -> bytes:
    return json.dumps(doc).encode()


def _doc(message) -> dict:
    return json.loads(Codec().encode(message))


@pytest.mark.parametrize(
    ("change", "reason", "match"),
    [
        ({"occupancy_pct": -1.0}, "value", "occupancy_pct"),
        ({"occupancy_pct": 100.5}, "value", "occupancy_pct"),
        ({"flow_veh_h": 1e9}, "value", "flow_veh_h"),
        ({"queue_veh": -3}, "value", "queue_veh"),
        ({"rate_veh_h": 0.0}, "value", "positive rate"),
        ({"k": 1.5}, "type", "'k'"),
        ({"k": True}, "type", "'k'"),
        ({"meter": 7}, "type", "'meter'"),
        ({"meter": ""}, "value", "empty"),
        ({"occupancy_pct": "12"}, "type", "not a number"),
        ({"v": SCHEMA_VERSION + 1}, "schema", "schema version"),
        ({"type": "launch_missiles"}, "type", "unknown message type"),
        ({"extra": 1}, "malformed", "unknown \\['extra'\\]"),
    ],
)
def test_bad_fields_are_rejected_with_a_reason(change, reason, match) -> None:
    doc = {**_doc(measurement()), **change}
    with pytest.raises(ProtocolError, match=match) as info:
        Codec().decode(_raw(doc))
    assert info.value.reason == reason


def test_missing_fields_nan_and_garbage_are_rejected() -> None:
    doc = _doc(measurement())
    del doc["queue_veh"]
    with pytest.raises(ProtocolError, match="missing \\['queue_veh'\\]"):
        Codec().decode(_raw(doc))
    nan = Codec().encode(measurement()).replace(b'"occupancy_pct":17.5', b'"occupancy_pct":NaN')
    with pytest.raises(ProtocolError, match="NaN") as info:
        Codec().decode(nan)
    assert info.value.reason == "value"
    for garbage in (b"", b"\x00\xff", b"[1,2]", b"{not json", b"x" * 70, "text"):
        with pytest.raises(ProtocolError):
            Codec().decode(garbage)  # type: ignore[arg-type]
    with pytest.raises(ProtocolError, match="expected 'plan'") as info:
        Codec().decode(Codec().encode(measurement()), Plan)
    assert info.value.reason == "type"


def test_a_measurement_carries_its_zones_readings_and_is_refused_without_them() -> None:
    """Schema 5: the zone's activation readings are part of the exact field set."""
    assert SCHEMA_VERSION == 5
    m = measurement()
    assert (m.activation_occupancy_pct, m.activation_flow_veh_h) == (29.4, 5400.0)
    for name in ("activation_occupancy_pct", "activation_flow_veh_h"):
        doc = _doc(m)
        del doc[name]
        with pytest.raises(ProtocolError, match=f"missing \\['{name}'\\]") as info:
            Codec().decode(_raw(doc))
        assert info.value.reason == "malformed"
    old = {k: v for k, v in _doc(m).items() if not k.startswith("activation_")}
    with pytest.raises(ProtocolError, match="schema version 4, expected 5") as info:
        Codec().decode(_raw({**old, "v": 4}))  # a bridge of the last schema
    assert info.value.reason == "schema"
    for change, match in [
        ({"activation_occupancy_pct": 100.5}, "activation_occupancy_pct"),
        ({"activation_flow_veh_h": -1.0}, "activation_flow_veh_h"),
        ({"activation_occupancy_pct": 17.0}, "below occupancy_pct = 17.5"),
        ({"activation_flow_veh_h": 5399.0}, "below flow_veh_h = 5400.0"),
    ]:
        with pytest.raises(ProtocolError, match=match) as info:
            Codec().decode(_raw({**_doc(m), **change}))
        assert info.value.reason == "value"
        with pytest.raises(ProtocolError, match=match):
            measurement(**change)


def test_constructing_a_message_validates_it() -> None:
    with pytest.raises(ProtocolError, match="occupancy_pct"):
        measurement(occupancy_pct=float("nan"))
    with pytest.raises(ProtocolError, match="must have 2 entries"):
        plan(rates_veh_h=(600.0,))
    with pytest.raises(ProtocolError, match="'sources' .* must have 2 entries"):
        plan(sources=("mpc",))
    with pytest.raises(ProtocolError, match="'sources\\[0\\]' = 'hold' is not one of"):
        plan(sources=("hold", "mpc"))  # a miss is the bridge's, never a plan's
    with pytest.raises(ProtocolError, match="must have 0 entries"):
        plan(status="no_plan")
    with pytest.raises(ProtocolError, match="'sources' .* must have 0 entries"):
        plan(status="no_plan", rates_veh_h=())
    with pytest.raises(ProtocolError, match="names a meter twice"):
        plan(meter_ids=("M1", "M1"))
    with pytest.raises(ProtocolError, match="not one of"):
        plan(status="maybe")
    with pytest.raises(ProtocolError, match="seq"):
        plan(seq=-1)
    assert plan().rate_for("M2") == 1200.0
    assert plan().rate_for("M3") is None
    assert plan().source_for("M2") == "hero-slave" and plan().source_for("M3") is None


def test_signatures_keep_out_unsigned_forged_and_tampered_messages() -> None:
    signed = Codec(KEY)
    payload = signed.encode(plan())
    with pytest.raises(ProtocolError, match="unsigned") as info:
        signed.decode(Codec().encode(plan()))
    assert info.value.reason == "signature"
    with pytest.raises(ProtocolError, match="wrong signature"):
        signed.decode(Codec(bytes(32)).encode(plan()))
    tampered = payload.replace(b"600.0", b"1800.0")
    assert tampered != payload
    with pytest.raises(ProtocolError, match="wrong signature"):
        signed.decode(tampered)
    # A receiver without the key still reads signed messages (it just cannot check them).
    assert Codec().decode(payload) == plan()


def test_load_key(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv("RAMPNET_KEY", raising=False)
    assert load_key() is None
    monkeypatch.setenv("RAMPNET_KEY", KEY.hex())
    assert load_key() == KEY
    monkeypatch.setenv("RAMPNET_KEY", "zz")
    with pytest.raises(ConfigError, match="hex"):
        load_key()
    path = tmp_path / "key"
    path.write_text(KEY.hex() + "\n")
    assert load_key(path) == KEY
    path.write_bytes(b"short")
    with pytest.raises(ConfigError, match="at least 16 bytes"):
        load_key(path)
    with pytest.raises(ConfigError, match="deployment key file .*absent"):
        load_key(tmp_path / "absent")


def test_every_message_class_has_its_wire_type() -> None:
    from rampnet.common.wire.protocol import MESSAGE_TYPES

    classes = (RampMeasurement, NetworkState, Plan, Applied, EndOfRun, Layout, CoordinatorStatus,
               BoundaryPrediction)  # fmt: skip
    assert sorted(cls.TYPE for cls in classes) == sorted(MESSAGE_TYPES)


def test_a_station_without_a_speed_reading_is_null_and_a_bad_speed_is_refused() -> None:
    state = MESSAGES[1]
    assert isinstance(state, NetworkState) and state.speed_m_s == (None, 12.5)
    assert b'"speed_m_s":[null,12.5]' in Codec().encode(state)
    for bad, match in [((-1.0, 12.5), "speed_m_s\\[0\\]"), (("fast", 1.0), "not a number")]:
        with pytest.raises(ProtocolError, match=match):
            dataclasses.replace(state, speed_m_s=bad)


def test_a_layout_must_fit_together() -> None:
    layout = next(m for m in MESSAGES if isinstance(m, Layout))
    with pytest.raises(ProtocolError, match="one entry per meter_ids"):
        dataclasses.replace(layout, storage_veh=(1.0, 2.0))
    with pytest.raises(ProtocolError, match="unknown stations"):
        dataclasses.replace(layout, meter_stations=("S9",))
    with pytest.raises(ProtocolError, match="twice"):
        dataclasses.replace(layout, station_ids=("S1", "S1"))


def test_the_fault_layer_leaves_observer_messages_alone() -> None:
    from rampnet.common.wire.faults import FaultInjector, FaultSpec

    injector = FaultInjector(FaultSpec(drop=1.0, stall_s=5.0))
    assert injector.fate("status") == 0.0 and injector.fate("layout") == 0.0
    assert injector.fate("plan") is None


def _big_plan(n: int = 120, **changes) -> Plan:
    ids = tuple(f"M{i}" for i in range(n))
    values = dict(meter_ids=ids, rates_veh_h=tuple(600.0 + i for i in range(n)),
                  sources=("metaline",) * n)  # fmt: skip
    values.update(changes)
    return plan(**values)


@pytest.mark.parametrize(
    ("field", "bad", "match"),
    [
        ("rates_veh_h", float("nan"), r"'rates_veh_h\[57\]' = nan is not finite"),
        ("rates_veh_h", 0.0, r"'rates_veh_h\[57\]' = 0.0 is not a positive rate"),
        ("rates_veh_h", True, r"'rates_veh_h\[57\]' = True is not a number"),
        ("rates_veh_h", "900", r"'rates_veh_h\[57\]' = '900' is not a number"),
        ("rates_veh_h", 2e6, r"'rates_veh_h\[57\]' = 2000000.0 is outside"),
        ("meter_ids", "", r"'meter_ids\[57\]' = '' is empty"),
        ("meter_ids", 57, r"'meter_ids\[57\]' = 57 is not a string"),
        ("sources", "rogue", r"'sources\[57\]' = 'rogue' is not one of"),
        ("sources", ["mpc"], r"'sources\[57\]' = \['mpc'\] is not one of"),
    ],
)
def test_a_bad_entry_of_a_long_array_is_named_by_its_index(field, bad, match) -> None:
    doc = _doc(_big_plan())
    doc[field][57] = bad
    payload = json.dumps(doc).encode()  # NaN as JSON's NaN: the parser refuses constants
    with pytest.raises(ProtocolError, match=match if bad == bad else "NaN"):
        Codec().decode(payload)


def test_ints_in_real_arrays_become_floats() -> None:
    doc = _doc(_big_plan())
    doc["rates_veh_h"] = [900] * 120
    decoded = Codec().decode(_raw(doc), Plan)
    assert decoded.rates_veh_h == (900.0,) * 120
    assert all(type(r) is float for r in decoded.rates_veh_h)
    rates = [900.0] * 120
    rates[57] = float("nan")  # only a constructed message can carry one
    with pytest.raises(ProtocolError, match=r"'rates_veh_h\[57\]' = nan is not finite"):
        _big_plan(rates_veh_h=tuple(rates))


def test_a_large_payload_is_decoded_once_per_process_and_checked_each_time() -> None:
    codec = Codec(KEY)
    payload = codec.encode(_big_plan())
    assert len(payload) >= 2048
    first = codec.decode(payload, Plan)
    again = Codec(KEY).decode(bytes(bytearray(payload)), Plan)  # another agent, same bytes
    assert again is first  # one immutable message shared, not decoded again
    with pytest.raises(ProtocolError, match="expected 'applied'") as info:
        Codec(KEY).decode(payload, Applied)
    assert info.value.reason == "type"
    with pytest.raises(ProtocolError, match="wrong signature"):
        Codec(bytes(32)).decode(payload, Plan)  # another key: verified, not taken from the memo
    tampered = payload.replace(b'"seq":10', b'"seq":11')
    with pytest.raises(ProtocolError, match="wrong signature"):
        Codec(KEY).decode(tampered, Plan)


def test_a_boundary_prediction_is_checked_for_its_shapes() -> None:
    message = MESSAGES[-1]
    assert isinstance(message, BoundaryPrediction) and message.horizon == 2
    assert Keys("rampnet").boundary("D 1") == "rampnet/boundary/D~201"
    assert Keys("rampnet").all_boundaries == "rampnet/boundary/*"
    for change, match in [
        ({"occupancy_pct": ((12.0, 30.5),)}, "stages 0"),
        ({"input_veh_h": ((900.0,),)}, "N = 2 stages"),
        ({"occupancy_pct": ((12.0,), (13.0, 29.0), (14.5, 27.0))}, "occupancy_pct\\[0\\]"),
        ({"input_veh_h": ((900.0, 1.0), (850.5,))}, "input_veh_h\\[0\\]"),
        ({"station_ids": ("S3", "S3")}, "twice"),
        ({"occupancy_pct": ((12.0, 130.5), (13.0, 29.0), (14.5, 27.0))}, "outside"),
        ({"input_veh_h": ((-1.0,), (850.5,))}, "outside"),
        ({"iteration": -1}, "iteration"),
    ]:
        with pytest.raises(ProtocolError, match=match):
            dataclasses.replace(message, **change)
    doc = _doc(message)
    doc["occupancy_pct"] = [[12.0, 30.5], "x", [14.5, 27.0]]
    with pytest.raises(ProtocolError, match="not a list"):
        Codec().decode(_raw(doc))
