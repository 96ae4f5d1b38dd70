"""Balancing the recorded frames (paper IV-B; notebook 02).

:func:`balance` returns frame indices (with repeats) and a :class:`BalanceReport`. The steps,
in order, each optional and deterministic under ``seed``:

1. drop ``drop_straight`` of the straight (|steering| <= ``straight_threshold``, normalised),
   forward-throttle frames: the "car only goes straight" fix;
2. keep ``turn_copies`` copies of every frame with |steering| > ``turn_threshold`` (0.3);
3. optional histogram-bin balancing: cap each of ``hist_bins`` steering bins at the count a
   flat histogram would have;
4. re-weight the strategy mix to ``target_mix`` (e.g. the paper's 45/20/35): the strategies it
   names keep their combined count, shared in the target proportions (repeats where a
   strategy is short); strategies it does not name are kept as they are.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..errors import CourseError
from .dataset import FRAME_TAGS


class BalanceError(CourseError, ValueError):
    """Balancing settings that do not fit the data (or leave nothing)."""


@dataclass(frozen=True)
class BalanceConfig:
    turn_threshold: float = 0.3       # |steering| / 100 above which a frame is a turn
    turn_copies: int = 2              # paper: turns doubled
    straight_threshold: float = 0.05  # |steering| / 100 at or below which a frame is straight
    drop_straight: float = 0.5        # fraction of straight forward-throttle frames dropped
    hist_bins: int | None = None      # e.g. 21 for histogram-bin balancing; None = off
    target_mix: dict | None = None    # {"lane_center": 45, "recovery": 20, "braking": 35}

    def __post_init__(self):
        if not 0 <= self.turn_threshold <= 1 or not 0 <= self.straight_threshold <= 1:
            raise BalanceError("turn_threshold and straight_threshold are normalised steering in [0, 1]")
        if int(self.turn_copies) != self.turn_copies or self.turn_copies < 1:
            raise BalanceError(f"turn_copies must be an integer >= 1, got {self.turn_copies}")
        if not 0.0 <= self.drop_straight <= 1.0:
            raise BalanceError(f"drop_straight must be a fraction in [0, 1], got {self.drop_straight}")
        if self.hist_bins is not None and (int(self.hist_bins) != self.hist_bins or self.hist_bins < 2):
            raise BalanceError(f"hist_bins must be an integer >= 2 or None, got {self.hist_bins}")
        if self.target_mix is not None:
            bad = [k for k in self.target_mix if k not in FRAME_TAGS]
            if bad:
                raise BalanceError(f"target_mix: unknown strategy {bad}; expected some of {FRAME_TAGS}")
            if any(not np.isfinite(v) or v < 0 for v in self.target_mix.values()) or sum(self.target_mix.values()) <= 0:
                raise BalanceError(f"target_mix weights must be >= 0 with a positive sum, got {self.target_mix}")

    def to_dict(self) -> dict:
        return asdict(self)


NO_BALANCE = BalanceConfig(turn_copies=1, drop_straight=0.0)


def categories(controls: np.ndarray, config: BalanceConfig = BalanceConfig()) -> dict[str, np.ndarray]:
    """Boolean masks: turn, straight_forward, braking."""
    s = np.abs(controls[:, 0]) / STEERING_MAX
    return {"turn": s > config.turn_threshold,
            "straight_forward": (s <= config.straight_threshold) & (controls[:, 1] > 0),
            "braking": controls[:, 1] < 0}


def _counts(controls, strategies, config: BalanceConfig) -> dict:
    c = {"frames": int(len(controls))}
    c.update({k: int(m.sum()) for k, m in categories(controls, config).items()})
    names, n = np.unique(strategies, return_counts=True)
    c["per_strategy"] = {str(k): int(v) for k, v in zip(names, n)}
    return c


# 21 bins, the middle one [-0.05, 0.05) holds "straight"
HIST_EDGES = np.concatenate([[-1.0], np.linspace(-0.95, 0.95, 20), [1.0]])


def side_by_side_histogram(columns: dict, edges=HIST_EDGES, width: int = 24, label: str = "steer/100") -> str:
    """Histograms of several arrays side by side as text, one line per bin:
    ``side_by_side_histogram({"before": s0, "after": s1})``."""
    counts = {k: np.histogram(np.clip(v, edges[0], edges[-1]), bins=edges)[0] for k, v in columns.items()}
    lines = [f"{label:>15} " + " ".join(f"{k:>7} {'':{width}}" for k in counts)]
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        cells = []
        for c in counts.values():
            n, top = int(c[i]), max(int(c.max()), 1)
            cells.append(f"{n:7d} " + ("#" * int(round(width * n / top))).ljust(width))
        lines.append((f"[{lo:+5.2f},{hi:+5.2f}) " + " ".join(cells)).rstrip())
    return "\n".join(lines)


@dataclass
class BalanceReport:
    before: dict
    after: dict
    steps: list = field(default_factory=list)      # (step name, frames after it)
    steer_before: np.ndarray | None = None           # normalised steering before / after
    steer_after: np.ndarray | None = None
    throttle_before: np.ndarray | None = None
    throttle_after: np.ndarray | None = None
    config: BalanceConfig = field(default_factory=BalanceConfig)

    def text(self) -> str:
        rows = [("frames", self.before["frames"], self.after["frames"]),
                (f"turns |s|>{self.config.turn_threshold:g}", self.before["turn"], self.after["turn"]),
                (f"straight |s|<={self.config.straight_threshold:g}, thr>0", self.before["straight_forward"], self.after["straight_forward"]),
                ("braking", self.before["braking"], self.after["braking"])]
        for k in sorted(set(self.before["per_strategy"]) | set(self.after["per_strategy"])):
            rows.append((f"strategy {k}", self.before["per_strategy"].get(k, 0), self.after["per_strategy"].get(k, 0)))
        out = [f"{'':30}{'before':>9}{'after':>9}"]
        for name, b, a in rows:
            pb = 100 * b / max(self.before["frames"], 1)
            pa = 100 * a / max(self.after["frames"], 1)
            out.append(f"{name:30}{b:9d}{a:9d}   ({pb:4.1f}% -> {pa:4.1f}%)" if name != "frames"
                       else f"{name:30}{b:9d}{a:9d}")
        out.append("steps: " + ", ".join(f"{n} -> {k}" for n, k in self.steps))
        if self.steer_before is not None:
            out += ["", "steering histogram:",
                    side_by_side_histogram({"before": self.steer_before, "after": self.steer_after})]
        return "\n".join(out)

    def __str__(self) -> str:
        return self.text()


def _resample(idx: np.ndarray, n: int, rng) -> np.ndarray:
    """``n`` of ``idx``: a random subset if n <= len, else whole copies plus a random rest."""
    if n <= len(idx):
        return rng.choice(idx, size=n, replace=False)
    reps, rest = divmod(n, len(idx))
    return np.concatenate([np.tile(idx, reps), rng.choice(idx, size=rest, replace=False)])


def _checked_indices(controls: np.ndarray, strategies, indices) -> tuple:
    controls = np.asarray(controls, np.float32)
    if controls.ndim != 2 or controls.shape[1] != 2:
        raise BalanceError(f"controls must be (N, 2) [steering, throttle], got {controls.shape}")
    strategies = (np.full(len(controls), "unknown") if strategies is None else np.asarray(strategies))
    if len(strategies) != len(controls):
        raise BalanceError(f"{len(strategies)} strategies for {len(controls)} frames")
    idx = np.arange(len(controls)) if indices is None else np.asarray(indices, np.int64)
    if len(idx) and (idx.min() < 0 or idx.max() >= len(controls)):
        raise BalanceError(f"indices must lie in 0..{len(controls) - 1}")
    bad = ~np.isfinite(controls[idx]).all(1) | (np.abs(controls[idx, 0]) > STEERING_MAX) \
        | (np.abs(controls[idx, 1]) > THROTTLE_MAX)
    if bad.any():
        i = int(idx[np.flatnonzero(bad)[0]])
        raise BalanceError(f"frame {i}: label {controls[i].tolist()} is NaN or out of range")
    if len(idx) == 0:
        raise BalanceError("nothing to balance: the dataset (or split) is empty")
    return controls, strategies, idx


def drop_straight(idx, controls, config: BalanceConfig, rng) -> np.ndarray:
    """Step 1: drop a fraction of the straight forward-throttle frames."""
    straight = np.flatnonzero(categories(controls[idx], config)["straight_forward"])
    drop = rng.choice(straight, size=int(round(config.drop_straight * len(straight))), replace=False)
    return np.delete(idx, drop)


def copy_turns(idx, controls, config: BalanceConfig) -> np.ndarray:
    """Step 2: ``turn_copies`` copies of every turn frame."""
    turn = categories(controls[idx], config)["turn"]
    return np.concatenate([idx] + [idx[turn]] * (config.turn_copies - 1))


def cap_bins(idx, controls, config: BalanceConfig, rng) -> tuple[np.ndarray, int]:
    """Step 3: at most a flat histogram's count in each steering bin; returns (indices, cap)."""
    s = controls[idx, 0] / STEERING_MAX
    b = np.clip(np.digitize(s, np.linspace(-1, 1, config.hist_bins + 1)[1:-1]), 0, config.hist_bins - 1)
    cap = int(np.ceil(len(idx) / max(len(np.unique(b)), 1)))
    return np.concatenate([_resample(idx[b == k], min(cap, int((b == k).sum())), rng) for k in np.unique(b)]), cap


