"""The CSV recording reader/writers: round trips, and malformed files named by line and column."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from otolith.recording import (
    Recording,
    RecordingError,
    atomic_write,
    read_recording,
    write_orientations,
    write_recording,
)

HEADER = "t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z"
HEADER_MAG = HEADER + ",mag_x,mag_y,mag_z"
ROW = "0.01,0.1,0.2,0.3,0.0,0.0,9.81"


def write_text(tmp_path, text, name="rec.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8", newline="")
    return path


def expect_error(path, *fragments):
    with pytest.raises(RecordingError) as info:
        read_recording(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"
    return info.value


# --------------------------------------------------------------------------- reading good files


def test_round_trip_with_sparse_mag_and_temperature(tmp_path):
    rng = np.random.default_rng(0)
    n = 50
    t = np.arange(n) / 100.0
    gyro = rng.normal(size=(n, 3))
    accel = rng.normal(size=(n, 3)) + [0, 0, 9.81]
    mag = rng.normal(size=(n, 3)) * 40
    mag[1::3] = np.nan  # no reading on those samples
    temperature = 25 + rng.normal(size=n)
    temperature[5] = np.nan
    path = write_recording(tmp_path / "r.csv", t, gyro, accel, mag, temperature)
    recording = read_recording(path)
    assert isinstance(recording, Recording)
    assert recording.n_samples == n
    assert np.array_equal(recording.t_s, t)
    assert np.array_equal(recording.gyro, gyro)
    assert np.array_equal(recording.accel, accel)
    assert np.array_equal(recording.mag, mag, equal_nan=True)
    assert np.array_equal(recording.temperature_c, temperature, equal_nan=True)
    assert recording.rate_hz == pytest.approx(100.0)
    line = path.read_text().splitlines()[2]  # sample 1 has no mag reading: three empty cells
    assert line.split(",")[7:10] == ["", "", ""]


def test_minimal_file_without_mag_or_temperature(tmp_path):
    recording = read_recording(write_text(tmp_path, f"{HEADER}\n{ROW}\n{ROW.replace('0.01', '0.02', 1)}\n"))
    assert recording.mag is None and recording.temperature_c is None
    assert recording.gyro.shape == (2, 3)
    assert np.allclose(recording.accel[0], [0.0, 0.0, 9.81])


def test_columns_by_name_comments_blank_lines_crlf_and_bom(tmp_path):
    text = (
        "\ufeff# recorded on a bench\r\n"
        "accel_x,accel_y,accel_z,t_s,gyro_x,gyro_y,gyro_z\r\n"
        "\r\n"
        "1,2,3,0.5,4,5,6\r\n"
        "# a note in the middle\r\n"
        "1,2,3,0.6,4,5,6\r\n"
    )
    recording = read_recording(write_text(tmp_path, text))
    assert np.array_equal(recording.t_s, [0.5, 0.6])
    assert np.array_equal(recording.gyro[0], [4, 5, 6])
    assert np.array_equal(recording.accel[1], [1, 2, 3])


def test_time_going_backwards_is_read_as_is(tmp_path):
    rows = ["0.00,0,0,0,0,0,9.81", "0.01,0,0,0,0,0,9.81", "0.005,0,0,0,0,0,9.81", "0.005,0,0,0,0,0,9.81"]
    recording = read_recording(write_text(tmp_path, HEADER + "\n" + "\n".join(rows) + "\n"))
    assert np.array_equal(recording.t_s, [0.0, 0.01, 0.005, 0.005])
    assert recording.n_time_not_increasing == 2


def test_a_last_line_without_newline_may_be_cut_and_is_refused(tmp_path):
    # "26" may be what is left of "26.97": a line is complete only with its newline.
    path = write_text(tmp_path, f"{HEADER}\n{ROW}\n0.02,0.1,0.2,0.3,0.0,0.0,26")
    expect_error(path, f"{path}:3:", "truncated last line")


@pytest.mark.parametrize("cell", ["0_1", "1_000", "\u0661\u0662", "inf", "0x10", "1e", "+-1", "1.2.3", "١"])
def test_a_field_is_a_plain_number_nan_or_empty(tmp_path, cell):
    path = write_text(tmp_path, f"{HEADER}\n{ROW}\n0.02,0.1,{cell},0.3,0,0,9.81\n")
    expect_error(path, f"{path}:3:", "column 'gyro_y'", "is not a number")


def test_nan_is_reported_as_nan_not_as_empty(tmp_path):
    path = write_text(tmp_path, f"{HEADER}\n{ROW}\n0.02,0.1,nan,0.3,0,0,9.81\n")
    expect_error(path, f"{path}:3:", "column 'gyro_y'", "is nan")


def test_a_huge_header_cell_is_not_echoed(tmp_path):
    path = write_text(tmp_path, "t_s," + "x" * 3_000_000 + "\n" + ROW + "\n")
    error = expect_error(path, f"{path}:1:", "longer than")
    assert len(str(error)) < 300
    path = write_text(tmp_path, "t_s," + "x" * 30_000 + "\n" + ROW + "\n", "wide.csv")
    error = expect_error(path, f"{path}:1:", "unknown column", "30000 bytes")
    assert len(str(error)) < 400


def test_reading_streams_in_bounded_memory(tmp_path):
    """Peak RSS of a child that reads and tracks a 300 000-row file: the old reader took ~1.1 KB a row."""
    import subprocess
    import sys

    rows = 300_000
    path = tmp_path / "long.csv"
    with open(path, "w") as handle:
        handle.write(HEADER + "\n")
        line = "0.1,0.2,0.3,0.0,0.0,9.81\n"
        handle.writelines(f"{i / 1000.0!r},{line}" for i in range(rows))
    code = ("import resource, sys; from otolith.recording import track_file; "
            "track_file(sys.argv[1], sys.argv[2]); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    child = subprocess.run([sys.executable, "-c", code, str(path), str(tmp_path / "out.csv")],
                           capture_output=True, text=True, check=True)
    peak_mb = int(child.stdout.split()[-1]) / 1024
    baseline = subprocess.run([sys.executable, "-c", "import resource, otolith.recording; "
                               "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"],
                              capture_output=True, text=True, check=True)
    growth_mb = peak_mb - int(baseline.stdout.split()[-1]) / 1024
    assert growth_mb < 30.0, f"tracking {rows} rows grew the peak RSS by {growth_mb:.0f} MB"
    assert sum(1 for _ in open(tmp_path / "out.csv")) == rows + 1


def test_example_in_the_format_document_reads(tmp_path):
    document = Path(__file__).resolve().parents[2] / "docs" / "recording-format.md"
    if not document.is_file():
        pytest.skip(f"{document} not found")
    example = re.search(r"```\n(# bench test.*?)```", document.read_text(encoding="utf-8"), re.S).group(1)
    recording = read_recording(write_text(tmp_path, example))
    assert recording.n_samples == 2
    assert np.isnan(recording.mag[1]).all() and np.isfinite(recording.mag[0]).all()
    assert np.array_equal(recording.temperature_c, [24.5, 24.5])


# --------------------------------------------------------------------------- malformed files


def test_empty_file(tmp_path):
    expect_error(write_text(tmp_path, ""), "empty file")
    expect_error(write_text(tmp_path, "\n  \n", "blank.csv"), "empty file")


def test_only_comments(tmp_path):
    expect_error(write_text(tmp_path, "# nothing here\n"), "no header row")


def test_header_without_samples(tmp_path):
    error = expect_error(write_text(tmp_path, HEADER + "\n"), "no samples")
    assert error.line == 1


def test_missing_required_columns(tmp_path):
    path = write_text(tmp_path, "t_s,gyro_x,gyro_y,accel_x,accel_y,accel_z\n0,0,0,0,0,9.81\n")
    expect_error(path, f"{path}:1:", "gyro_z")


def test_unknown_or_misspelt_column(tmp_path):
    path = write_text(tmp_path, HEADER + ",mag_X,mag_y,mag_z\n" + ROW + ",1,2,3\n")
    expect_error(path, ":1:", "column 'mag_X'", "unknown column")


def test_duplicate_column(tmp_path):
    expect_error(write_text(tmp_path, HEADER + ",gyro_x\n" + ROW + ",1\n"), ":1:", "column 'gyro_x'", "twice")


def test_incomplete_mag_group_in_header(tmp_path):
    expect_error(write_text(tmp_path, HEADER + ",mag_x,mag_y\n" + ROW + ",1,2\n"), ":1:", "mag_z")


def test_non_numeric_cell_names_line_and_column(tmp_path):
    path = write_text(tmp_path, f"{HEADER}\n{ROW}\n0.02,0.1,abc,0.3,0,0,9.81\n")
    error = expect_error(path, f"{path}:3:", "column 'gyro_y'", "'abc' is not a number")
    assert (error.line, error.column) == (3, "gyro_y")


def test_non_numeric_cell_line_number_counts_comments_and_blank_lines(tmp_path):
    path = write_text(tmp_path, f"# note\n{HEADER}\n\n{ROW}\n# more\n0.02,0.1,0.2,0.3,0,0,x9\n")
    expect_error(path, f"{path}:6:", "column 'accel_z'")


def test_wrong_cell_count(tmp_path):
    path = write_text(tmp_path, f"{HEADER}\n{ROW}\n{ROW},7\n{ROW}\n")
    expect_error(path, f"{path}:3:", "8 cells", "header has 7")
    path = write_text(tmp_path, f"{HEADER}\n0.01,0.1,0.2\n{ROW}\n", "short.csv")
    expect_error(path, f"{path}:2:", "3 cells")


def test_truncated_last_line(tmp_path):
    path = write_text(tmp_path, f"{HEADER}\n{ROW}\n0.02,0.1,0.2,0.3,0,0,9.81")
    expect_error(path, f"{path}:3:", "truncated last line")
    path = write_text(tmp_path, f"{HEADER}\n{ROW}\n0.02,0.1,0.2,0.", "short.csv")
    expect_error(path, f"{path}:3:", "4 cells")


def test_empty_required_cell(tmp_path):
    path = write_text(tmp_path, f"{HEADER}\n{ROW}\n0.02,0.1,,0.3,0,0,9.81\n")
    expect_error(path, f"{path}:3:", "column 'gyro_y'", "is empty")


def test_non_finite_required_cell(tmp_path):
    path = write_text(tmp_path, f"{HEADER}\n0.02,0.1,0.2,0.3,1e999,0,9.81\n")
    expect_error(path, f"{path}:2:", "column 'accel_x'", "finite")


def test_partly_empty_mag_row(tmp_path):
    path = write_text(tmp_path, f"{HEADER_MAG}\n{ROW},1,2,3\n{ROW},,,\n{ROW},1,,3\n")
    expect_error(path, f"{path}:4:", "column 'mag_y'", "all empty")


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="recording not found"):
        read_recording(tmp_path / "nope.csv")
    with pytest.raises(RecordingError, match="folder"):
        read_recording(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "bin.csv"
    path.write_bytes(HEADER.encode() + b"\n\xff\xfe\n")
    expect_error(path, ":2:", "UTF-8")


# --------------------------------------------------------------------------- writing


def orientation_data(n=4):
    t = np.arange(n) * 0.01
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    diagnostics = {
        "at_rest": np.array([True, False, True, False][:n]),
        "bias": np.arange(3 * n, dtype=float).reshape(n, 3),
        "tilt_error_rad": np.array([0.1, np.nan, 0.3, 0.4][:n]),
        "mag_reference_count": np.arange(n, dtype=np.int64) + 7,
    }
    return t, quat, diagnostics


def test_write_orientations_layout(tmp_path):
    t, quat, diagnostics = orientation_data()
    path = write_orientations(tmp_path / "out.csv", t, quat, diagnostics)
    lines = path.read_text().splitlines()
    assert lines[0] == "t_s,qw,qx,qy,qz,at_rest,bias_x,bias_y,bias_z,tilt_error_rad,mag_reference_count"
    assert lines[1] == "0.0,1.0,0.0,0.0,0.0,1,0.0,1.0,2.0,0.1,7"
    assert lines[2].endswith(",,8")  # NaN diagnostic → empty cell
    assert len(lines) == 5
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]  # no temporary file left behind


def test_write_orientations_refuses_to_replace(tmp_path):
    t, quat, diagnostics = orientation_data()
    path = tmp_path / "out.csv"
    path.write_text("precious\n")
    with pytest.raises(FileExistsError, match="--force"):
        write_orientations(path, t, quat, diagnostics)
    assert path.read_text() == "precious\n"
    write_orientations(path, t, quat, diagnostics, overwrite=True)
    assert path.read_text().startswith("t_s,qw")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_write_orientations_never_overwrites_the_input(tmp_path):
    t, quat, _ = orientation_data()
    source = write_text(tmp_path, f"{HEADER}\n{ROW}\n")
    with pytest.raises(FileExistsError, match="input file"):
        write_orientations(source, t, quat, {}, overwrite=True, protected=[source])
    assert source.read_text() == f"{HEADER}\n{ROW}\n"


def test_write_orientations_checks_shapes_and_names(tmp_path):
    t, quat, _ = orientation_data()
    with pytest.raises(ValueError, match="quat_wxyz"):
        write_orientations(tmp_path / "a.csv", t, quat[:, :3])
    with pytest.raises(ValueError, match="rows"):
        write_orientations(tmp_path / "b.csv", t, quat, {"x": np.zeros(3)})
    with pytest.raises(ValueError, match="clashes"):
        write_orientations(tmp_path / "c.csv", t, quat, {"qw": np.zeros(4)})
    with pytest.raises(ValueError, match="column name"):
        write_orientations(tmp_path / "d.csv", t, quat, {"a,b": np.zeros(4)})
    assert list(tmp_path.iterdir()) == []


def test_missing_output_folder(tmp_path):
    t, quat, _ = orientation_data()
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_orientations(tmp_path / "no" / "out.csv", t, quat)


def test_interrupted_write_leaves_nothing(tmp_path):
    def broken(handle):
        handle.write("half a file")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        atomic_write(tmp_path / "x.csv", broken)
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "x.csv").write_text("old\n")
    with pytest.raises(RuntimeError):
        atomic_write(tmp_path / "x.csv", broken, overwrite=True)
    assert (tmp_path / "x.csv").read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]


def test_written_file_has_normal_permissions(tmp_path):
    t, quat, _ = orientation_data()
    path = write_orientations(tmp_path / "out.csv", t, quat)
    mask = os.umask(0)
    os.umask(mask)
    assert (path.stat().st_mode & 0o777) == (0o666 & ~mask)


def test_write_recording_refuses_partial_mag_rows(tmp_path):
    mag = np.ones((2, 3))
    mag[1, 0] = np.nan
    with pytest.raises(ValueError, match="mag rows"):
        write_recording(tmp_path / "r.csv", [0.0, 0.1], np.zeros((2, 3)), np.zeros((2, 3)), mag)
    with pytest.raises(ValueError, match="gyro"):
        write_recording(tmp_path / "r.csv", [0.0, 0.1], np.full((2, 3), np.nan), np.zeros((2, 3)))


# --------------------------------------------------------------------------- otolith track glue


def test_track_file_streams_the_same_orientations_as_the_batch(tmp_path):
    import otolith
    from otolith.recording import track_file

    session = otolith.simulate(seed=3, duration_s=2.0)
    source = write_recording(tmp_path / "in.csv", session["t_s"], session["gyro"], session["accel"], session["mag"])
    counts = track_file(source, tmp_path / "out.csv", predict_s=0.02, params={"position": "neck"})
    recording = read_recording(source)
    batch = otolith.track(recording.gyro, recording.accel, recording.mag, t_s=recording.t_s, predict_s=0.02,
                          position="neck")
    assert counts == batch["counts"]
    lines = (tmp_path / "out.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:12] == ["t_s", "qw", "qx", "qy", "qz", "pw", "px", "py", "pz",
                           "position_x", "position_y", "position_z"]
    assert header[12:] == list(otolith._otolith.ORIENTATION_DIAGNOSTICS)
    values = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1)
    assert np.array_equal(values[:, 0], recording.t_s)
    assert np.array_equal(values[:, 1:5], batch["quaternions"])
    assert np.array_equal(values[:, 5:9], batch["predicted"]["default"])
    assert np.array_equal(values[:, 9:12], batch["position"])
    assert np.array_equal(values[:, 12].astype(bool), batch["sample_skipped"])
    with pytest.raises(FileExistsError, match="--force"):
        track_file(source, tmp_path / "out.csv")
    with pytest.raises(FileExistsError, match="input file"):
        track_file(source, source, overwrite=True)
    assert read_recording(source).n_samples == 2000  # input untouched


@pytest.mark.parametrize("kind", ["fifo", "symlink", "folder", "device"])
def test_only_a_regular_file_is_ever_replaced(tmp_path, kind):
    target = tmp_path / "target"
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "symlink":
        (tmp_path / "real.csv").write_text("precious\n")
        target.symlink_to(tmp_path / "real.csv")
    elif kind == "folder":
        target.mkdir()
    else:
        target = Path("/dev/null")
    before = os.lstat(target)
    t, quat, _ = orientation_data()
    with pytest.raises((FileExistsError, IsADirectoryError), match="not a regular file|folder"):
        write_orientations(target, t, quat, overwrite=True)
    after = os.lstat(target)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)
    if kind == "symlink":
        assert (tmp_path / "real.csv").read_text() == "precious\n"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
