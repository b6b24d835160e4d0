"""The gust-profile format of CONTROL.md §8: bundled profiles, round trips and every refusal."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from sim_bridge.environment.gust_profile import (
    BUNDLED_PROFILES,
    GustProfile,
    GustProfileError,
    RotorFilter,
    bundled_profile_path,
    load_gust_profile,
    mil_low_altitude_scale_lengths,
    parse_gust_profile,
    parse_gust_profile_json,
    resolve_gust_profile,
)

# The example document of CONTROL.md §8, plus a second event so that events[1] exists.
EXAMPLE: dict[str, Any] = {
    "format": "mars-gust-profile",
    "version": 1,
    "frame": "ENU",
    "seed": 22,
    "mean_wind": [{"t": 0, "v": [5, 0, 0]}, {"t": 30, "v": [4, 2, 0]}],
    "turbulence": {
        "model": "dryden",
        "sigma_uvw": [1.5, 1.5, 0.75],
        "L_uvw": [36.6, 36.6, 5.0],
        "V_ref": 5.0,
    },
    "rotor_filter": {"order": 3, "bandwidth_rad_s": 10.0},
    "events": [
        {"t0": 15.0, "type": "1-cos", "amp": [6, 0, 0], "rise": 1.0, "hold": 1.0, "fall": 1.5},
        {"t0": 42.0, "type": "1-cos", "amp": [-3, 5, -1], "rise": 0.8, "hold": 0.5, "fall": None},
    ],
}


def example(edit: Callable[[dict[str, Any]], Any] | None = None) -> dict[str, Any]:
    """A fresh copy of the example document, changed by ``edit``."""
    doc = copy.deepcopy(EXAMPLE)
    if edit is not None:
        edit(doc)
    return doc


# ---------------------------------------------------------------- valid documents


@pytest.mark.parametrize("name", BUNDLED_PROFILES)
def test_bundled_profiles_load(name: str) -> None:
    """Given each packaged profile, when it is resolved by name, then it is a full scenario of
    CONTROL.md §8: Dryden turbulence with σ_w = σ_u / 2, events, the 3rd-order 10 rad/s filter."""
    profile = resolve_gust_profile(name)
    assert profile.turbulence is not None
    sigma_u, sigma_v, sigma_w = profile.turbulence.sigma_uvw_mps
    assert sigma_u == sigma_v == 2.0 * sigma_w
    assert profile.rotor_filter == RotorFilter(3, 10.0)
    assert len(profile.events) >= 1
    assert profile.seed is not None


@pytest.mark.parametrize(
    ("alias", "name"),
    [
        ("S1_light", "S1_light"),
        ("light", "S1_light"),
        ("S1", "S1_light"),
        ("moderate", "S2_moderate"),
        ("s2", "S2_moderate"),
        ("SEVERE", "S3_severe"),
        ("S3", "S3_severe"),
    ],
)
def test_bundled_names_resolve_with_aliases(alias: str, name: str) -> None:
    """Given a short or long spelling in any case, then it resolves to the same bundled file."""
    assert bundled_profile_path(alias).name == f"{name}.json"
    assert resolve_gust_profile(alias) == resolve_gust_profile(name)


@pytest.mark.parametrize("word", ["calm", "none", "CALM"])
def test_calm_names_give_no_wind(word: str) -> None:
    """Given "calm" or "none", then the profile has no mean wind, turbulence or events."""
    profile = resolve_gust_profile(word)
    assert profile == GustProfile.calm()
    assert all(p.vel_enu_mps == (0.0, 0.0, 0.0) for p in profile.mean_wind)
    assert profile.turbulence is None
    assert profile.events == ()


def test_example_document_parses_to_its_values() -> None:
    """Given the example of CONTROL.md §8, then every value lands in the named field."""
    profile = parse_gust_profile(example())
    assert profile.seed == 22
    assert profile.mean_wind[1].t_s == 30.0
    assert profile.mean_wind[1].vel_enu_mps == (4.0, 2.0, 0.0)
    assert profile.turbulence is not None
    assert profile.turbulence.scale_length_uvw_m == (36.6, 36.6, 5.0)
    assert profile.turbulence.v_ref_mps == 5.0
    assert profile.events[0].amp_enu_mps == (6.0, 0.0, 0.0)
    assert profile.events[0].fall_s == 1.5
    assert profile.events[1].fall_s is None  # ramp-and-hold


@pytest.mark.parametrize("name", BUNDLED_PROFILES)
def test_profiles_round_trip_through_dict_and_json(name: str) -> None:
    """Given a parsed profile, when it is written and read back (as a dict and as JSON text),
    then the same profile returns."""
    profile = resolve_gust_profile(name)
    assert parse_gust_profile(profile.to_dict()) == profile
    assert parse_gust_profile_json(profile.to_json()) == profile


def test_calm_profile_round_trips(tmp_path: Path) -> None:
    """Given the calm profile, when it is saved to a file and loaded, then it is unchanged."""
    path = tmp_path / "calm.json"
    path.write_text(GustProfile.calm().to_json())
    assert load_gust_profile(path) == GustProfile.calm()
    assert resolve_gust_profile(str(path)) == GustProfile.calm()


def test_optional_parts_take_their_defaults() -> None:
    """Given only format, version and mean_wind, then there is no turbulence and no event,
    the frame is ENU and the rotor filter is the 3rd-order 10 rad/s default."""
    doc = {"format": "mars-gust-profile", "version": 1, "mean_wind": [{"t": 0, "v": [1, 2, 3]}]}
    profile = parse_gust_profile(doc)
    assert profile.frame == "ENU"
    assert profile.seed is None
    assert profile.turbulence is None
    assert profile.events == ()
    assert profile.rotor_filter == RotorFilter(order=3, bandwidth_rad_s=10.0)


def test_height_gives_the_mil_low_altitude_scale_lengths() -> None:
    """Given "height": 5 instead of L_uvw, then L_w = 5 m and L_u = L_v = 36.6 m (§8)."""

    def use_height(doc: dict[str, Any]) -> None:
        del doc["turbulence"]["L_uvw"]
        doc["turbulence"]["height"] = 5.0

    turbulence = parse_gust_profile(example(use_height)).turbulence
    assert turbulence is not None
    l_u, l_v, l_w = turbulence.scale_length_uvw_m
    # CONTROL.md quotes 36.6 m: half a unit of its last digit
    assert l_u == l_v == pytest.approx(36.6, abs=0.05)
    assert l_w == 5.0
    # at 1000 ft the formula gives L_u = L_v = L_w = h (its continuity with the medium altitudes)
    assert mil_low_altitude_scale_lengths(304.8) == pytest.approx((304.8, 304.8, 304.8))


def test_mars_ti_gives_sigmas_from_the_reference_speed() -> None:
    """Given "mars_ti": 0.3 with V_ref = 5 m/s, then σ_u = σ_v = 1.5 m/s and σ_w = 0.75 m/s."""

    def use_ti(doc: dict[str, Any]) -> None:
        del doc["turbulence"]["sigma_uvw"]
        doc["turbulence"]["mars_ti"] = 0.3

    turbulence = parse_gust_profile(example(use_ti)).turbulence
    assert turbulence is not None
    # 0.3 * 5.0 is 1.5 up to one rounding of the product
    assert turbulence.sigma_uvw_mps == pytest.approx((1.5, 1.5, 0.75), rel=1e-15)


# ---------------------------------------------------------------- refusals


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(doc: dict[str, Any]) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return edit


def _delete(*path: Any) -> Callable[[dict[str, Any]], None]:
    def edit(doc: dict[str, Any]) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return edit


def _both(first: Callable[[dict[str, Any]], None], second: Callable[[dict[str, Any]], None]):
    def edit(doc: dict[str, Any]) -> None:
        first(doc)
        second(doc)

    return edit


BAD_DOCUMENTS = [
    # wrong types (bools are not numbers)
    ("V_ref string", _set(("turbulence", "V_ref"), "5"),
     "turbulence.V_ref: must be a positive number, got '5'"),
    ("bool duration", _set(("events", 0, "hold"), True),
     "events[0].hold: must be a non-negative number, got true"),
    ("events not a list", _set(("events",), {"t0": 1}), "events: must be a list"),
    ("turbulence not an object", _set(("turbulence",), [1, 2]),
     "turbulence: must be a JSON object"),
    ("description number", _set(("description",), 3), "description: must be a string"),
    ("seed negative", _set(("seed",), -1), "seed: must be a non-negative integer or null"),
    ("seed float", _set(("seed",), 2.5), "seed: must be a non-negative integer or null"),
    # negative durations and times
    ("negative rise", _set(("events", 1, "rise"), -1),
     "events[1].rise: must be a non-negative number, got -1"),
    ("negative fall", _set(("events", 0, "fall"), -0.5),
     "events[0].fall: must be a non-negative number, got -0.5"),
    ("negative t0", _set(("events", 0, "t0"), -2.0), "events[0].t0: must be a non-negative"),
    ("negative mean time", _set(("mean_wind", 0, "t"), -1),
     "mean_wind[0].t: must be a non-negative number"),
    ("times not increasing", _set(("mean_wind", 1, "t"), 0),
     "mean_wind[1].t: must be greater than mean_wind[0].t = 0, got 0"),
    ("no mean wind point", _set(("mean_wind",), []), "mean_wind: must hold at least one point"),
    # NaN and infinity anywhere
    ("NaN in a vector", _set(("mean_wind", 0, "v", 1), math.nan),
     "mean_wind[0].v[1]: must be finite, got NaN"),
    ("inf scale length", _set(("turbulence", "L_uvw", 2), math.inf),
     "turbulence.L_uvw[2]: must be finite, got Infinity"),
    ("NaN duration", _set(("events", 1, "hold"), math.nan), "events[1].hold: must be finite"),
    # ranges
    ("negative sigma", _set(("turbulence", "sigma_uvw", 0), -0.1),
     "turbulence.sigma_uvw[0]: must be a non-negative number, got -0.1"),
    ("zero scale length", _set(("turbulence", "L_uvw", 1), 0),
     "turbulence.L_uvw[1]: must be a positive number, got 0"),
    ("zero V_ref", _set(("turbulence", "V_ref"), 0.0), "turbulence.V_ref: must be a positive"),
    ("rotor order 5", _set(("rotor_filter", "order"), 5),
     "rotor_filter.order: must be an integer in 1..4, got 5"),
    ("rotor order float", _set(("rotor_filter", "order"), 3.0),
     "rotor_filter.order: must be an integer in 1..4, got 3.0"),
    ("rotor bandwidth 0", _set(("rotor_filter", "bandwidth_rad_s"), 0),
     "rotor_filter.bandwidth_rad_s: must be a positive number, got 0"),
    ("height above 1000 ft", _both(_delete("turbulence", "L_uvw"),
                                   _set(("turbulence", "height"), 500.0)),
     "turbulence.height: must be at most 304.8 m"),
    # unknown names
    ("unknown model", _set(("turbulence", "model"), "karman"),
     "turbulence.model: unknown model 'karman' (known: dryden)"),
    ("unknown event type", _set(("events", 0, "type"), "step"),
     "events[0].type: unknown event type 'step' (known: 1-cos)"),
    ("unknown top-level key", _set(("wind",), 3), "wind: unknown top-level key (known: "),
    ("unknown nested key", _set(("events", 1, "peak"), 3), "events[1].peak: unknown key"),
    ("wrong format", _set(("format",), "px4-wind"),
     "format: must be 'mars-gust-profile', got 'px4-wind'"),
    ("wrong version", _set(("version",), 2), "version: unsupported version 2 (supported: 1)"),
    ("bool version", _set(("version",), True), "version: unsupported version true"),
    ("wrong frame", _set(("frame",), "NED"), "frame: must be 'ENU'"),
    # missing keys
    ("no mean_wind", _delete("mean_wind"), "mean_wind: missing required key"),
    ("no format", _delete("format"), "format: missing required key"),
    ("no version", _delete("version"), "version: missing required key"),
    ("no rise", _delete("events", 0, "rise"), "events[0].rise: missing required key"),
    ("no V_ref", _delete("turbulence", "V_ref"), "turbulence.V_ref: missing required key"),
    ("no point value", _delete("mean_wind", 1, "v"), "mean_wind[1].v: missing required key"),
    ("neither sigma form", _delete("turbulence", "sigma_uvw"),
     "turbulence: exactly one of sigma_uvw and mars_ti must be given, got neither"),
    ("both length forms", _set(("turbulence", "height"), 5.0),
     "turbulence: exactly one of L_uvw and height must be given, got both"),
    # vectors that are not 3 numbers
    ("short vector", _set(("events", 0, "amp"), [1, 2]),
     "events[0].amp: must be a list of 3 numbers, got [1, 2]"),
    ("vector of strings", _set(("mean_wind", 0, "v"), ["1", 0, 0]),
     "mean_wind[0].v[0]: must be a number, got '1'"),
    ("scalar vector", _set(("turbulence", "sigma_uvw"), 1.5),
     "turbulence.sigma_uvw: must be a list of 3 numbers, got 1.5"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "message"), [pytest.param(e, m, id=i) for i, e, m in BAD_DOCUMENTS]
)
def test_bad_documents_are_refused_naming_the_field(edit, message: str) -> None:
    """Given the example with one defect, then parsing refuses it with one sentence that names
    the offending field by its path."""
    with pytest.raises(GustProfileError) as caught:
        parse_gust_profile(example(edit))
    text = str(caught.value)
    assert message in text
    assert "\n" not in text


@pytest.mark.parametrize("document", [[1, 2, 3], "profile", 3.0, None])
def test_a_document_that_is_not_an_object_is_refused(document: Any) -> None:
    """Given JSON that is not an object, then the refusal says so."""
    with pytest.raises(GustProfileError, match="must be a JSON object"):
        parse_gust_profile(document)


def test_nan_literal_in_json_text_is_refused_naming_the_field() -> None:
    """Given JSON text with a NaN literal (which Python's json accepts), then it is refused and
    the message names the field and the source."""
    text = json.dumps(example()).replace('"V_ref": 5.0', '"V_ref": NaN')
    with pytest.raises(GustProfileError) as caught:
        parse_gust_profile_json(text, "upload.json")
    assert (
        str(caught.value) == "gust profile upload.json: turbulence.V_ref: must be finite, got NaN"
    )


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('{"format": "mars-gust-profile", "version": 1,', "invalid JSON at line 1 column"),
        ("", "invalid JSON at line 1 column 1"),
        (b"\xff\xfe{}", "is not UTF-8 text"),
        ('{"format": "mars-gust-profile", "format": "x"}', "key 'format' appears twice"),
        ('{"format": "mars-gust-profile", "version": 1}', "mean_wind: missing required key"),
    ],
)
def test_bad_files_are_refused_naming_the_file(tmp_path: Path, content, message: str) -> None:
    """Given a file that is not valid JSON (or not a valid profile), then the refusal names the
    file and the problem."""
    path = tmp_path / "bad_profile.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(GustProfileError) as caught:
        load_gust_profile(path)
    assert str(path) in str(caught.value)
    assert message in str(caught.value)


def test_missing_file_is_refused(tmp_path: Path) -> None:
    """Given a path that does not exist, then loading says it cannot be read and resolving says
    it is neither a file nor a bundled name (listing the bundled ones)."""
    missing = tmp_path / "nowhere.json"
    with pytest.raises(GustProfileError, match=r"nowhere\.json: cannot be read"):
        load_gust_profile(missing)
    with pytest.raises(GustProfileError, match="no such file, and not a bundled profile name"):
        resolve_gust_profile(str(missing))
    with pytest.raises(GustProfileError, match="S2_moderate"):
        resolve_gust_profile("S9_unknown")


def test_directory_is_refused(tmp_path: Path) -> None:
    """Given a directory instead of a file, then the refusal says it is a directory."""
    with pytest.raises(GustProfileError, match="is a directory"):
        resolve_gust_profile(str(tmp_path))


def test_unknown_bundled_name_is_refused() -> None:
    """Given a name that is not bundled, then bundled_profile_path lists the bundled names."""
    with pytest.raises(GustProfileError, match=r"bundled: S1_light, S2_moderate, S3_severe"):
        bundled_profile_path("hurricane")