def match_mix(idx, strategies, config: BalanceConfig, rng) -> np.ndarray:
    """Step 4: the named strategies keep their combined count, shared in ``target_mix`` proportions."""
    mix = {k: float(v) for k, v in config.target_mix.items() if v > 0}
    named = np.isin(strategies[idx], list(mix))
    missing = [k for k in mix if not (strategies[idx] == k).any()]
    if missing:
        raise BalanceError(f"target_mix asks for {missing} but the data holds no such frames "
                           f"(it has {sorted(set(strategies[idx].tolist()))}); record them or change target_mix")
    total, weight = int(named.sum()), sum(mix.values())
    parts = [idx[~named]] + [_resample(idx[strategies[idx] == k], int(round(total * v / weight)), rng)
                             for k, v in mix.items()]
    return np.concatenate(parts)


def balance(controls: np.ndarray, strategies=None, config: BalanceConfig | None = None,
            seed: int = 0, indices=None) -> tuple[np.ndarray, BalanceReport]:
    """Indices into ``controls`` (sorted, with repeats) and the report; see the module doc.

    ``controls`` is (N, 2) [steering, throttle] in paper units (``ds.controls``);
    ``strategies`` the (N,) strategy names (``ds.strategies``); ``indices`` restricts
    balancing to a subset (the training split).
    """
    config = config or BalanceConfig()
    controls, strategies, idx0 = _checked_indices(controls, strategies, indices)
    rng, idx, steps = np.random.default_rng(seed), idx0, []
    if config.drop_straight > 0:
        idx = drop_straight(idx, controls, config, rng)
        steps.append((f"drop {config.drop_straight:.0%} straight", len(idx)))
    if config.turn_copies > 1:
        idx = copy_turns(idx, controls, config)
        steps.append((f"turns x{config.turn_copies}", len(idx)))
    if config.hist_bins:
        idx, cap = cap_bins(idx, controls, config, rng)
        steps.append((f"cap {config.hist_bins} bins at {cap}", len(idx)))
    if config.target_mix:
        idx = match_mix(idx, strategies, config, rng)
        steps.append(("mix " + "/".join(f"{v:g}" for v in config.target_mix.values() if v > 0), len(idx)))
    if len(idx) == 0:
        raise BalanceError(f"no frames left after balancing with {config}; lower drop_straight or check the data")
    idx = np.sort(idx)
    report = BalanceReport(_counts(controls[idx0], strategies[idx0], config),
                           _counts(controls[idx], strategies[idx], config), steps,
                           controls[idx0, 0] / STEERING_MAX, controls[idx, 0] / STEERING_MAX,
                           controls[idx0, 1] / THROTTLE_MAX, controls[idx, 1] / THROTTLE_MAX, config)
    return idx, report


