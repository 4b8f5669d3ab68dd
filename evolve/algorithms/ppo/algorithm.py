"""PPO (Schulman et al. 2017), the gradient baseline users compare evolution against.

An actor (the `[policy]` MLP, and for a Box action space a learned state-independent log std) and
a separate value network (`value_hidden`, the policy's activation, one linear output), trained
together by one Adam on the clipped surrogate, the value loss and the entropy bonus
(`evolve.algorithms.ppo.objective`), over `epochs` passes of shuffled minibatches, each step's
gradient clipped to a global norm.

A generation is one rollout of the current policy: `evaluation.episodes` whole episodes played in
lockstep by evolve's pool, with sampled actions. Stable-Baselines3 instead steps each env slot a
fixed number of steps and carries unfinished episodes over to the next rollout; evolve's
evaluations play whole episodes from seeds derived from (run seed, generation, episode), which is
what makes a run bit-identical for any workers, backend and resume point, so an env's state never
outlives a generation. The time limit still truncates an episode, and GAE then bootstraps from the
value of its final observation, as SB3 does (0 after a terminal state). The batch is every step of
the generation's episodes, so its size varies; a minibatch is `minibatch_size` steps of it (the
last of an epoch up to that), and a batch smaller than one minibatch is one minibatch.

With `normalize_reward`, the rewards PPO learns from are divided by the running std of the
discounted return, then clipped (SB3's `VecNormalize(norm_reward=True)`); the history and the
held-out returns are the env's own. Observation normalisation is evolve's (`policy.normalize_obs`).
The champion is the current policy; its greedy actions (the arg-max, or the mean squashed or
clipped as `policy.box_actions` says) are the held-out evaluation's.
"""

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from threadpoolctl import threadpool_limits

from evolve import invariants
from evolve.algorithms import gradients
from evolve.algorithms.optimizers import Adam, prefixed, unprefixed
from evolve.algorithms.ppo import objective
from evolve.algorithms.ppo.representation import GaussianVectors
from evolve.config.fields import setting
from evolve.core.algorithm import POLICY_GRADIENT, Algorithm, Recorded, Records
from evolve.errors import UsageError
from evolve.policies.heads import BoxHead
from evolve.policies.initialisers import orthogonal
from evolve.policies.normalization import Moments, ObsStats
from evolve.policies.vectors import ParameterVectors

if TYPE_CHECKING:
    from evolve.config import Config, Sources
    from evolve.config.sections import PolicySection
    from evolve.envs import EnvInfo
    from evolve.evaluation import Evaluation
    from evolve.policies.base import Representation

ADAM_EPS = 1e-5  # Stable-Baselines3's PPO optimizer
#: The history's extra columns: the generation's learning rate, and the means over its minibatches
#: of the loss's pieces (as Stable-Baselines3 logs them; empty when it learned nothing).
COLUMNS = ("learning_rate", "policy_loss", "value_loss", "entropy", "clip_fraction")
RETURN_EPS = 1e-8  # SB3 VecNormalize's epsilon under the square root


@dataclass(frozen=True)
class PPOSettings:
    """The `[ppo]` section (defaults: Stable-Baselines3's PPO)."""

    learning_rate: float = setting(3e-4, above=0.0, doc="Adam learning rate")
    lr_decay: bool = setting(
        False, doc="decay the learning rate linearly to 0 over decay_env_steps"
    )
    decay_env_steps: int = setting(
        0, low=0, doc="training env steps of the decay (0: run.max_env_steps)"
    )
    discount: float = setting(0.99, low=0.0, high=1.0, doc="discount factor gamma")
    gae_lambda: float = setting(0.95, low=0.0, high=1.0, doc="GAE lambda")
    clip_range: float = setting(0.2, above=0.0, doc="clip range eps of the probability ratio")
    clip_range_vf: float = setting(
        0.0, low=0.0, doc="clip range of the value prediction's change (0: not clipped)"
    )
    ent_coef: float = setting(0.0, low=0.0, doc="weight of the entropy bonus")
    vf_coef: float = setting(0.5, low=0.0, doc="weight of the value loss")
    max_grad_norm: float = setting(0.5, above=0.0, doc="global gradient-norm clip")
    epochs: int = setting(10, low=1, doc="passes over a generation's steps")
    minibatch_size: int = setting(64, low=1, doc="steps per gradient step")
    normalize_advantage: bool = setting(True, doc="standardise advantages in each minibatch")
    normalize_reward: bool = setting(
        False, doc="divide rewards by the running std of the discounted return"
    )
    reward_clip: float = setting(10.0, above=0.0, doc="clip of the scaled rewards")
    log_std_init: float = setting(0.0, doc="initial log std of Box actions")
    value_hidden: tuple[int, ...] = setting([64, 64], low=1, doc="value network's hidden layers")


