"""The progress bar's rate is the summaries' figure: items done over the time since the task started."""

from __future__ import annotations

from rich.progress import Progress

from sdgdepth_cli.cli.progress import RateColumn


def test_the_rate_is_items_over_elapsed_time_not_a_recent_window():
    now = [0.0]
    progress = Progress(get_time=lambda: now[0], speed_estimate_period=300)
    task = progress.add_task("infer", total=10)
    now[0] = 0.1
    progress.advance(task)  # a quick first frame (skipped or tiny)
    now[0] = 10.1
    progress.advance(task)  # then one that took ten seconds
    assert RateColumn("frames").render(progress.tasks[0]).plain == "0.20 frames/s"  # 2 frames in 10.1 s


def test_no_rate_before_the_first_item():
    progress = Progress(get_time=lambda: 5.0)
    task = progress.add_task("infer", total=3)
    assert RateColumn("frames").render(progress.tasks[task]).plain == ""
