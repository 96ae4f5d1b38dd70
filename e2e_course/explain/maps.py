"""Where the model looks, on the course's frames (notebook 06, ``e2e-course explain``, ``drive --saliency``).

:mod:`e2e_course.explain.methods` turns pre-processed tensors into maps; this stage module joins it to
the course: frames chosen from a dataset or rendered while the scripted expert drives the
dashcam (each with its per-pixel class map and the expert's strategy), a checkpoint's model
with its own pre-processing (:class:`Explainer`), the map drawn over the whole frame for videos
and failure galleries, and the share of saliency on each scene class per strategy.

Class maps go through exactly the crop and resize of the frame (:func:`explain.crop_class_map`
with the checkpoint's :class:`~e2e_course.data.preprocess.PreprocessConfig`), so a map pixel and a
class pixel always sit on the same spot of the model input.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import cv2
import numpy as np
import torch

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..data.dataset import dataset_view, open_dataset
from ..data.preprocess import PreprocessConfig, preprocess_batch
from ..drive.backends import make_backend
from ..drive.drivers.expert import ExpertDriver, parse_mix
from ..drive.loop import Observer, StopWhen, run_episode
from ..learn.checkpoint import load_model
from ..learn.models import DISPLAY_NAMES
from ..plotting import pyplot
from ..presets import get_preset
from ..sim.dashcam import CLASSES, SKY
from .methods import (
    METHODS,
    MIN_MAP_ROWS,
    OUTPUTS,
    ExplainError,
    RandomizationCheck,
    conv_stack,
    crop_class_map,
    gradcam_layer,
    map_grid,
    overlay,
    randomization_check,
    saliency,
    saliency_by_class,
)

METHOD_LABELS = {"vbp": "VisualBackProp", "gradcam": "Grad-CAM", "occlusion": "occlusion"}
# The expert's three strategies, in the order the notebook reports them, and how it names them.
GROUPS = ("lane_center", "recovery", "braking")
GROUP_LABELS = {"lane_center": "lane keeping", "recovery": "recovery", "braking": "braking", "all": "all frames"}
# The scene classes the question "where does it look" is about (the bonnet is off by default).
SHARE_CLASSES = ("marking", "road", "vehicle", "sky", "grass", "shoulder")
# `e2e-course explain`'s default ("auto"): the first of these whose randomisation check passes on
# the model at hand. VisualBackProp is left out: on the course's models it fails that check.
AUTO_ORDER = ("gradcam", "occlusion")
OUTSIDE_DIM = 0.45           # brightness of the frame outside the crop in an overlay: the model never sees it


def check_method(method: str, option: str = "--method") -> str:
    """``method`` if it is one of :data:`explain.METHODS`, else an error naming ``option``."""
    if method not in METHODS:
        raise ExplainError(f"{option} {method!r} unknown; expected one of {', '.join(METHODS)}")
    return method


def check_output(output, option: str = "--output") -> int:
    """``"steering"``/``"throttle"`` (or 0/1) -> the model output index, else an error naming ``option``."""
    if isinstance(output, str) and output in OUTPUTS:
        return OUTPUTS.index(output)
    if not isinstance(output, bool) and output in range(len(OUTPUTS)):
        return int(output)
    raise ExplainError(f"{option} {output!r} unknown; expected one of {', '.join(OUTPUTS)}")


# ---------------------------------------------------------------- frames

@dataclass
class FrameSet:
    """Frames to explain (notebook 06): RGB frames, the expert's strategy and controls of each,
    and, for rendered dashcam frames, the class map of each (codes index ``dashcam.CLASSES``).

    ``shifted``: the same instants seen from a camera ``shift_m`` to the right (a lane that
    moved: the relevant change of the input-sensitivity check), when asked for.
    """
    frames: np.ndarray                       # (N, H, W, 3) uint8
    strategies: np.ndarray                   # (N,) str
    controls: np.ndarray                     # (N, 2) steering, throttle in paper units (the label)
    view: str
    source: str
    class_maps: np.ndarray | None = None     # (N, H, W) uint8
    shifted: np.ndarray | None = None        # (N, H, W, 3) uint8
    shift_m: float = 0.0
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.frames)

    def subset(self, indices) -> FrameSet:
        indices = np.asarray(indices, dtype=np.int64)
        pick = (lambda a: None if a is None else a[indices])
        return FrameSet(self.frames[indices], self.strategies[indices], self.controls[indices], self.view,
                        self.source, pick(self.class_maps), pick(self.shifted), self.shift_m, dict(self.extra))

    def pick(self, n: int) -> FrameSet:
        """``n`` frames spread over the strategies and over time (see :func:`pick_indices`)."""
        return self.subset(pick_indices(self.strategies, n))

    def group(self, name: str) -> FrameSet:
        """The frames of one strategy (``"all"``: every frame)."""
        return self if name == "all" else self.subset(np.flatnonzero(self.strategies == name))


def pick_indices(strategies, n: int) -> np.ndarray:
    """Indices of ``n`` frames taken in turn from each strategy (lane keeping, recovery, braking,
    then any other), each strategy's picks evenly spaced over its frames; sorted."""
    strategies = np.asarray(strategies)
    if n < 1:
        raise ExplainError(f"--frames must be at least 1, got {n}")
    present = [g for g in GROUPS if (strategies == g).any()] + \
        sorted(set(strategies.tolist()) - set(GROUPS))
    pools = {g: np.flatnonzero(strategies == g) for g in present}
    counts = dict.fromkeys(present, 0)
    for k in range(min(n, len(strategies))):
        open_ = [g for g in present if counts[g] < len(pools[g])]
        counts[open_[k % len(open_)]] += 1
    picks = [pools[g][np.linspace(0, len(pools[g]) - 1, counts[g]).round().astype(int)] for g in present if counts[g]]
    return np.sort(np.concatenate(picks)) if picks else np.zeros(0, np.int64)


