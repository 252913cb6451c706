"""PC/AT backplane transfer costs: values from hardware.md §3 and rejection of bad bus profiles."""

from __future__ import annotations

from pathlib import Path

import pytest

from firmware_model import BackplaneCosts, ProfileError, available_backplanes, load_backplane
from firmware_model._profile import MARKS


def test_pc_at_costs() -> None:
    bus = load_backplane()
    assert isinstance(bus, BackplaneCosts)
    assert bus.name == "pc-at"
    # hardware.md §3 [D]: 16-bit I/O = 3 BCLK = 360 ns, 8-bit I/O = 6 BCLK = 720 ns at 120 ns
    assert (bus.word16_ns, bus.byte_ns) == (360, 720)
    assert bus.frame_overhead_ns == 2 * 360
    for value in (bus.word16_ns, bus.byte_ns, bus.frame_overhead_ns):
        assert type(value) is int
    assert load_backplane("pc-at") == bus
    assert available_backplanes() == ["pc-at"]


def test_describe_names_a_source_for_every_number() -> None:
    bus = load_backplane()
    text = bus.describe()
    assert len(bus.numbers) == 5
    for number in bus.numbers:
        assert number.mark in MARKS
        assert number.source.strip() and number.source in text
        assert f"{number.path} = " in text


GOOD = (Path(__file__).resolve().parents[1] / "firmware_model" / "buses" / "pc-at.toml").read_text()


@pytest.mark.parametrize(("old", "new", "fragments"), [
    ("bclk_ns = { value = 120", "bclk_ns = { value = -120", ["'clock.bclk_ns.value'", "> 0"]),
    ("io16_wait_states = { value = 1,", "io16_wait_states = { value = 1.5,",
     ["'cost.io16_wait_states.value'", "integer"]),
    ("base_bclk = { value = 2,", "base_bclk = { value = 0,", ["'cost.base_bclk.value'", ">= 1"]),
    ('name = "pc-at"', "name = 3", ["'bus.name'", "string"]),
    ("io8_wait_states", "io9_wait_states", ["'cost.io9_wait_states'", "unknown key"]),
])
def test_malformed_bus_profile(tmp_path: Path, old: str, new: str, fragments: list[str]) -> None:
    assert old in GOOD
    path = tmp_path / "bus.toml"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(ProfileError) as info:
        load_backplane(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, message


def test_unknown_bus_name() -> None:
    with pytest.raises(ProfileError, match=r"unknown bus profile 'vme'.*pc-at"):
        load_backplane("vme")
