"""Grasps drawn for people, and a click-to-label view for notebooks (matplotlib events).

``draw_grasps`` puts grasp rectangles on a matplotlib axis (the CLI's PNGs use it too).
``LabelingView`` shows a scene with its candidates: a left click proposes the ``n_nearest``
candidates closest to the click (highlighted, the closest selected); a double click marks the
candidate nearest to it positive and a right click negative, and keys act on the proposed ones --
``p`` positive, ``n`` negative, ``right``/``tab`` the next proposed one. Each mark is appended to
the label store (``lgps_jax.labels``). It works with any interactive matplotlib backend; in Jupyter,
``%matplotlib widget`` needs the ``ipympl`` package (not a dependency). Its handlers are plain
methods, so the same flow runs without a GUI (``click(x, y)``, ``mark(positive)``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lgps_jax.geometry import DEFAULT_HEIGHT, grasp_to_rect
from lgps_jax.labels import Label, append_label, make_label


def as_grasps(poses: np.ndarray, opening: float) -> np.ndarray:
    """Candidate poses ``(N, 3)`` [x, y, theta] -> grasps ``(N, 5)`` with one opening and the default height."""
    poses = np.asarray(poses, np.float32).reshape(-1, 3)
    return np.concatenate([poses, np.full((len(poses), 1), opening, np.float32),
                           np.full((len(poses), 1), DEFAULT_HEIGHT, np.float32)], axis=1)


def draw_grasps(ax, grasps: np.ndarray, color="lime", linewidth: float = 1.5, jaw_color="red", **kwargs):
    """Draws grasps ``(N, 5)`` as rectangles on ``ax``; the jaw sides in ``jaw_color``. Returns the artists.

    ``color``: one colour name, or a sequence of ``N`` colours (e.g. a colormap of scores).
    """
    from matplotlib.collections import LineCollection

    rects = grasp_to_rect(np.asarray(grasps, np.float32).reshape(-1, 5))  # (N, 4, 2)
    # p0 -> p1 and p2 -> p3 run along the closing axis; p1 -> p2 and p3 -> p0 are the jaws.
    along = np.concatenate([rects[:, [0, 1]], rects[:, [2, 3]]])
    jaws = np.concatenate([rects[:, [1, 2]], rects[:, [3, 0]]])
    colors = color if isinstance(color, str) else list(color) * 2
    a = ax.add_collection(LineCollection(along, colors=colors, linewidths=linewidth, **kwargs))
    b = ax.add_collection(LineCollection(jaws, colors=jaw_color, linewidths=linewidth, **kwargs))
    return a, b


class LabelingView:
    """Click-to-label on one scene; labels go to the store at ``store``.

    Args:
      ax: a matplotlib axis (its figure receives the events).
      rgb: ``(H, W, 3)`` uint8 image; ``scene``: the scene's RGB path (the label's ``scene`` field).
      candidates: ``(N, 3)`` poses; ``opening``: the opening (px) a marked candidate gets.
    """

    def __init__(self, ax, rgb: np.ndarray, scene: str | os.PathLike, candidates: np.ndarray, store: str | os.PathLike,
                 opening: float = 40.0, who: str = "notebook", n_nearest: int = 3):
        candidates = np.asarray(candidates, np.float32).reshape(-1, 3)
        if len(candidates) == 0:
            raise ValueError(f"LabelingView: no candidates for scene {scene}; expected at least one")
        self.ax, self.scene, self.store, self.who = ax, str(scene), Path(store), who
        self.grasps = as_grasps(candidates, opening)
        self.n_nearest = n_nearest
        self.proposed: np.ndarray = np.zeros(0, int)
        self.selected: int | None = None
        self.labels: list[Label] = []
        self._highlight = ()
        ax.imshow(rgb)
        ax.scatter(candidates[:, 0], candidates[:, 1], s=4, c="yellow")
        ax.set_title("click: nearest grasps; double click: positive; right click: negative; "
                     "p / n / tab on the proposed", fontsize=8)
        canvas = ax.figure.canvas
        self._connections = [canvas.mpl_connect("button_press_event", self._on_click),
                             canvas.mpl_connect("key_press_event", self._on_key)]

    def click(self, x: float, y: float) -> np.ndarray:
        """Proposes the candidates nearest to image point (x, y); returns their indices, closest first."""
        d = np.hypot(self.grasps[:, 0] - x, self.grasps[:, 1] - y)
        self.proposed = np.argsort(d)[: self.n_nearest]
        self.selected = int(self.proposed[0])
        self._redraw()
        return self.proposed

    def next(self) -> int | None:
        """Selects the next proposed candidate (cycling)."""
        if self.selected is None:
            return None
        i = (list(self.proposed).index(self.selected) + 1) % len(self.proposed)
        self.selected = int(self.proposed[i])
        self._redraw()
        return self.selected

    def mark(self, positive: bool) -> Label:
        """Writes the selected candidate to the store as a positive or negative label."""
        if self.selected is None:
            raise ValueError("LabelingView.mark: no candidate selected; click near a grasp first")
        label = make_label(self.scene, self.grasps[self.selected], positive, who=self.who)
        append_label(self.store, label)
        self.labels.append(label)
        draw_grasps(self.ax, self.grasps[self.selected][None], color="cyan" if positive else "magenta", linewidth=2.5)
        self.ax.figure.canvas.draw_idle()
        return label

    def _redraw(self):
        for artist in self._highlight:
            artist.remove()
        others = [i for i in self.proposed if i != self.selected]
        self._highlight = (*draw_grasps(self.ax, self.grasps[others], color="white", linewidth=1.0),
                           *draw_grasps(self.ax, self.grasps[[self.selected]], color="lime", linewidth=2.0))
        self.ax.figure.canvas.draw_idle()

    def _on_click(self, event):
        if event.inaxes is not self.ax or event.xdata is None or event.button not in (1, 3):
            return
        # matplotlib delivers a double click as a click, then a click with dblclick set: the first
        # proposes, the second marks what it proposed.
        self.click(event.xdata, event.ydata)
        if event.button == 3 or event.dblclick:
            self._mark_or_say(event.button == 1)

    def _on_key(self, event):
        if event.key in ("p", "n"):
            self._mark_or_say(event.key == "p")
        elif event.key in ("tab", "right"):
            self.next()

    def _mark_or_say(self, positive: bool) -> None:
        try:
            self.mark(positive)
        except ValueError as e:  # a duplicate or nothing selected: say so on the figure, keep going
            self.ax.set_title(str(e).replace(f"{self.store}: ", "")[:120], fontsize=8)
            self.ax.figure.canvas.draw_idle()