def frames_from_dataset(dataset, n: int) -> FrameSet:
    """``n`` frames of a recorded dataset (a folder or an opened one), spread over its strategies.
    Recorded datasets keep no class maps: saliency by class needs :func:`drive_expert`."""
    ds = open_dataset(dataset) if not hasattr(dataset, "frames_at") else dataset
    idx = pick_indices(ds.strategies, n)
    return FrameSet(ds.frames_at(idx), ds.strategies[idx], ds.controls[idx].astype(np.float32),
                    dataset_view(ds.manifest), f"dataset {ds.root.name}", extra={"indices": idx.tolist()})


class ClassMapObserver(Observer):
    """Keeps every ``every``-th frame of a drive with its class map, the driver's strategy and its
    label, until each strategy of ``wanted`` (name -> frames) has its frames (notebook 06).

    The class map of a frame is rendered by the dashcam ``view`` at the instant of that frame
    (after the step that led to it), and kept only if the view renders exactly the frame the
    driver saw; ``shift_m`` also renders the same instant from a camera moved sideways. A
    top-down view has no class maps: its frames are kept without them.
    """

    def __init__(self, view, wanted: dict, every: int = 5, shift_m: float = 0.0):
        self.view, self.wanted, self.every, self.shift_m = view, dict(wanted), max(1, int(every)), float(shift_m)
        self.labels = hasattr(view, "renderer")          # the dashcam knows each pixel's class
        if shift_m and not self.labels:
            raise ExplainError("shift_m moves the dashcam sideways: drive with the dashcam view")
        self.rows: list[tuple] = []
        self.counts = dict.fromkeys(self.wanted, 0)
        self._pending, self._k = None, 0

    @property
    def done(self) -> bool:
        return all(self.counts[g] >= n for g, n in self.wanted.items())

    def _render(self):
        if not self.labels:
            return self.view.render(), None, None
        frame, labels = self.view.render(labels=True)
        shifted = self.view.render(shift_m=self.shift_m) if self.shift_m else None
        return frame, labels, shifted

    def episode_start(self, summary, obs) -> None:
        self._k = 0
        self._pending = self._render()

    def step(self, obs, decision, next_obs) -> None:
        pending, self._pending = self._pending, None
        g = decision.strategy
        wanted = self.counts.get(g, 0) < self.wanted.get(g, 0)
        # after a reset of the car (a failure) the frame seen is not the one rendered: skipped
        if pending is not None and wanted and np.array_equal(pending[0], obs.frame):
            self.rows.append((obs.frame, pending[1], pending[2], g, decision.target))
            self.counts[g] += 1
        self._k += 1
        if self._k % self.every == 0 and not self.done:
            self._pending = self._render()


EXPERT_DRIVE_EPISODES = 8      # drive_expert stops after this many episodes, whatever it has


