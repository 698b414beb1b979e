"""The figure helpers shared by every figure module, and a mode shape's refusal of an analysis of no finger."""
import pytest

from handarm_ros.core import load_model, modal
from handarm_ros.plots import DPI, new_figure, style_axes
from handarm_ros.vibration_plots import mode_shape

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_new_figure_draws_on_its_own_agg_canvas(tmp_path):
    fig = new_figure((4.0, 3.0))
    assert type(fig.canvas).__name__ == "FigureCanvasAgg"
    assert tuple(fig.get_size_inches()) == (4.0, 3.0) and fig.dpi == DPI
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [2.0, 3.0])
    style_axes(ax, "q [rad]")
    assert (ax.get_ylabel(), ax.get_xlabel()) == ("q [rad]", "t [s]")
    style_axes(ax, "f [Hz]", None)  # no x label asked: the one there stays
    assert ax.get_xlabel() == "t [s]" and ax.get_ylabel() == "f [Hz]"
    fig.savefig(tmp_path / "f.png", dpi=DPI)
    assert (tmp_path / "f.png").read_bytes()[:8] == PNG_MAGIC


def test_a_mode_shape_of_the_whole_hand_is_refused_with_the_reason(tmp_path):
    model = load_model()
    result = modal.analyse_pose(model, modal.hand_pose(model, False), scope="hand", count=2)
    assert result.finger is None
    with pytest.raises(ValueError, match="^a mode shape is drawn from the analysis of one finger, not of the hand$"):
        mode_shape(tmp_path / "m.png", model, result, 0)
    assert not (tmp_path / "m.png").exists()
