"""labkit.recording: what is written loads back exactly; a killed writer leaves a file that loads;
a malformed file is a RecordingError naming its line."""

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit import recording
from labkit.recording import RecordingError, RecordingWriter, load

COLUMNS = ["t", "seq", "x", "vision"]
UNITS = {"t": "s", "seq": "1", "x": "m", "vision": "m"}


def write(path, rows, **meta):
    with RecordingWriter(path, COLUMNS, UNITS, "emulator", T1=0.028, n=5, **meta) as w:
        for row in rows:
            w.append(row)
    return path


def test_rows_load_back_bit_for_bit_with_the_header():
    rng = np.random.default_rng(1)
    rows = [[k * 0.028, k, float(rng.normal(scale=1e-3)), math.nan if k % 7 == 0 else float(rng.normal())]
            for k in range(500)]
    rec = load(write(_tmp("roundtrip"), rows, controller={"K": 0.05}))
    assert len(rec) == 500 and rec.columns == COLUMNS and rec.units == UNITS and not rec.truncated
    assert rec.source == "emulator" and rec.meta["T1"] == 0.028 and rec.meta["controller"] == {"K": 0.05}
    want = np.array(rows)
    for j, c in enumerate(COLUMNS):
        assert np.array_equal(rec[c], want[:, j], equal_nan=True), c
    assert np.array_equal(rec["seq"], np.arange(500))


def _tmp(name):
    import tempfile

    d = tempfile.mkdtemp(prefix="labkit-rec-")
    return os.path.join(d, f"{name}.txt")


def test_a_dict_row_is_taken_by_column_name():
    path = _tmp("dict")
    with RecordingWriter(path, COLUMNS, UNITS, "simulation") as w:
        w.append({"seq": 3, "x": 0.5, "t": 0.1, "vision": 0.25})
    rec = load(path)
    assert [rec[c][0] for c in COLUMNS] == [0.1, 3.0, 0.5, 0.25]


def test_an_existing_file_is_never_overwritten():
    path = write(_tmp("kept"), [[0, 0, 0, 0]])
    before = open(path).read()
    with pytest.raises(FileExistsError):
        write(path, [[1, 1, 1, 1]])
    assert open(path).read() == before


def test_a_writer_killed_mid_run_leaves_a_recording_that_loads():
    path = _tmp("killed")
    child = textwrap.dedent(f"""
        import itertools, sys, time
        from labkit.recording import RecordingWriter
        w = RecordingWriter({path!r}, ["t", "seq", "x"], {{"t": "s", "seq": "1", "x": "m"}}, "emulator")
        for k in itertools.count():
            w.append([k * 0.028, k, 1e-3 * k])
            if k == 200:
                print("running", flush=True)
            time.sleep(0.001)  # a loop's pace (28 times the robot's): the writer's thread keeps up
    """)
    proc = subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"running"
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    rec = load(path)
    assert len(rec) > 200  # every whole row up to the kill
    assert np.array_equal(rec["seq"], np.arange(len(rec)))  # continuous, none lost in between
    assert np.allclose(rec["x"], 1e-3 * rec["seq"])


def test_a_row_cut_by_the_kill_is_dropped_and_said():
    path = write(_tmp("cut"), [[0, 0, 0, 0], [0.028, 1, 0.1, 0.2]])
    with open(path, "a") as f:
        f.write("0.056 2 0.")  # the row being written when the process died
    rec = load(path)
    assert rec.truncated and len(rec) == 2


GOOD = f"{recording.MAGIC}\n# source = \"emulator\"\n# columns = [\"t\", \"seq\"]\n# units = {{\"t\": \"s\", \"seq\": \"1\"}}\n0.0 0\n0.028 1\n"