def drive_expert(seed: int = 0, per_strategy: int = 8, every: int = 5, mix=None, scenario: dict | None = None,
                 preset=None, shift_m: float = 0.0, view: str = "dashcam") -> FrameSet:
    """Frames of the scripted expert's drive, with class maps on the dashcam (notebook 06,
    ``e2e-course explain --seed``): the expert (its default 45/20/35 mix) drives the highway
    backend from ``seed`` on, and every ``every``-th frame is kept, with the class map the view
    renders for it, until each of lane keeping, recovery and braking has ``per_strategy`` frames.

    Episodes last the preset's collection episode and cycle through the start lanes; at most
    :data:`EXPERT_DRIVE_EPISODES` are driven, so a strategy the mix leaves out ends the drive with
    fewer frames.
    """
    p = get_preset(preset)
    mix = parse_mix(mix)
    wanted = {g: per_strategy for g in GROUPS if mix[g] > 0}
    backend = make_backend("highway", scenario={"vehicles_count": p.vehicles_count, **(scenario or {})}, view=view)
    try:
        observer = ClassMapObserver(backend.task.view, wanted, every, shift_m)
        driver = ExpertDriver(mix=mix, seed=seed)
        for episode in range(EXPERT_DRIVE_EPISODES):
            backend.start_lane = episode % backend.lanes_count
            run_episode(backend, driver, [observer, StopWhen(lambda: observer.done)], seed=seed + episode,
                        episode=episode, duration=p.episode_seconds, on_failure="stop")
            if observer.done:
                break
    finally:
        backend.close()
    if not observer.rows:
        raise ExplainError(f"the expert's drive from seed {seed} kept no frame (every={every})")
    frames, maps, shifted, groups, labels = zip(*observer.rows)
    controls = np.array([[c.steering, c.throttle] for c in labels], np.float32)
    return FrameSet(np.stack(frames), np.array(groups), controls, backend.view, f"expert drive from seed {seed}",
                    np.stack(maps) if observer.labels else None, np.stack(shifted) if shift_m else None, float(shift_m))


def recolour_sky(frames: np.ndarray, class_maps: np.ndarray, rgb=(150, 120, 200)) -> np.ndarray:
    """The frames with every sky pixel painted ``rgb``: a change the driving should not depend on
    (the irrelevant change of the input-sensitivity check, notebook 06)."""
    out = np.array(frames, copy=True)
    out[np.asarray(class_maps) == SKY] = np.asarray(rgb, np.uint8)
    return out


# ---------------------------------------------------------------- a model and its pre-processing

