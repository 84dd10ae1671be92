"""Figures keep their words apart: srg.files.save_figure gives a title, a figure-wide legend and
a caption the room their lines take, at any width, so none covers an axis or its labels."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402

from srg.files import save_figure  # noqa: E402

CAPTION = ("Solid: this simulation; band: its 95% interval at each exposure (Wilson, TSR at the episodes, GSR "
           "at its attempts' effective size with an episode's attempts as one cluster); dotted: its AVG. ") * 2


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.parametrize("width", [3.7, 15.3])
def test_title_legend_and_caption_cover_no_axes(tmp_path, width):
    fig, axes = plt.subplots(2, 1, figsize=(width, 6.4), squeeze=False)
    for ax in axes[:, 0]:
        ax.plot([10, 170], [0, 100], label="mujoco (95% band)")
        ax.axhline(50, ls=":", label="mujoco AVG")
        ax.set_title("DP TSR: AVG 52 (paper 42)")
        ax.set_xlabel("exposure (ms)")
        ax.set_ylabel("TSR (%)")
    path = tmp_path / "figure.png"
    save_figure(fig, path, "PickBig: each model in its own simulator and in the other, preset cpu", CAPTION,
                legend=axes[0][0].get_legend_handles_labels())
    assert path.stat().st_size > 0
    renderer = FigureCanvasAgg(fig).get_renderer()  # closed by save_figure: measure it again
    words = [t.get_window_extent(renderer) for t in fig.texts] + [lg.get_window_extent(renderer) for lg in fig.legends]
    assert len(words) == 3  # title, caption, legend
    whole = fig.bbox
    for box in words:
        assert whole.x0 - 1 <= box.x0 and box.y0 >= whole.y0 - 1 and box.y1 <= whole.y1 + 1, "cut off"
    for ax in axes[:, 0]:
        for box in words:
            assert not _overlap(box, ax.get_tightbbox(renderer)), "covers an axis, its title or its labels"
