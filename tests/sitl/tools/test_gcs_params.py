"""Parameters from the ground station (mavlink-protocol.md §2.7) and QGC ``.params`` files.

Three groups: the file codec in memory; the client against one real SITL (the FCU is
component 1, the simulator component 25 behind it); the client's retries against a fake
vehicle over real UDP (pymavlink on both ends) that loses or never sends its answers.
"""

from __future__ import annotations

import random
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fake_vehicle import FakeVehicle
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import Sitl, free_udp_ports, running_sitl

from gcs.link import GcsLink
from gcs.param_client import (
    PARAM_RETRIES,
    PARAM_TIMEOUT_S,
    ParamError,
    ParamTimeoutError,
    apply_params,
    get_param,
    list_all,
    list_params,
    set_param,
    to_rows,
    wanted_value,
)
from gcs.params_file import (
    MAX_FILE_BYTES,
    ParamRow,
    ParamsFileError,
    as_float32,
    load_params_file,
    parse_params,
    save_params_file,
    write_params,
)
from sim_bridge.wire.param_server import encode_bytewise

INT32 = mavlink2.MAV_PARAM_TYPE_INT32
REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
ATTEMPTS = PARAM_RETRIES + 1

# ---- the file codec ---------------------------------------------------------------------------


def mixed_rows() -> list[ParamRow]:
    """INT32 extremes and REAL32 values that no short decimal holds exactly."""
    return [
        ParamRow(1, 1, "CTRL_TYPE", 0, INT32),
        ParamRow(1, 1, "BIG_INT", 2_000_000_000, INT32),
        ParamRow(1, 1, "INT_MIN", -(2**31), INT32),
        ParamRow(1, 1, "INT_MAX", 2**31 - 1, INT32),
        ParamRow(1, 1, "TENTH", as_float32(0.1), REAL32),
        ParamRow(1, 1, "TINY", as_float32(1e-7), REAL32),
        ParamRow(1, 1, "SUBNORMAL", as_float32(1e-45), REAL32),
        ParamRow(1, 1, "FLT_MAX", as_float32(3.4028234663852886e38), REAL32),
        ParamRow(1, 1, "THIRD", as_float32(-1 / 3), REAL32),
        ParamRow(1, 1, "A_NAME_OF_16_CHR", 3.0, REAL32),
        ParamRow(1, 25, "SIM_ACC_RND", as_float32(0.05), REAL32),
        ParamRow(1, 25, "SIM_SEED", 123456789, INT32),
    ]


def test_write_parse_round_trip_is_exact() -> None:
    rows = mixed_rows()
    text = write_params(rows)
    assert parse_params(text) == rows
    lines = text.splitlines()
    assert lines[0] == "# Onboard parameters for Vehicle 1"
    assert lines[4] == "# Vehicle-Id Component-Id Name Value Type"
    # float32(0.1) is written as the short text a person typed, not 0.100000001
    assert "1\t1\tTENTH\t0.1\t9" in lines
    assert "1\t1\tBIG_INT\t2000000000\t6" in lines


def test_every_float32_sampled_reads_back_to_its_own_bits() -> None:
    # 10 000 random bit patterns cover every exponent many times; the shortest-text search
    # must give back the same 32 bits (signs, subnormals and the largest floats included)
    rng = random.Random(7)
    values = []
    while len(values) < 10_000:
        (f32,) = struct.unpack("<f", struct.pack("<I", rng.getrandbits(32)))
        if f32 == f32 and abs(f32) != float("inf"):
            values.append(f32)
    rows = [ParamRow(1, 1, f"P{i}", v, REAL32) for i, v in enumerate(values)]
    back = parse_params(write_params(rows))
    assert [struct.pack("<f", r.value) for r in back] == [struct.pack("<f", v) for v in values]


GOOD = "1\t1\tNAV_SPEED\t2\t9"


