"""Learning curves: scalars reach the CSV (line by line) and TensorBoard, and read back."""

from __future__ import annotations

from agents.logger import CSV_NAME, NullLogger, RunLogger, read_scalars


def test_scalars_round_trip_through_the_csv_and_a_resumed_run_appends(tmp_path):
    lines = []
    with RunLogger(tmp_path / "logs", echo=lines.append) as logger:
        logger.scalar("ddpg/episode_return", 1.5, 10)
        logger.scalar("ddpg/episode_return", -0.25, 20)
        logger.info("hello")
        assert read_scalars(tmp_path / "logs") == {"ddpg/episode_return": [(10, 1.5), (20, -0.25)]}  # flushed
    with RunLogger(tmp_path / "logs") as logger:  # a resumed run: no second header
        logger.scalar("al_irl/t", 0.1 + 0.2, 3)
        logger.info("dropped: no echo")
    assert read_scalars(tmp_path / "logs") == {
        "ddpg/episode_return": [(10, 1.5), (20, -0.25)],
        "al_irl/t": [(3, 0.1 + 0.2)],  # repr keeps every bit
    }
    assert (tmp_path / "logs" / CSV_NAME).read_text().count("tag,step") == 1
    assert lines == ["hello"]
    assert logger.tensorboard and any(p.name.startswith("events.out.tfevents") for p in (tmp_path / "logs").iterdir())


def test_a_symlinked_log_folder_is_written_through(tmp_path):
    (tmp_path / "link").symlink_to(tmp_path / "target", target_is_directory=True)
    with RunLogger(tmp_path / "link" / "logs") as logger:
        logger.scalar("x", 1.0, 0)
    assert read_scalars(tmp_path / "target" / "logs") == {"x": [(0, 1.0)]}


def test_the_null_logger_takes_everything():
    NullLogger().scalar("x", 1.0, 0)
    NullLogger().info("x")
