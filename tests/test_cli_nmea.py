"""``wheelnav nmea``: summary, --json, --csv, stdin, a pyserial loop:// port, and error exits."""

from __future__ import annotations

import csv
import io
import itertools
import json
import sys
import threading

import pytest
import serial

from classic.gps.geo import distance_m
from classic.gps.nmea import read_nmea_file
from wheelnav.cli import main


@pytest.fixture
def haicom(shared_data):
    return shared_data / "nmea" / "haicom-305N.log"


def _track_m(fixes) -> float:
    pts = [(f.lat_deg, f.lon_deg) for f in fixes if f.has_fix]
    return sum(distance_m(*a, *b) for a, b in itertools.pairwise(pts))


def test_json_summary(haicom, capsys):
    assert main(["nmea", str(haicom), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"fixes", "epochs", "rejected", "first_fix", "last_fix", "track_length_m"}
    assert out["epochs"] == 74 and out["fixes"] == 68
    assert out["rejected"] == {"checksum": 0, "no_checksum": 0, "parse": 0, "unknown": 0, "too_long": 0, "garbage": 0}
    fixes, _ = read_nmea_file(haicom)
    assert out["track_length_m"] == pytest.approx(_track_m(fixes))
    assert 40.0 < out["track_length_m"] < 400.0  # west 5 m, south 10 m, back: GPS noise adds
    first = out["first_fix"]
    assert first["utc_s"] == 35584.802 and first["lat_deg"] == pytest.approx(-27.210866667, abs=1e-7)
    assert out["last_fix"]["utc_s"] == 35655.787 and out["last_fix"]["quality"] == 1


def test_table_counts_rejects_and_epe(shared_data, capsys):
    assert main(["nmea", str(shared_data / "nmea" / "garmin48.log")]) == 0
    text = capsys.readouterr().out
    assert "epochs           14" in text and "checksum 1" in text
    assert "EPE (m)          min 12.00" in text  # PGRME EPE values 12.0 .. 12.6 in the log
    assert "HDOP             min 2.10" in text


def test_csv_one_row_per_epoch(shared_data, tmp_path, capsys):
    out = tmp_path / "fixes.csv"
    log = shared_data / "nmea" / "garmin15x.log"
    assert main(["nmea", str(log), "--csv", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    fixes, _ = read_nmea_file(log)
    assert len(rows) == len(fixes) == 7
    assert [float(r["lat_deg"]) for r in rows] == [f.lat_deg for f in fixes]
    assert rows[0]["epe_m"] == "42.4" and rows[0]["date"] == "2022-10-18"


def test_stdin_with_garbage(shared_data, monkeypatch, capsys):
    data = b"\x00\xff noise\r\n" + (shared_data / "nmea" / "garmin17n.log").read_bytes() + b"$GPGGA,1*00\n"
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    assert main(["nmea", "-", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["epochs"] == 2 and out["fixes"] == 2
    assert out["rejected"]["garbage"] == 1 and out["rejected"]["checksum"] == 1


def test_serial_loop_port(shared_data, monkeypatch, capsys):
    """pyserial's loop:// echoes what is written: feed it a log, read for 1 s."""
    log = (shared_data / "nmea" / "ublox-lea-5h.log").read_bytes()
    real = serial.serial_for_url

    def preloaded(url, **kwargs):
        port = real(url, **kwargs)
        # loop:// buffers only 4 KiB: write from a thread while the command reads
        threading.Thread(target=port.write, args=(log,), daemon=True).start()
        return port

    monkeypatch.setattr(serial, "serial_for_url", preloaded)
    assert main(["nmea", "--port", "loop://", "--baud", "9600", "--duration", "1.0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    fixes, _ = read_nmea_file(shared_data / "nmea" / "ublox-lea-5h.log")
    assert out["epochs"] == len(fixes) == 20
    assert out["last_fix"]["lat_deg"] == fixes[-1].lat_deg


@pytest.mark.parametrize(
    "argv",
    [
        ["nmea", "/nonexistent/file.log"],
        ["nmea", "--port", "/dev/does-not-exist-wheelnav", "--duration", "0.1"],
        ["nmea"],
    ],
)
def test_bad_source_exits_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wheelnav nmea: error:")