@pytest.mark.parametrize(
    ("bad_line", "problem"),
    [
        ("1\t1\tNAV_SPEED\t2", "expected 5 columns"),
        ("1\t1\tNAV_ACCEL\t2\t9\textra", "found 6"),
        ("1\t1\tNAV_ACCEL\tfast\t9", "value of NAV_ACCEL 'fast' is not a number"),
        ("1\t1\tNAV_ACCEL\tnan\t9", "must be finite numbers"),
        ("1\t1\tNAV_ACCEL\t-inf\t9", "must be finite numbers"),
        ("1\t1\tNAV_ACCEL\t1e39\t9", "does not fit a 32-bit float"),
        ("1\t1\tCTRL_TYPE\t1.5\t6", "not a whole number"),
        ("1\t1\tCTRL_TYPE\t2147483648\t6", "outside [-2147483648, 2147483647]"),
        ("1\t1\tNAV_ACCEL\t1\t11", "type 11 is not a known MAV_PARAM_TYPE"),
        ("1\t1\tNAV_ACCEL\t1\tREAL32", "type 'REAL32' is not a MAV_PARAM_TYPE number"),
        ("1\t1\tA_NAME_OF_17_CHRS\t1\t9", "is not ASCII of at most 16 characters"),
        ("one\t1\tNAV_ACCEL\t1\t9", "Vehicle-Id 'one' is not a whole number"),
        ("1\t256\tNAV_ACCEL\t1\t9", "Component-Id 256 is outside the MAVLink ids 0-255"),
        (GOOD, "NAV_SPEED of component 1 is already set on line 4"),
    ],
)
def test_each_parse_error_is_a_sentence_naming_the_line(bad_line: str, problem: str) -> None:
    text = f"# Onboard parameters for Vehicle 1\n#\n\n{GOOD}\n{bad_line}\n"
    with pytest.raises(ParamsFileError) as caught:
        parse_params(text, "v.params")
    assert str(caught.value).startswith("v.params line 5: "), caught.value
    assert problem in str(caught.value)


def test_the_same_name_in_two_components_is_not_a_duplicate() -> None:
    rows = parse_params("1\t1\tX\t1\t9\n1\t25\tX\t1\t9\n")
    assert [r.component_id for r in rows] == [1, 25]


def test_file_edges(tmp_path: Path) -> None:
    path = tmp_path / "v.params"
    save_params_file(path, mixed_rows())
    assert load_params_file(path) == mixed_rows()
    big = tmp_path / "big.params"
    big.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    with pytest.raises(ParamsFileError, match="larger than 1000000 bytes"):
        load_params_file(big)
    latin = tmp_path / "latin.params"
    latin.write_bytes(b"# caf\xe9\n")
    with pytest.raises(ParamsFileError, match="is not UTF-8 text"):
        load_params_file(latin)
    with pytest.raises(ParamsFileError, match="cannot be read"):
        load_params_file(tmp_path / "missing.params")


def test_int32_values_whose_bits_are_a_signalling_nan_are_refused_before_sending() -> None:
    # -5e6 is 0xFFB3B4C0: as a float that is a signalling NaN, which a double quiets
    with pytest.raises(ParamError, match="signalling NaN"):
        wanted_value("SIM_SEED", -5_000_000, INT32)
    assert wanted_value("SIM_SEED", 3, INT32) == (3, encode_bytewise(3, INT32))


# ---- against a real SITL ------------------------------------------------------------------------


def sitl_url(sitl: Sitl) -> str:
    return f"udpin:127.0.0.1:{sitl.ports.gcs_remote}"


@pytest.fixture(scope="module")
def link() -> Iterator[GcsLink]:
    # no log directory given: the harness passes --no-log
    with running_sitl(speed="max") as sitl, GcsLink(sitl_url(sitl)) as gcs:
        gcs.wait_vehicle(timeout_s=10.0)
        # as a GCS discovers components: the FCU routes only to a component it has heard
        gcs.wait("HEARTBEAT", timeout_s=5.0, what="the simulator", from_component=25)
        yield gcs