@contextmanager
def torch_threads(n: int | None):
    """torch uses ``n`` threads inside (None: as it is), the count before restored after."""
    before = torch.get_num_threads()
    if n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class Explainer:
    """A course model with its checkpoint's pre-processing, explained by one ``method`` (notebook 06).

    ``maps(frames)``: (N, 66, 200) maps of the model input; ``overlay(frame)`` (also the object
    itself, called): the frame with the map drawn over the region the model sees and the rest
    dimmed, the size of the frame, as :class:`~e2e_course.drive.video.VideoObserver` and
    :class:`~e2e_course.evaluation.metrics.FailureGallery` take it. ``threads``: torch threads while it
    computes (PilotNet at batch 1 runs best on one, as the model driver does).
    """

    def __init__(self, model, config, method: str = "vbp", output=0, name: str | None = None,
                 threads: int | None = None, batch: int = 16):
        self.model, self.config = model.eval(), config
        self.method, self.output = check_method(method), check_output(output)
        self.name, self.threads, self.batch = name or type(model).__name__, threads, int(batch)
        if self.method != "occlusion":
            conv_stack(model)            # fails now, with the reason, for a model without conv layers
        self._layer = None

    @classmethod
    def from_checkpoint(cls, path, method: str = "vbp", output=0, device="cpu") -> Explainer:
        model, meta = load_model(path, device=device)
        kind = meta["model_kind"]
        return cls(model, PreprocessConfig.from_dict(meta["preprocess"]), method, output, kind,
                   threads=1 if kind == "pilotnet" else None)

    @classmethod
    def from_driver(cls, driver, method: str = "vbp", output=0) -> Explainer:
        """The model a :class:`~e2e_course.drive.drivers.model.ModelDriver` drives with, and its threads."""
        return cls(driver.model, driver.config, method, output, driver.kind, threads=driver.cpu_threads or None)

    # -- inputs and the region the model sees ------------------------------------------------
    def inputs(self, frames) -> torch.Tensor:
        frames = np.asarray(frames)
        device = next(self.model.parameters()).device
        return preprocess_batch(frames if frames.ndim == 4 else frames[None], self.config).to(device)

    def crop_box(self, frame_shape) -> tuple[int, int, int, int]:
        return self.config.crop_box(frame_shape)

    def seen(self, frames) -> np.ndarray:
        """The region of each frame the model sees, at the model input size (uint8 RGB), for display."""
        frames = np.asarray(frames)
        top, bottom, left, right = self.crop_box(frames.shape[-3:])
        size = (self.config.out_width, self.config.out_height)
        crops = frames[..., top:bottom, left:right, :]
        if crops.shape[-3:-1] == size[::-1]:
            return np.ascontiguousarray(crops)
        one = [cv2.resize(f, size, interpolation=cv2.INTER_AREA) for f in crops.reshape(-1, *crops.shape[-3:])]
        return np.stack(one).reshape(*crops.shape[:-3], *size[::-1], 3)

    def class_maps(self, class_maps) -> np.ndarray:
        """Full-frame class maps cropped and resized exactly as the frames are (model input size)."""
        class_maps = np.asarray(class_maps)
        top, bottom, left, right = self.crop_box(class_maps.shape[-2:])
        return crop_class_map(class_maps, top, bottom, left, right, self.config.out_height, self.config.out_width)

    # -- maps -----------------------------------------------------------------------------
    def layers_for(self, method: str, x) -> list | None:
        """The layers ``method`` reads: Grad-CAM's layer, found once on ``x`` (each call would
        otherwise run the model once more to find it); None for the others."""
        if method != "gradcam":
            return None
        self._layer = self._layer or gradcam_layer(self.model, x[:1])
        return [self._layer]

    def map_grid(self, x, method: str | None = None) -> tuple[int, int]:
        """(rows, columns) that ``method``'s map resolves (:func:`explain.map_grid`)."""
        method = method or self.method
        return map_grid(self.model, x, method, layers=self.layers_for(method, x))

    def layer_name(self, x, method: str | None = None) -> str | None:
        """The dotted name of the layer Grad-CAM reads (None for the other methods)."""
        layers = self.layers_for(method or self.method, x)
        return None if layers is None else next(n for n, m in self.model.named_modules() if m is layers[0])

    def with_method(self, method: str) -> Explainer:
        """The same model, pre-processing and threads, explained by ``method``."""
        return Explainer(self.model, self.config, method, self.output, self.name, self.threads, self.batch)

    def maps_of_inputs(self, x, method: str | None = None) -> np.ndarray:
        """(N, 66, 200) maps of pre-processed inputs ``x`` (:meth:`inputs`), ``batch`` at a time."""
        method = method or self.method
        layers = self.layers_for(method, x)
        with torch_threads(self.threads):
            return np.concatenate([saliency(self.model, x[i:i + self.batch], method, self.output, layers=layers)
                                   for i in range(0, len(x), self.batch)])

    def maps(self, frames, method: str | None = None) -> np.ndarray:
        """(N, 66, 200) maps in [0, 1] of (N, H, W, 3) frames (or one frame: (1, 66, 200))."""
        return self.maps_of_inputs(self.inputs(frames), method)

    def predict(self, frames) -> np.ndarray:
        """(N, 2) network outputs in paper units (steering x 100, throttle x 60; no gain, no cap)."""
        with torch_threads(self.threads), torch.no_grad():
            y = self.model(self.inputs(frames)).float().cpu().numpy()
        return y * np.array([STEERING_MAX, THROTTLE_MAX], np.float32)

    # -- display ------------------------------------------------------------------------------
    def overlay(self, frame: np.ndarray, saliency_map=None, alpha: float = 0.5) -> np.ndarray:
        """The frame with the map in a colour map over the region the model sees and the rest dimmed."""

        frame = np.asarray(frame)
        if saliency_map is None:
            saliency_map = self.maps(frame)[0]
        top, bottom, left, right = self.crop_box(frame.shape)
        out = cv2.convertScaleAbs(frame, alpha=OUTSIDE_DIM)
        out[top:bottom, left:right] = overlay(np.ascontiguousarray(frame[top:bottom, left:right]), saliency_map, alpha)
        return out

    __call__ = overlay


# ---------------------------------------------------------------- saliency by class and strategy