@pytest.mark.parametrize("text, line, match", [
    ("", 1, "not a labkit recording"),
    ("t seq\n0 0\n", 1, "not a labkit recording"),
    (GOOD.replace("# source = \"emulator\"", "# source = \"robot?\""), None, "source must be one of"),
    (GOOD.replace("# source = \"emulator\"\n", ""), 3, "no 'source' entry"),  # the header's last line
    (GOOD.replace("# units = {\"t\": \"s\", \"seq\": \"1\"}", "# units = {\"t\": \"s\"}"), None, "a unit .* for each"),
    (GOOD.replace("# columns = [\"t\", \"seq\"]", "# columns = [\"t\", \"seq\""), 3, "not JSON"),
    (GOOD.replace("# columns = ", "# columns "), 3, "'# key = value'"),
    (GOOD + "0.056\n", 7, "1 values where the header has 2 columns"),
    (GOOD + "0.056 2 9\n", 7, "3 values"),
    (GOOD + "0.056 two\n", 7, "'two' is not a number"),
    (GOOD + "0.056 2.5\n", 7, "whole number"),
    (GOOD.replace("0.028 1\n", "0.028 1\n\n0.056 2\n"), 7, "0 values"),
])
def test_a_malformed_recording_names_its_line(text, line, match):
    path = _tmp("bad")
    with open(path, "w") as f:
        f.write(text)
    with pytest.raises(RecordingError, match=match) as info:
        load(path)
    assert info.value.line == line and info.value.path == path
    assert (f"line {line}" in str(info.value)) == (line is not None)


def test_a_truncated_header_or_binary_file_is_refused():
    path = _tmp("truncated-header")
    with open(path, "w") as f:
        f.write(GOOD[:60])
    with pytest.raises(RecordingError):
        load(path)
    with open(path, "wb") as f:
        f.write(recording.MAGIC.encode() + b"\n\xff\xfe")
    with pytest.raises(RecordingError, match="line 2: is not UTF-8"):
        load(path)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.data())
def test_any_damage_gives_a_recording_or_a_recording_error(data):
    raw = bytearray(GOOD.encode())
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(raw) - 1))
        action = data.draw(st.sampled_from(["flip", "delete", "insert", "cut"]))
        if action == "flip":
            raw[i] = data.draw(st.integers(0, 255))
        elif action == "delete":
            del raw[i]
        elif action == "insert":
            raw[i:i] = data.draw(st.binary(min_size=1, max_size=4))
        else:
            del raw[i:]
        if not raw:
            break
    path = _tmp("fuzz")
    with open(path, "wb") as f:
        f.write(bytes(raw))
    try:
        rec = load(path)
    except RecordingError:
        return
    assert set(rec.columns) == set(rec.units) and all(len(rec[c]) == len(rec) for c in rec.columns)


@pytest.mark.parametrize("make, exc, match", [
    (lambda: RecordingWriter(_tmp("a"), ["t", "t"], {"t": "s"}, "emulator"), ValueError, "repeat"),
    (lambda: RecordingWriter(_tmp("a"), ["t"], {"t": "s"}, "robot data"), ValueError, "source must be one of"),
    (lambda: RecordingWriter(_tmp("a"), ["t"], {"t": "s"}, "emulator", gain=math.nan), TypeError, "JSON"),
    (lambda: RecordingWriter(3, ["t"], {"t": "s"}, "emulator"), TypeError, "path must be a path"),
    (lambda: load(3), TypeError, "path must be a path"),
])
def test_bad_writer_arguments_are_refused(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def test_bad_rows_are_refused_before_they_are_queued():
    with RecordingWriter(_tmp("rows"), ["t", "x"], {"t": "s", "x": "m"}, "emulator") as w:
        with pytest.raises(ValueError, match="2 values"):
            w.append([1.0])
        with pytest.raises(TypeError, match="row must hold"):
            w.append(["1", "2"])
        with pytest.raises(ValueError, match="each of the columns"):
            w.append({"t": 1.0})
        w.append([1.0, 2.0])
    with pytest.raises(ValueError, match="closed"):
        w.append([1.0, 2.0])
    assert len(load(w.path)) == 1
