"""The session log's Foxglove channels: read back with the ``mcap`` library, schema names, encodings and
fields as Foxglove's schemas have them, each message valid against its JSON schema."""

from __future__ import annotations

import json
import math

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from classic.types import Estimate, GpsFix, LaserScan, Pose2D
from deploy.foxglove import SCHEMAS, FoxgloveTopics
from deploy.log import LogWriter
from deploy.virtual.run import run_virtual

FIELDS = {
    "foxglove.LocationFix": {"timestamp", "frame_id", "latitude", "longitude", "altitude", "position_covariance"},
    "foxglove.LaserScan": {"timestamp", "frame_id", "pose", "start_angle", "end_angle", "ranges", "intensities"},
    "foxglove.FrameTransform": {"timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"},
    "foxglove.PoseInFrame": {"timestamp", "frame_id", "pose"},
}


def read_mcap(path) -> dict[str, list[tuple[str, str, str, dict]]]:
    """topic -> [(schema name, schema encoding, message encoding, message)] read with mcap's reader."""
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            data = json.loads(message.data)
            jsonschema.validate(data, json.loads(schema.data))
            out.setdefault(channel.topic, []).append((schema.name, schema.encoding, channel.message_encoding, data))
    return out


def test_topics_written_by_hand_read_back_with_their_schemas(tmp_path):
    path = tmp_path / "fox.mcap"
    log = LogWriter(path, threaded=False)
    topics = FoxgloveTopics(log, lambda fix: 1.5)
    fix = GpsFix(t_s=1.0, lat_deg=45.5, lon_deg=-73.6, alt_m=40.0, quality=1, fix_mode=3, num_sats=8, hdop=0.9)
    angles = np.deg2rad(np.arange(181.0))
    ranges = np.full(181, 3.0)
    ranges[10] = np.nan
    scan = LaserScan(0.9, angles, ranges, 8.0)
    est = Estimate(1.0, Pose2D(2.0, 3.0, math.pi / 2))
    topics.write(1.0, fix, scan, est, Pose2D(2.1, 3.0, math.pi / 2))
    topics.write(1.1, fix, scan, est, None)  # same fix and scan: not written again
    log.close()
    got = read_mcap(path)
    assert {t: len(v) for t, v in got.items() if t in SCHEMAS} == {
        "/gps/fix": 1,
        "/laser/scan": 1,
        "/tf": 2,
        "/pose/estimate": 2,
        "/pose/true": 1,
    }
    for topic in SCHEMAS:
        name, schema_enc, msg_enc, data = got[topic][0]
        assert (schema_enc, msg_enc) == ("jsonschema", "json") and set(data) >= FIELDS[name]
    gps = got["/gps/fix"][0][3]
    assert (gps["latitude"], gps["longitude"], gps["position_covariance"][0]) == (45.5, -73.6, 2.25)
    las = got["/laser/scan"][0][3]
    assert las["start_angle"] == pytest.approx(-math.pi / 2) and las["end_angle"] == pytest.approx(math.pi / 2)
    assert las["ranges"][10] is None and las["ranges"][0] == 3.0  # unknown beam: null
    assert las["timestamp"] == {"sec": 0, "nsec": 900_000_000}
    tf = got["/tf"][0][3]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("map", "base_link")
    assert tf["rotation"]["z"] == pytest.approx(math.sqrt(0.5)) and tf["translation"]["x"] == 2.0


def test_a_virtual_deployment_log_has_the_chair_on_the_map_with_its_scan(tmp_path):
    s = run_virtual(tmp_path, duration_s=6.0, lockstep=True)
    got = read_mcap(s["log"])
    names = {topic: msgs[0][0] for topic, msgs in got.items()}
    assert names["/gps/fix"] == "foxglove.LocationFix" and names["/laser/scan"] == "foxglove.LaserScan"
    assert names["/tf"] == "foxglove.FrameTransform" and names["/pose/true"] == "foxglove.PoseInFrame"
    assert names["/frame"] == "wheelnav.Frame"  # beside the wheelnav channels
    assert len(got["/gps/fix"]) >= 20 and len(got["/laser/scan"]) >= 30  # 5 Hz and 10 Hz over ~4 s of data
    est, true = got["/pose/estimate"][-1][3]["pose"]["position"], got["/pose/true"][-1][3]["pose"]["position"]
    assert math.hypot(est["x"] - true["x"], est["y"] - true["y"]) < 3.0  # the estimate near the truth
