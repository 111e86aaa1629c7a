"""train.run_logs: a resumed run keeps its earlier parts' logs and reads back as one table."""

from train.run_logs import archive_logs, read_progress


def _progress(path, steps):
    path.write_text("time/total_timesteps,safety/lambda\n" + "".join(f"{s},{s / 100}\n" for s in steps))


def test_the_rows_an_interrupted_part_logged_past_its_checkpoint_are_dropped_as_retrained(tmp_path):
    _progress(tmp_path / "progress.csv", [100, 200, 300, 340])  # interrupted at 340, checkpoint at 300
    (tmp_path / "monitor.monitor.csv").write_text("#{}\nr,l,t\n1.0,10,0.5\n")
    part = archive_logs(tmp_path, resumed_at=300)
    assert part == tmp_path / "parts" / "0" and not (tmp_path / "progress.csv").exists()
    assert (part / "monitor.monitor.csv").read_text().endswith("1.0,10,0.5\n")
    _progress(tmp_path / "progress.csv", [400, 500])  # the second part, interrupted at 500, resumed at 400
    assert archive_logs(tmp_path, resumed_at=400) == tmp_path / "parts" / "1"
    _progress(tmp_path / "progress.csv", [500, 600])
    steps = [int(r["time/total_timesteps"]) for r in read_progress(tmp_path)]
    assert steps == [100, 200, 300, 400, 500, 600]


def test_a_run_without_logs_has_nothing_to_archive(tmp_path):
    assert archive_logs(tmp_path, resumed_at=100) is None and read_progress(tmp_path) == []