def test_list_autopilot_returns_its_whole_table(link: GcsLink) -> None:
    calls: list[tuple[int, int]] = []
    started = time.monotonic()
    values = list_params(link, progress=lambda done, total: calls.append((done, total)))
    elapsed_s = time.monotonic() - started
    total = calls[-1][1]
    assert len(values) == total == calls[-1][0], calls[-3:]
    names = [v.name for v in values]
    assert len(set(names)) == len(names)
    by_name = {v.name: v for v in values}
    assert by_name["CTRL_TYPE"].param_type == INT32
    assert isinstance(by_name["CTRL_TYPE"].value, int)
    assert by_name["FS_GCS_TIMEOUT"].param_type == REAL32
    assert {v.component for v in values} == {1}
    # the whole table arrives at once on loopback: no 2 s silence wait, no re-request
    assert elapsed_s < 1.5, f"listing took {elapsed_s:.2f} s"


def test_list_simulator_through_the_fcu(link: GcsLink) -> None:
    values = {v.name: v for v in list_params(link, 25)}
    assert values["SIM_ACC_RND"].value == as_float32(0.05)
    assert {v.component for v in values.values()} == {25}


def test_set_real32_and_int32_read_back(link: GcsLink) -> None:
    before = {n: get_param(link, n) for n in ("FS_GCS_TIMEOUT", "CTRL_TYPE")}
    try:
        # type unknown: read first, as MAVSDK does; 7.3 is not exact in float32
        echo = set_param(link, "FS_GCS_TIMEOUT", 7.3)
        assert echo.value == as_float32(7.3)
        assert get_param(link, "FS_GCS_TIMEOUT").value == as_float32(7.3)
        assert set_param(link, "CTRL_TYPE", 1, param_type=INT32).value == 1
        assert get_param(link, "CTRL_TYPE").value == 1
    finally:
        for value in before.values():
            set_param(link, value.name, value.value, param_type=value.param_type)


def test_out_of_range_sets_quote_the_vehicle(link: GcsLink) -> None:
    with pytest.raises(ParamError) as caught:
        set_param(link, "FS_GCS_TIMEOUT", 1.0)
    text = str(caught.value)
    assert "kept FS_GCS_TIMEOUT = 5.0 instead of 1.0:" in text, text  # 5 s is the default
    assert "outside [2, 120]" in text, text
    with pytest.raises(
        ParamError, match=r"kept SIM_ACC_RND = 0.05 instead of 10.0: \"sim: parameter SIM_ACC_RND"
    ):
        set_param(link, "SIM_ACC_RND", 10.0, component=25)


def test_unknown_name_is_refused_without_waiting_for_every_retry(link: GcsLink) -> None:
    started = time.monotonic()
    with pytest.raises(ParamError, match="unknown parameter 'NO_SUCH_PARAM'"):
        get_param(link, "NO_SUCH_PARAM")
    # the FCU's STATUSTEXT ends the retries after the first 0.5 s wait
    assert time.monotonic() - started < 2 * PARAM_TIMEOUT_S


def test_parameters_saved_and_loaded_round_trip(link: GcsLink, tmp_path: Path) -> None:
    saved = list_all(link)
    system_id = link.target[0]
    path = tmp_path / "vehicle.params"
    save_params_file(path, to_rows(saved, system_id))
    changes = [("FS_GCS_TIMEOUT", 9.5, 1), ("CTRL_TYPE", 2, 1), ("NAV_SPEED", 1.25, 1)]
    changes.append(("SIM_ACC_RND", 0.2, 25))
    for name, value, component in changes:
        set_param(link, name, value, component)
    assert list_all(link) != saved

    rows = load_params_file(path)
    done: list[int] = []
    result = apply_params(link, rows, progress=lambda d, _t: done.append(d))
    assert (result.set_count, result.refused) == (len(changes), ()), result
    assert result.unchanged_count == len(rows) - len(changes)
    assert done[-1] == len(rows)
    assert list_all(link) == saved

    other = [ParamRow(system_id + 1, r.component_id, r.name, r.value, r.param_type) for r in rows]
    with pytest.raises(ParamError, match="nothing was written"):
        apply_params(link, other)
    assert apply_params(link, other, any_system=True).set_count == 0


# ---- retries against a fake vehicle over real UDP -------------------------------------------


