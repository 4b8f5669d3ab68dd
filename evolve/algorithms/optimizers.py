"""Gradient-ascent optimizers shared by the algorithms that estimate a gradient.

REINFORCE steps its analytic policy gradient with `Adam`; the evolution strategies step their
estimated search gradient with `Adam` or ClipUp. Each optimizer saves its state as arrays and JSON
metadata, for checkpoints without pickle.
"""

from typing import Any

import numpy as np

from evolve import invariants


def _ascent_inputs(
    params: np.ndarray, gradient: np.ndarray, shape: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Parameters and gradient as float64 arrays of the optimizer's shape; `ValueError` if not."""
    params = np.asarray(params, dtype=np.float64)
    g = np.asarray(gradient, dtype=np.float64)
    if params.shape != shape or g.shape != shape:
        raise ValueError(
            f"expected params and gradient shaped {shape}, got {params.shape}, {g.shape}"
        )
    return params, g


def prefixed(prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """`arrays` with keys renamed `prefix_key`, to store a part's (an optimizer's) beside others."""
    return {f"{prefix}_{key}": value for key, value in arrays.items()}


def unprefixed(prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays stored by `prefixed(prefix, ...)`, with their own keys again."""
    start = f"{prefix}_"
    return {key[len(start) :]: value for key, value in arrays.items() if key.startswith(start)}


class Adam:
    """Adam (Kingma & Ba 2015, Algorithm 1, with bias correction), stepping *up* the gradient.

    With g the gradient of the objective at step t = 1, 2, ...:
    m = beta1 * m + (1 - beta1) * g; v = beta2 * v + (1 - beta2) * g^2;
    m_hat = m / (1 - beta1^t); v_hat = v / (1 - beta2^t);
    params = params + lr * m_hat / (sqrt(v_hat) + eps).

    The plus sign makes this gradient ascent on J (Keras minimises Géron's loss, which is -J).
    eps = 1e-7 is Keras' default value, but here it is the epsilon of Algorithm 1, added to
    sqrt(v_hat); Keras adds it to the uncorrected sqrt(v) (the paper's "epsilon hat"), which differs
    only while 1 - beta2^t is far from 1, by less than eps / sqrt(1 - beta2^t) in the denominator.

    Attributes:
        m: `(D,)` float64 first-moment estimate.
        v: `(D,)` float64 second-moment estimate.
        t: the number of steps taken.

    """

    def __init__(
        self,
        n_params: int,
        lr: float = 0.01,
        beta1: float = 0.9,
        beta2: float = 0.999,
        eps: float = 1e-7,
    ) -> None:
        self.lr, self.beta1, self.beta2, self.eps = lr, beta1, beta2, eps
        self.m = np.zeros(n_params)
        self.v = np.zeros(n_params)
        self.t = 0

    def step(self, params: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """One ascent step; returns the new float64 parameters (the inputs are not modified)."""
        params, g = _ascent_inputs(params, gradient, self.m.shape)
        self.t += 1
        self.m = self.beta1 * self.m + (1 - self.beta1) * g
        self.v = self.beta2 * self.v + (1 - self.beta2) * g**2
        m_hat = self.m / (1 - self.beta1**self.t)
        v_hat = self.v / (1 - self.beta2**self.t)
        return params + self.lr * m_hat / (np.sqrt(v_hat) + self.eps)

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The optimizer's state, for a checkpoint without pickle.

        Returns:
            arrays: copies of `m` and `v`, for an `.npz`.
            meta: `t` and the hyperparameters, JSON-serialisable.

        """
        arrays = {"m": self.m.copy(), "v": self.v.copy()}
        meta = {
            "t": self.t,
            "lr": float(self.lr),
            "beta1": float(self.beta1),
            "beta2": float(self.beta2),
            "eps": float(self.eps),
        }
        return arrays, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Set this optimizer to a state returned by `state` (hyperparameters included).

        `invariants.BadState` (named as algorithms store it, `adam_v`, `adam.lr`) unless m is
        finite, v finite and >= 0, t an integer >= 0, lr and eps > 0 and the betas in [0, 1).
        """
        shape = self.m.shape
        self.m = invariants.real_array("adam_m", arrays["m"], shape)
        self.v = invariants.real_array("adam_v", arrays["v"], shape, low=0.0)
        self.t = invariants.integer("adam.t", meta["t"])
        self.lr = invariants.number("adam.lr", meta["lr"], above=0.0)
        self.beta1 = invariants.number("adam.beta1", meta["beta1"], low=0.0, below=1.0)
        self.beta2 = invariants.number("adam.beta2", meta["beta2"], low=0.0, below=1.0)
        self.eps = invariants.number("adam.eps", meta["eps"], above=0.0)


class ClipUp:
    """ClipUp (Toklu, Liskowski & Srivastava 2020), stepping *up* the gradient.

    With g the gradient estimate: v = momentum * v + step_size * g / ||g||; if ||v|| > max_speed,
    v = max_speed * v / ||v||; params = params + v. Only g's direction counts, so the step's
    length is set in parameter space, independent of the fitness scale; the paper suggests
    max_speed = 2 * step_size (the default) and momentum 0.9. A zero gradient has no direction
    and adds nothing to v (EvoTorch would divide by zero).

    >>> clipup = ClipUp(2, step_size=0.5, max_speed=1.0)
    >>> [clipup.step(np.zeros(2), np.array([3.0, 4.0])).round(6).tolist() for _ in range(3)]
    [[0.3, 0.4], [0.57, 0.76], [0.6, 0.8]]

    (The third velocity, 0.9 * (0.57, 0.76) + (0.3, 0.4), has norm 1.355 and is clipped to 1.)

    Attributes:
        velocity: `(D,)` float64, the last step taken.

    """

    def __init__(
        self,
        n_params: int,
        step_size: float,
        max_speed: float | None = None,
        momentum: float = 0.9,
    ) -> None:
        self.step_size = step_size
        self.max_speed = 2.0 * step_size if max_speed is None else max_speed
        self.momentum = momentum
        self.velocity = np.zeros(n_params)

    def step(self, params: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """One ascent step; returns the new float64 parameters (the inputs are not modified)."""
        params, g = _ascent_inputs(params, gradient, self.velocity.shape)
        norm = np.linalg.norm(g)
        push = self.step_size * g / norm if norm > 0 else np.zeros_like(g)
        velocity = self.momentum * self.velocity + push
        speed = np.linalg.norm(velocity)
        if speed > self.max_speed:
            velocity *= self.max_speed / speed
        self.velocity = velocity
        return params + velocity

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The optimizer's state, for a checkpoint without pickle.

        Returns:
            arrays: a copy of `velocity`, for an `.npz`.
            meta: the hyperparameters, JSON-serialisable.

        """
        meta = {
            "step_size": float(self.step_size),
            "max_speed": float(self.max_speed),
            "momentum": float(self.momentum),
        }
        return {"velocity": self.velocity.copy()}, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Set this optimizer to a state returned by `state` (hyperparameters included).

        `invariants.BadState` (named as algorithms store it, `clipup_velocity`,
        `clipup.max_speed`) unless the velocity is finite, the step size and the largest speed
        > 0, and the momentum in [0, 1].
        """
        shape = self.velocity.shape
        self.velocity = invariants.real_array("clipup_velocity", arrays["velocity"], shape)
        self.step_size = invariants.number("clipup.step_size", meta["step_size"], above=0.0)
        self.max_speed = invariants.number("clipup.max_speed", meta["max_speed"], above=0.0)
        self.momentum = invariants.number("clipup.momentum", meta["momentum"], low=0.0, high=1.0)