@dataclass(frozen=True)
class Shares:
    """Saliency by class of one model and method on a :class:`FrameSet` (notebook 06).

    ``groups``: ``{"all" | strategy: {class: ClassShare}}``; ``frames``: frames per group;
    ``empty``: frames per group whose map is all zero (they carry no saliency, so the saliency
    shares of a group sum to 1 unless all its maps are empty, when they are all 0). ``grid``: the
    (rows, columns) the map resolves, when known; fewer than ``MIN_MAP_ROWS`` rows and the shares
    are not meaningful (a map of one row cannot tell the sky from the road).
    """
    groups: dict
    frames: dict
    empty: dict
    grid: tuple | None = None

    @property
    def meaningful(self) -> bool:
        """False when the map is too coarse (fewer than ``MIN_MAP_ROWS`` rows) to be read by class."""
        return self.grid is None or self.grid[0] >= MIN_MAP_ROWS

    def __getitem__(self, group: str) -> dict:
        return self.groups[group]

    def sums_to_one(self) -> bool:
        """Each group with a non-empty map has saliency shares summing to 1, pixel shares too."""
        return all(abs(sum(s.pixels for s in by_class.values()) - 1) < 1e-6 and
                   (self.empty[g] == self.frames[g] or abs(sum(s.saliency for s in by_class.values()) - 1) < 1e-6)
                   for g, by_class in self.groups.items())

    def to_json(self, classes=None) -> dict:
        """``{group: {"frames", "empty_maps", "map_grid", "meaningful", "classes": {class: {"saliency",
        "pixels", "enrichment"}}}}``."""
        grid = list(self.grid) if self.grid is not None else None
        return {g: {"frames": self.frames[g], "empty_maps": self.empty[g], "map_grid": grid, "meaningful": self.meaningful,
                    "classes": {name: {"saliency": s.saliency, "pixels": s.pixels, "enrichment": s.enrichment}
                                for name, s in by_class.items() if classes is None or name in classes}}
                for g, by_class in self.groups.items()}


def class_shares(maps, class_maps, strategies=None, grid=None) -> Shares:
    """:func:`explain.saliency_by_class` over all frames and over each strategy present
    (lane keeping, recovery, braking); ``class_maps`` already at the maps' size
    (:meth:`Explainer.class_maps`); ``grid``: the (rows, columns) the maps resolve
    (:meth:`Explainer.map_grid`), which flags a map too coarse to read by class."""
    maps, class_maps = np.asarray(maps), np.asarray(class_maps)
    strategies = np.full(len(maps), "all") if strategies is None else np.asarray(strategies)
    empty = maps.reshape(len(maps), -1).max(axis=1) <= 0
    keeps = {"all": np.ones(len(maps), bool)}
    keeps.update({g: strategies == g for g in GROUPS if (strategies == g).any()})
    return Shares({g: saliency_by_class(maps[k], class_maps[k], CLASSES) for g, k in keeps.items()},
                  {g: int(k.sum()) for g, k in keeps.items()}, {g: int((k & empty).sum()) for g, k in keeps.items()},
                  None if grid is None else tuple(int(v) for v in grid))


def where_it_looks(explainers_by_model: dict, frames: FrameSet, methods=METHODS) -> dict:
    """``{model: {method: Shares}}`` on rendered dashcam frames (notebook 06's table)."""
    if frames.class_maps is None:
        raise ExplainError(f"{frames.source} has no class maps: saliency by class needs dashcam frames rendered "
                           "with their class maps (drive_expert, or e2e-course explain --seed)")
    out = {}
    for name, ex in explainers_by_model.items():
        cropped = ex.class_maps(frames.class_maps)
        x = ex.inputs(frames.frames)
        out[name] = {m: class_shares(ex.maps_of_inputs(x, check_method(m, "method")), cropped, frames.strategies,
                                     ex.map_grid(x, m))
                     for m in methods}
    return out