class FakeParamVehicle(FakeVehicle):
    """An autopilot on a pymavlink ``udpout`` that serves a few parameters, badly on purpose.

    ``drop_sets`` PARAM_SET echoes are lost, ``silent`` answers nothing, ``skip_in_list`` are
    indices the list burst leaves out. It stops after ``lifetime_s`` in any case.
    """

    mav_type = mavlink2.MAV_TYPE_HELICOPTER
    poll_s = 0.02

    def __init__(
        self,
        port: int,
        *,
        drop_sets: int = 0,
        silent: bool = False,
        skip_in_list: frozenset[int] = frozenset(),
        lifetime_s: float = 15.0,
    ) -> None:
        super().__init__(port, lifetime_s=lifetime_s)
        self.params = [["GAIN", 1.0, REAL32], ["MODE", 3, INT32], ["RATE", 2.0, REAL32]]
        self.params += [["LIMIT", 4.0, REAL32]]
        self.drop_sets = drop_sets
        self.silent = silent
        self.skip_in_list = skip_in_list
        self.sets_received = 0
        self.reads_by_index: list[int] = []

    def _value(self, index: int) -> mavlink2.MAVLink_param_value_message:
        name, value, ptype = self.params[index]
        wire = encode_bytewise(value, ptype)
        return mavlink2.MAVLink_param_value_message(
            name.encode(), wire, ptype, len(self.params), index
        )

    def handle(self, msg: mavlink2.MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "PARAM_SET":
            self.sets_received += 1
            if self.silent or self.sets_received <= self.drop_sets:
                return
            index = [p[0] for p in self.params].index(msg.param_id)
            self.params[index][1] = msg.param_value  # REAL32 only in these tests
            self.conn.mav.send(self._value(index))
        elif kind == "PARAM_REQUEST_LIST" and not self.silent:
            for index in range(len(self.params)):
                if index not in self.skip_in_list:
                    self.conn.mav.send(self._value(index))
        elif kind == "PARAM_REQUEST_READ" and not self.silent:
            self.reads_by_index.append(msg.param_index)
            self.conn.mav.send(self._value(msg.param_index))


@pytest.fixture
def port() -> int:
    return free_udp_ports(1)[0]


def fake_link(port: int) -> GcsLink:
    gcs = GcsLink(f"udpin:127.0.0.1:{port}")
    gcs.wait_vehicle(timeout_s=3.0)
    return gcs


def test_a_lost_echo_is_resent_and_the_set_succeeds(port: int) -> None:
    with FakeParamVehicle(port, drop_sets=1) as fake, fake_link(port) as gcs:
        started = time.monotonic()
        echo = set_param(gcs, "GAIN", 2.5, param_type=REAL32)
        elapsed_s = time.monotonic() - started
    assert echo.value == 2.5
    assert fake.sets_received == 2
    assert PARAM_TIMEOUT_S <= elapsed_s < 2 * PARAM_TIMEOUT_S + 0.3  # one timeout, one resend


def test_a_silent_vehicle_fails_in_bounded_time_with_the_retry_count(port: int) -> None:
    with FakeParamVehicle(port, silent=True) as fake, fake_link(port) as gcs:
        started = time.monotonic()
        with pytest.raises(ParamTimeoutError) as caught:
            set_param(gcs, "GAIN", 2.5, param_type=REAL32)
        elapsed_s = time.monotonic() - started
    assert f"after {ATTEMPTS} PARAM_SET ({PARAM_RETRIES} retries, 0.5 s each)" in str(caught.value)
    assert fake.sets_received == ATTEMPTS
    bound_s = ATTEMPTS * PARAM_TIMEOUT_S
    assert bound_s <= elapsed_s < bound_s + 0.5, elapsed_s


def test_indices_missing_from_the_list_are_requested_by_index(port: int) -> None:
    with FakeParamVehicle(port, skip_in_list=frozenset({2})) as fake, fake_link(port) as gcs:
        started = time.monotonic()
        values = list_params(gcs)
        elapsed_s = time.monotonic() - started
    assert [v.name for v in values] == ["GAIN", "MODE", "RATE", "LIMIT"]
    assert values[1].value == 3 and values[2].value == 2.0
    assert fake.reads_by_index == [2]
    # complete only after MAVSDK's 2 s without news, then one read
    assert 2.0 <= elapsed_s < 3.0, elapsed_s