def balance_dataset(ds, config: BalanceConfig | None = None, seed: int = 0, indices=None):
    """:func:`balance` on an opened dataset (``ds.controls``, ``ds.strategies``)."""
    return balance(ds.controls, ds.strategies, config, seed=seed, indices=indices)


def dataset_balance_report(ds, config: BalanceConfig | None = None, seed: int = 0) -> str:
    """The text ``e2e-course dataset-info`` prints: counts before/after and steering histograms."""
    if len(ds) == 0:
        return "balance: the dataset is empty"
    config = config or BalanceConfig()
    _, report = balance_dataset(ds, config, seed=seed)
    head = (f"balance (drop {config.drop_straight:.0%} of straight forward frames, turns |s|>{config.turn_threshold} "
            f"x{config.turn_copies}" + (f", {config.hist_bins} bins" if config.hist_bins else "")
            + (f", mix {config.target_mix}" if config.target_mix else "") + f", seed {seed}):")
    q = np.percentile(np.abs(ds.controls[:, 0]) / STEERING_MAX, [50, 90, 99])
    scale = (f"|steering|/100: median {q[0]:.3f}, 90th percentile {q[1]:.3f}, 99th {q[2]:.3f}"
             + (" (few frames pass turn_threshold: see notebook 02 on scaling it)"
                if q[2] <= config.turn_threshold else ""))
    return head + "\n" + report.text() + "\n" + scale