def format_shares(results: dict, classes=SHARE_CLASSES) -> str:
    """The saliency-by-class table as text: per model, method and strategy, each class as
    "saliency share / pixel share" in percent (notebook 06, ``e2e-course explain``); a map too
    coarse to read by class (:attr:`Shares.meaningful`) is listed with its size and no shares."""
    head = f"{'model':19} {'method':15} {'map':>6} {'frames':13} {'n (empty)':>9}" + "".join(f"{c:>13}" for c in classes)
    lines = [head, "-" * len(head)]
    for model, by_method in results.items():
        for method, shares in by_method.items():
            grid = "x".join(map(str, shares.grid)) if shares.grid else "-"
            for g, by_class in shares.groups.items():
                cells = "".join(f"{100 * by_class[c].saliency:6.0f} /{100 * by_class[c].pixels:3.0f}%" for c in classes) \
                    if shares.meaningful else f"   not meaningful: fewer than {MIN_MAP_ROWS} rows"
                lines.append(f"{DISPLAY_NAMES.get(model, model):19} {METHOD_LABELS[method]:15} {grid:>6} "
                             f"{GROUP_LABELS.get(g, g):13} {f'{shares.frames[g]} ({shares.empty[g]})':>9}{cells}")
    return "\n".join(lines)


@dataclass(frozen=True)
class MethodChoice:
    """The method ``e2e-course explain`` picked by default, and the checks that picked it (notebook 06)."""
    method: str
    checks: dict           # method -> RandomizationCheck, in the order tried

    @property
    def check(self) -> RandomizationCheck:
        return self.checks[self.method]

    @property
    def passed(self) -> bool:
        return self.check.passed


def choose_method(explainer: Explainer, x, order=AUTO_ORDER) -> MethodChoice:
    """The first method of ``order`` whose randomisation check passes on ``explainer``'s model and
    the inputs ``x``; if none passes, the last one tried (its check says it failed)."""
    checks = {}
    for method in order:
        checks[method] = randomization_check(explainer.model, x, method, explainer.output,
                                             layers=explainer.layers_for(method, x))
        if checks[method].passed:
            break
    return MethodChoice(method, checks)


def plot_class_shares(shares: Shares, title: str = "", classes=SHARE_CLASSES, ax=None):
    """Bars of the saliency share per class for each strategy, beside the class's share of the
    pixels (grey): a bar above the grey one is looked at more than its size (notebook 06)."""
    plt = pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3))
    groups = [g for g in ("all", *GROUPS) if g in shares.groups]
    width = 0.8 / (len(groups) + 1)
    x = np.arange(len(classes))
    ax.bar(x, [100 * shares["all"][c].pixels for c in classes], width, color="0.75", label="share of pixels")
    colours = {"all": "k", "lane_center": "tab:blue", "recovery": "tab:orange", "braking": "tab:red"}
    for k, g in enumerate(groups, 1):
        ax.bar(x + k * width, [100 * shares[g][c].saliency for c in classes], width, color=colours.get(g),
               label=f"saliency, {GROUP_LABELS[g]}")
    ax.set_xticks(x + width * len(groups) / 2, classes)
    title = title or "share of saliency against share of pixels"
    if not shares.meaningful:
        title += f" (a {shares.grid[0]}x{shares.grid[1]} map: not meaningful)"
    ax.set(xlabel="scene class", ylabel="% of the total", title=title)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    return ax.figure


def _image_axes(ax, img, label: str = "", title: str = "") -> None:
    ax.imshow(img)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
    if label:
        ax.set_ylabel(label, fontsize=8)
    if title:
        ax.set_title(title, fontsize=8)


def plot_maps(frames, maps_by_row: dict, explainer: Explainer, titles=None, size: float = 2.2, shares=None,
              suptitle: str = ""):
    """A grid: the region each frame shows the model (top row), then one row of overlays per entry
    of ``maps_by_row`` (label -> (N, 66, 200) maps), and with ``shares`` (:class:`Shares`) the
    saliency-by-class bars below (notebook 06, ``e2e-course explain``'s summary figure)."""
    plt = pyplot()
    seen = explainer.seen(frames)
    rows = [("model input", None)] + list(maps_by_row.items())
    n = len(seen)
    row_h = size * seen.shape[1] / seen.shape[2] + 0.3            # an image row and its title
    heights = [row_h] * len(rows) + ([3.0] if shares is not None else [])
    fig = plt.figure(figsize=(max(size * n, 7), sum(heights) + 0.4 * bool(suptitle)))
    grid = fig.add_gridspec(len(heights), n, height_ratios=heights)
    for r, (label, maps) in enumerate(rows):
        for c, img in enumerate(seen):
            _image_axes(fig.add_subplot(grid[r, c]), img if maps is None else overlay(img, maps[c]),
                        label if c == 0 else "", titles[c] if r == 0 and titles is not None else "")
    if shares is not None:
        plot_class_shares(shares, ax=fig.add_subplot(grid[len(rows), :]))
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    return fig
