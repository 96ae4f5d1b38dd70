"""DAgger's rollouts (Ross, Gordon and Bagnell, AISTATS 2011): the trained model drives, the
scripted expert labels every frame it visits (notebook 04).

Round ``i`` of DAgger rolls out a mixture: at each step the car executes the expert's controls
with probability ``beta_i`` and the model's otherwise, and every visited frame is recorded with
the expert's label. Aggregated with the earlier data and retrained on, these frames teach the
model what to do in the states *its own* mistakes lead to, which expert demonstrations never show.
"""
from __future__ import annotations

import numpy as np

from ...controls import Controls
from .base import Driver, DriverOutput, DriverSettingError


def beta_schedule(round_: int, decay: float = 0.5) -> float:
    """beta_i = decay^i: round 0 is the expert alone (the demonstrations), then the model takes over."""
    return float(decay ** round_)


class DaggerDriver(Driver):
    """Executes the expert (probability ``beta``) or the model; labels every frame with the expert's
    corrective steering and throttle, tagged ``dagger``."""

    name = "dagger"

    def __init__(self, model: Driver, expert, beta: float, seed: int = 0):
        if not 0.0 <= beta <= 1.0:
            raise DriverSettingError(f"DAgger beta={beta}: must be a probability in [0, 1]")
        self.model, self.expert, self.beta = model, expert, float(beta)
        self.rng = np.random.default_rng(seed)
        self.expert_steps = self.steps = 0

    def reset(self, seed=None, backend=None) -> None:
        self.model.reset(seed=seed, backend=backend)
        self.expert.reset(seed=seed, backend=backend)
        if seed is not None:
            self.rng = np.random.default_rng([seed, 11])

    def act(self, obs) -> DriverOutput:
        return self.act_after(obs, self.model.act(obs))

    def batch_partner(self) -> Driver:
        """The model: episodes driven side by side share its one batched forward; each keeps its own
        expert and draws (:func:`~e2e_course.drive.lockstep.run_lockstep`)."""
        return self.model

    def act_after(self, obs, partner: DriverOutput) -> DriverOutput:
        """The step given the model's decision ``partner`` on ``obs``: the expert's controls with
        probability ``beta``, else the model's; the expert's label either way."""
        expert = self.expert.act(obs)          # keeps the expert's own state (segments, throttle) going
        if partner.stop:                        # a NaN prediction: brake and end, as in evaluation
            return partner
        label = Controls.clipped(self.expert.lateral_law(obs.status), expert.controls.throttle)
        use_expert = self.rng.random() < self.beta
        self.steps += 1
        self.expert_steps += int(use_expert)
        return DriverOutput(expert.controls if use_expert else partner.controls, strategy="dagger", label=label)
