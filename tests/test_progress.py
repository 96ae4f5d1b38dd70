"""The one progress-bar rule: few refreshes however fast the loop (a flood of widget messages fails
nbval's cells), and a caller may still ask for its own interval."""
import io
import time

from e2e_course.progress import REFRESH_S, progress_bar


def refreshes(**options) -> int:
    out = io.StringIO()
    t_end = time.perf_counter() + 0.3
    with progress_bar(total=None, file=out, **options) as bar:
        while time.perf_counter() < t_end:
            bar.update(1)
    return out.getvalue().count("\r")


def test_fast_loop_refreshes_at_most_once_a_second():
    assert REFRESH_S >= 1.0
    assert refreshes() <= 3            # the first draw, perhaps one refresh, the final one


def test_caller_interval_wins():
    assert refreshes(mininterval=0, miniters=1) > 100