class PPO(Algorithm[PPOSettings]):
    """Proximal policy optimisation on evolve's MLPs: a generation is one rollout and its epochs."""

    name = "ppo"
    Settings = PPOSettings
    needs = POLICY_GRADIENT
    records = Records(columns=COLUMNS)
    config_defaults: ClassVar[dict[str, dict[str, Any]]] = {
        "policy": {"hidden": [64, 64], "activation": "tanh"},
        "evaluation": {"episodes": 8},
        "run": {"generations": 1000},
    }

    @classmethod
    def representation_for(
        cls, settings: PPOSettings, policy: "PolicySection", info: "EnvInfo"
    ) -> "Representation[Any]":
        """The `[policy]` MLP's rows, with a log std per action dimension for a Box space."""
        plain = ParameterVectors.from_policy(policy, info)
        if isinstance(plain.layout.head, BoxHead):
            return GaussianVectors(plain.layout)
        return plain

    @classmethod
    def resolve_config(
        cls, settings: PPOSettings, config: "Config", info: "EnvInfo", sources: "Sources | None"
    ) -> PPOSettings:
        """The decay's budget from the run's; a minibatch no generation can fill is refused.

        The decay runs over env steps, never generations: `resume --generations` may raise the
        generation limit, and a resumed run must go on as if it had never stopped.
        """
        episodes, steps = config.evaluation.episodes, config.env.max_episode_steps
        if settings.minibatch_size > episodes * steps:
            origin = sources.origin("ppo", "minibatch_size") if sources else "config"
            raise UsageError(
                f"{origin}: ppo.minibatch_size = {settings.minibatch_size}: must be at most the "
                "steps a generation can play (evaluation.episodes x env.max_episode_steps = "
                f"{episodes} x {steps} = {episodes * steps})"
            )
        budget = settings.decay_env_steps or config.run.max_env_steps
        if settings.lr_decay and not budget:
            origin = sources.origin("ppo", "lr_decay") if sources else "config"
            raise UsageError(
                f"{origin}: ppo.lr_decay = true: decays over env steps: set run.max_env_steps "
                "or ppo.decay_env_steps"
            )
        return replace(settings, decay_env_steps=budget)

    def __init__(
        self,
        settings: PPOSettings,
        representation: ParameterVectors,
        rng: np.random.Generator,
    ):
        super().__init__(settings, representation, rng)
        actor = representation.layout
        critic = gradients.value_layout(actor.sizes[0], settings.value_hidden, actor.activation)
        k = actor.head.n_outputs if isinstance(actor.head, BoxHead) else 0
        self.shape = objective.Parameters(actor, critic, k)
        self.theta = np.concatenate(
            [
                orthogonal(actor, 0.01, rng),
                np.full(k, float(settings.log_std_init)),
                orthogonal(critic, 1.0, rng),
            ]
        )
        self.adam = Adam(self.shape.size, lr=settings.learning_rate, eps=ADAM_EPS)
        self.returns = ObsStats.empty(1)  # of the discounted returns, for `normalize_reward`
        self.env_steps = 0  # played by the generations told so far: the decay's progress
        self.learned: dict[str, float] = {}  # the last generation's `COLUMNS`
        self.coefficients = objective.Coefficients(
            settings.clip_range,
            settings.clip_range_vf,
            settings.vf_coef,
            settings.ent_coef,
            settings.normalize_advantage,
        )

    def ask(self) -> np.ndarray:
        """The current policy (the actor, and its log std for a Box space), the one candidate."""
        return self.theta[: self.shape.actor.n_params + self.shape.n_log_std].astype(np.float32)[
            None
        ]

    def record(self, champion: int | None) -> Recorded:
        """The generation's learning rate and the means of its loss's pieces (`COLUMNS`)."""
        return Recorded(values=self.learned)

    def tell(self, fitness: np.ndarray, evaluation: "Evaluation | None" = None) -> None:
        """Learn from the generation's episodes: GAE, then `epochs` of minibatch Adam steps."""
        if evaluation is None or not evaluation.trajectories:
            raise ValueError("PPO learns from its recorded episodes: tell it the evaluation")
        self.env_steps += evaluation.env_steps
        self.learned = {}
        if evaluation.failed[0]:
            return  # NaN/inf met: nothing to learn from; the session has already warned
        # One BLAS thread: the products are small (a thread pool costs more than it gains, and
        # far more on a loaded machine), and their bits never depend on the machine's cores.
        with (
            threadpool_limits(limits=1, user_api="blas"),
            np.errstate(over="ignore", invalid="ignore"),
        ):
            batch = self._batch(evaluation)
            if not all(np.isfinite(a).all() for a in (batch.advantages, batch.returns)):
                return
            self.adam.lr = self._learning_rate()
            terms = []
            for _ in range(self.settings.epochs):
                order = self.rng.permutation(len(batch.obs))
                for rows in np.array_split(order, -(-len(order) // self.settings.minibatch_size)):
                    gradient, pieces = objective.loss_gradient(
                        self.shape, self.theta, batch[rows], self.coefficients
                    )
                    if not np.isfinite(gradient).all():
                        continue
                    gradient = objective.clipped_by_norm(gradient, self.settings.max_grad_norm)
                    self.theta = self.adam.step(self.theta, -gradient)
                    terms.append(pieces)
            if terms:
                self.learned = {
                    "learning_rate": self.adam.lr,
                    **{k: float(np.mean([getattr(t, k) for t in terms])) for k in COLUMNS[1:]},
                }

    def _learning_rate(self) -> float:
        """The learning rate, decayed linearly with the part of the step budget left."""
        s = self.settings
        if not s.lr_decay:
            return s.learning_rate
        return s.learning_rate * max(1.0 - self.env_steps / s.decay_env_steps, 1e-8)

    def _batch(self, evaluation: "Evaluation") -> objective.Batch:
        """The generation's steps with their old log-probabilities, values, advantages, targets."""
        episodes = evaluation.trajectories
        actor, log_std, critic = self.shape.split(self.theta)
        obs = np.concatenate([e.obs for e in episodes])
        z = gradients.forward(self.shape.actor, actor, obs).z
        head = self.shape.actor.head
        actions = np.concatenate([e.actions for e in episodes])
        if isinstance(head, BoxHead) and log_std is not None:
            played = np.exp(log_std.astype(np.float32)).astype(np.float64)  # the workers' std
            actions = z + played * gradients.box_noise(head, evaluation)
        old_log_prob = gradients.head_log_prob(head, z, actions, log_std)
        values = gradients.forward(self.shape.critic, critic, obs).z[:, 0]
        rewards = self._scaled_rewards([e.rewards for e in episodes])
        final = [e.final_obs for e in episodes if not e.terminated and e.final_obs is not None]
        bootstrap = iter(
            gradients.forward(self.shape.critic, critic, np.stack(final)).z[:, 0] if final else []
        )
        advantages, targets = [], []
        start = 0
        s = self.settings
        for e, r in zip(episodes, rewards, strict=True):
            stop = start + len(e.obs)
            tail = next(bootstrap) if not e.terminated and e.final_obs is not None else 0.0
            a, target = objective.gae(r, values[start:stop], float(tail), s.discount, s.gae_lambda)
            advantages.append(a)
            targets.append(target)
            start = stop
        return objective.Batch(
            obs, actions, old_log_prob, values, np.concatenate(advantages), np.concatenate(targets)
        )

    def _scaled_rewards(self, rewards: list[np.ndarray]) -> list[np.ndarray]:
        """The rewards divided by the running std of the discounted return, and clipped.

        The running statistics first take in this generation's discounted returns
        G_t = gamma G_{t-1} + r_t (restarting at each episode), merged in episode order.
        """
        s = self.settings
        if not s.normalize_reward:
            return rewards
        for r in rewards:
            running = np.empty(len(r))
            total = 0.0
            for t, reward in enumerate(r):
                total = s.discount * total + reward
                running[t] = total
            if len(r):
                mean = running.mean()
                m2 = float(((running - mean) ** 2).sum())
                self.returns.add(Moments(np.array([len(r)]), np.array([[mean]]), np.array([[m2]])))
        scale = math.sqrt(float(self.returns.variance[0]) + RETURN_EPS)
        return [np.clip(r / scale, -s.reward_clip, s.reward_clip) for r in rewards]

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Actor, log std and value network, Adam's state, the return statistics, the counters."""
        arrays, meta = super().state()
        adam_arrays, adam_meta = self.adam.state()
        arrays = {
            **arrays,
            "theta": self.theta.copy(),
            **prefixed("adam", adam_arrays),
            **prefixed("returns", self.returns.to_arrays()),
        }
        meta = {
            **meta,
            "adam": adam_meta,
            "env_steps": self.env_steps,
        }
        return arrays, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Return to a saved state: finite parameters, Adam's state, the statistics, counters."""
        super().restore(arrays, meta)
        self.theta = invariants.real_array("theta", arrays["theta"], self.theta.shape)
        self.adam.restore(unprefixed("adam", arrays), meta["adam"])
        self.returns = ObsStats.from_arrays(unprefixed("returns", arrays), 1)
        self.env_steps = invariants.integer("env_steps", meta["env_steps"])
