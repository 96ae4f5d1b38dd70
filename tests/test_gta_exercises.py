"""Notebook 05's exercise checks: right answers pass, wrong or missing ones get a hint, none raises."""
from pathlib import Path

import pytest

from e2e_course.exercises import gta as ex
from e2e_course.gta.gamepad import PadMapping


def verdict(capsys, ok, fn, *args):
    assert fn(*args) is ok
    return capsys.readouterr().out


def test_pad_bytes(capsys):
    # as a learner would: the prediction in paper units, the course's cap (36 of 60, braking uncapped),
    # then the trigger's 0..255 travel
    rt = round(min(0.9 * 60, 36) / 60 * 255)
    lt = int(0.7 * 60 / 60 * 255 + 0.5)
    assert (rt, lt) == ex.course_pad_bytes(0.9)[:1] + ex.course_pad_bytes(-0.7)[1:]
    assert "right: RT 153, LT 179" in verdict(capsys, True, ex.check_pad_bytes, rt, lt)
    answers = (str(rt), str(lt))
    misses = [((lt, rt), "swap"), ((230, lt), "cap acts before the pad"), ((rt, 107), "touch braking"),
              ((rt, lt - 1), "rounds half"), ((10, 20), "xusb_values"), ((None, "x"), "two whole numbers")]
    for (a, b), hint in misses:
        out = verdict(capsys, False, ex.check_pad_bytes, a, b)
        assert hint in out
        assert not any(n in out.replace(f"{a}", "").replace(f"{b}", "") for n in answers)
    # the answer follows the prediction asked about
    assert "right" in verdict(capsys, True, ex.check_pad_bytes, int(0.3 * 255 + 0.5), 128, (0.3, -0.5))


def test_tag_mapping(capsys):
    good = PadMapping(tag_buttons={"lane_center": 11, "recovery": 13, "braking": 14})
    assert "right: tags DpadUp lane_center" in verdict(capsys, True, ex.check_tag_mapping, good)
    assert "right" in verdict(capsys, True, ex.check_tag_mapping, good.to_dict())
    assert "not D-pad buttons" in verdict(capsys, False, ex.check_tag_mapping, PadMapping())
    assert "mapped twice" in verdict(capsys, False, ex.check_tag_mapping, {"tag_buttons": {"braking": 7}})
    assert "no button tags ['braking']" in verdict(capsys, False, ex.check_tag_mapping,
                                                   PadMapping(tag_buttons={"lane_center": 11, "recovery": 12}))
    moved = PadMapping(pause_button=9, tag_buttons={"lane_center": 11, "recovery": 13, "braking": 14})
    assert "Start (7)" in verdict(capsys, False, ex.check_tag_mapping, moved)
    assert "give a PadMapping" in verdict(capsys, False, ex.check_tag_mapping, None)


@pytest.mark.parametrize("region, ok, hint", [
    ((49, 399, 701, 141), True, "--region 49 399 701 141"),
    ((50, 399, 701, 141), True, "right"),
    ((0, 399, 701, 141), False, "centred"),
    ((49, 400, 701, 141), False, "600 - 60"),
    ((49, 399, 700, 141), False, "701x141"),
    ("49 399", False, "four integers"),
])
def test_paper_region(capsys, region, ok, hint):
    assert hint in verdict(capsys, ok, ex.check_paper_region, region)


def test_next_mix(capsys):
    assert "move 10 points to recovery" in verdict(capsys, True, ex.check_next_mix,
                                                   {"lane_center": 35, "recovery": 30, "braking": 35})
    assert "which failure dominates" in verdict(capsys, False, ex.check_next_mix,
                                                {"lane_center": 35, "recovery": 20, "braking": 45})
    recorded = {"lane_center": 40.0, "recovery": 30.0, "braking": 30.0}
    assert "right" in verdict(capsys, True, ex.check_next_mix, {"lane_center": 30, "recovery": 40, "braking": 30},
                              recorded)
    assert "keys" in verdict(capsys, False, ex.check_next_mix, None)
    assert "number" in verdict(capsys, False, ex.check_next_mix, {"lane_center": "a", "recovery": 1, "braking": 1})


def test_my_recording(capsys, tmp_path):
    from e2e_course.drive.backends import make_backend
    from e2e_course.drive.drivers.keyboard import KeyboardDriver
    from e2e_course.record.human import record_human
    assert "not a folder" in verdict(capsys, False, ex.check_my_recording, tmp_path / "none")
    sample = Path(__file__).resolve().parents[1] / "datasets" / "sample"
    assert "not recorded by a person" in verdict(capsys, False, ex.check_my_recording, sample)
    backend = make_backend("highway")
    try:
        keys = [[("down", "1")], [], [("down", "2")], []]
        record_human(backend, tmp_path / "me", driver=KeyboardDriver(events=keys + [[("down", "escape")]],
                                                                      realtime=False), seeds=[1])
        assert "no frames tagged ['braking']" in verdict(capsys, False, ex.check_my_recording, tmp_path / "me")
        keys = [[("down", "3")], [], [("down", "escape")]]
        record_human(backend, tmp_path / "me", driver=KeyboardDriver(events=keys, realtime=False), seeds=[2])
    finally:
        backend.close()
    assert "right: 6 frames by keyboard" in verdict(capsys, True, ex.check_my_recording, tmp_path / "me")
