"""``ContinuumFit``: fit the Chebyshev backbone model to an ideal continuum-robot shape.

The class docstring below is the environment's manual (Gymnasium's layout).
"""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from contirob_gym.envs import _core
from contirob_gym.kinematics import DEFAULT_SEGMENTS, forward_kinematics
from contirob_gym.tasks import Task

if TYPE_CHECKING:
    from contirob_gym.datasets import ShapeSet
    from contirob_gym.envs.reading import TargetReading
    from contirob_gym.envs.rendering import ShapeRenderer

#: Frames per second of rendered episodes (``RecordVideo`` uses it).
RENDER_FPS = 10


class ContinuumFitEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""Identify a continuum robot's shape by fitting the Chebyshev/SE(3) backbone model.

    ## Description

    Shape identification as in the source paper: an ideal configuration of a tendon-driven
    continuum robot (the closed-loop Cosserat-rod shapes of docs/design.md §3, or model shapes
    in the synthetic variant) is to be reproduced by the backbone model of docs/design.md §1,

    $$u_a(s) = \frac{1}{L} \sum_{i=0}^{K-1} c_{a,i}\, T_i(2 s / L - 1), \quad a \in \{x, y\},$$

    integrated as $g' = g\,\widehat{(u, e_3)}$, $g(0) = I$. Each step nudges the $2K$ coefficients
    and costs one model evaluation (the benchmark's budget unit, docs/design.md §5). The score is
    the paper's two objectives at the division points $s_i = i L / 8$: the shape deviation MSE1 and
    the tool-centre-point (TCP) approach-vector deviation MSE2.

    ## Action Space

    `Box(-1, 1, (2K,), float32)`: coefficient increments in units of `max_step`, flat layout
    `(c_x0, ..., c_x{K-1}, c_y0, ..., c_y{K-1})`. After each action the coefficients are clipped to
    the task's box `Task.bounds()`: the wide box $|c| \le 2\pi$ for protocol 1's tasks (what the
    `-v0` ids pass), the physical box around the `train` optima for protocol 2's (a task name
    given to the class itself, and the `...Physical` ids); both contain every reference optimum
    with margin. An action that is not finite, outside `[-1, 1]` or of the wrong shape
    raises `ValueError`. Actions of any real dtype are accepted and converted exactly to float64
    (float16/32/64 in either byte order, signed and unsigned integers, lists of numbers); actions
    of another kind (complex, boolean, string (unicode or bytes) and object arrays) raise
    `ValueError` naming the kind, and the env is left unchanged.

    | Index       | Action                         | Min | Max | Coefficient change |
    |-------------|--------------------------------|-----|-----|--------------------|
    | 0 .. K-1    | increment of `c_x0 .. c_x{K-1}` | -1  | 1   | `max_step * a`     |
    | K .. 2K-1   | increment of `c_y0 .. c_y{K-1}` | -1  | 1   | `max_step * a`     |

    ## Observation Space

    `Box(low, high, (54 + 2K,), float32)` (60 values for K = 3, 64 for K = 5). Points are in units
    of the backbone length `L`, stored point by point `(x1, y1, z1, x2, ...)` for
    $s_1 = L/8, \dots, s_8 = L$ (the fixed base is left out).

    | Index          | Observation                                      | Min | Max |
    |----------------|--------------------------------------------------|-----|-----|
    | 0 .. 23        | ideal division points / L (as sensed, see noise) | -2  | 2   |
    | 24 .. 47       | model division points / L                        | -1  | 1   |
    | 48 .. 50       | ideal TCP vector $t_{ideal}(L)$                  | -1  | 1   |
    | 51 .. 53       | model TCP vector $t(L) = R(L) e_3$               | -1  | 1   |
    | 54 .. 53 + 2K  | coefficients normalised to the box, `c / bound`  | -1  | 1   |

    With `sensor_noise = sigma > 0` (the noisy-sensing variant) indices 0 .. 23 are a sensor
    reading: the ideal points plus independent Gaussian noise of standard deviation `sigma * L`
    per coordinate, drawn afresh at reset and at every step, as a shape sensor streams them. The
    TCP vector is observed without noise.

    With `sensing="task"` the ideal-point block is what the task's benchmark trials see
    (`Task.sensing`, the task's sensing contract): `Task.reading` of the target, one fixed
    reading per target (on a noisy task the ideal points plus `N(0, (sigma L)^2)` noise seeded by
    the task, the target's split and id, the same at every step and in every episode), with the
    unsensed division points of a partial-sensing task (`sparse`, `fewer`) observed as 0.

    With `target=TargetReading(points, tcp, length)` indices 0 .. 23 are `points / L` as given
    (unsensed points of a partial-sensing task with `sensing="task"` observed as 0) and
    48 .. 50 are `tcp`; no noise is ever drawn on them.

    ## Rewards

    After the action, with $p$ the model points, $q$ the ideal points the observation shows and
    $t$ the TCP vectors (docs/design.md §2):

    $$r = -(\mathrm{MSE1} + \mathrm{MSE2}), \quad
    \mathrm{MSE1} = \frac{1}{8} \sum_{i=1}^{8} \frac{|p(s_i) - q_i|^2}{L^2}, \quad
    \mathrm{MSE2} = |t(L) - t_{ideal}(L)|^2.$$

    `info["mse1"]` and `info["mse2"]` are the two terms, so `reward == -(info["mse1"] +
    info["mse2"])` exactly. With `sensing="task"` on a partial-sensing task, `MSE1` is the mean over
    the sensed points only (as the benchmark's masked problem), not over all eight. In the noisy
    variant the reward sees the same noisy reading as the observation (what a real system can
    compute; its expectation is the true fitness plus the constant $3 \sigma^2$), while
    `info["fitness"]`, `info["best_fitness"]` and success use the noise-free ideal shape. Other
    `info` keys: `fitness` (true MSE1 + MSE2), `best_fitness` (lowest true fitness over this
    episode's steps; `inf` before the first step), `optimum` (the shape's reference optimum at K),
    `evaluations` (steps charged to the budget; the start shown by `reset` is free), `is_success`,
    `target_index` (int index of the ideal shape in the split), `target_id` (its id in the dataset,
    `str(env.unwrapped.targets.ids[target_index])`, the id the benchmark records) and `coeffs` (the
    current coefficients, flat, float64).

    With `target=` (a target given as data) the env knows only the reading: the reward is as
    above, `fitness` and `best_fitness` are the fitness on the reading (`fitness == -reward`),
    `optimum` is `nan` (unknown), `is_success` is always `False`, `target_index` is 0 and
    `target_id` is the reading's `target_id` label.

    ## Starting State

    `reset` draws, in this order from the env's generator: the ideal shape uniformly from the
    split (unless `options["target_index"]` picks one), the start coefficients when
    `start="random"` (uniform in the central half of the box, $|c| \le \pi$ for the default
    box), and the first sensor reading when `sensor_noise > 0`. `start="zeros"` (default) starts
    from the straight backbone. Reset options: `target_index` (int index into the split) and
    `start` (`"zeros"`, `"random"` or explicit coefficients of shape `(2K,)` or `(2, K)` inside
    the box); any other key raises `ValueError` listing the valid ones. The option's former name
    `target_id` still works the same and warns `DeprecationWarning`. With `target=` the split is
    the one reading: `target_index` 0.

    ## Episode End

    - Termination: success, `fitness <= success_factor * optimum + success_atol` (within 10 % of
      the reference optimum by default, with a 1e-6 floor for the synthetic task's zero optima).
      With `sensing="task"` the rule is the task's protocol's (`Task.success_rule`, one
      definition in `contirob_gym.scoring`): `2 optimum + 1e-9` for protocol 2's tasks, the
      leaderboards' success; `1.1 optimum + 1e-6` for protocol 1's. With `target=` there is no
      optimum and the env never terminates: whoever holds the target's optimum decides success
      (protocol 3's isolated trials: the parent process, on its counted evaluation).
    - Truncation: after `max_episode_steps = 200` steps, the paper's budget of 200 evaluations
      (applied by `gymnasium.make`'s `TimeLimit`; the vector env counts it itself).

    ## Arguments

    | Parameter        | Type          | Default   | Description                                  |
    |------------------|---------------|-----------|----------------------------------------------|
    | `task`           | `str`, `Task` | `"paper"` | task name of `tasks.TASKS` (targets, K, box) |
    | `split`          | `str`         | `"train"` | split of the targets: train, val or test     |
    | `max_step`       | `float`       | `0.2`     | coefficient change (rad) of an action of 1   |
    | `start`          | `str`         | `"zeros"` | start coefficients: `"zeros"` or `"random"`  |
    | `sensor_noise`   | `float`       | `0.0`     | reading noise std, units of L (<= 0.05)      |
    | `success_factor` | `float`       | `1.1`     | success: fitness <= factor * optimum + atol  |
    | `success_atol`   | `float`       | `1e-06`   | absolute success tolerance on the fitness    |
    | `n_segments`     | `int`         | `48`      | Magnus segments (rounded up to 8 k)          |
    | `render_mode`    | `str`, `None` | `None`    | `"human"` or `"rgb_array"`                   |
    | `sensing`        | `str`         | `"legacy"`| `"legacy"` or `"task"` (below)               |
    | `target`         | `TargetReading`, `None` | `None` | the one target, as data (below)    |

    `sensing` decides whose sensing rules apply. `"legacy"` (the default, what the `-v0` ids
    register): all eight points observed, noise only from `sensor_noise` (a fresh draw per step),
    success from `success_factor` and `success_atol`. It refuses (`ValueError`) a task whose
    sensing it cannot honour: a partial-sensing task (`task="sparse"`, `"fewer"`), or a noisy task
    (`task="noisy"`) unless `sensor_noise` is the task's (as `ContinuumFitNoisyPhysical-v0`
    registers). `"task"` (what the `...Physical-v1` ids register): the task's sensing contract
    and success rule, as the benchmark runner applies them (`Task.sensing`, `Task.reading`,
    `Task.success_rule`); `sensor_noise`, `success_factor` and `success_atol` must then be left
    at their defaults (or equal the task's), else `ValueError`.

    `target` (a `contirob_gym.envs.TargetReading`: sensed division points, TCP vector, length)
    makes the env fit that one target, given as data: it loads no dataset for its targets and
    knows no optimum (the task still gives `K` and the box; a physical box is derived from the
    task's `train` split). Every episode fits the reading; the env only truncates. Sensor noise
    on the reading is refused (`sensor_noise > 0` with `sensing="legacy"`: `ValueError`); a noisy
    task's reading is passed as the target itself, with `sensing="task"`. `env.targets` then
    raises `ValueError`; `env.target` is the reading (`None` otherwise). It is a constructor
    keyword of every registered id (`gymnasium.make(id, target=...)`), which otherwise behave
    exactly as before.

    Any other keyword raises `ValueError` listing these names. Registered variants, in protocol
    1's wide box (task names read in protocol 1): `ContinuumFit-v0` (`task="paper"`: the
    one-segment robot's ideal shapes, K = 3), `ContinuumFitSynthetic-v0` (`task="synthetic"`:
    model shapes, optimum 0), `ContinuumFitNoisy-v0` (`task="paper", sensor_noise=0.01`) and
    `ContinuumFitSShape-v0` (`task="s-shape"`: the two-segment robot's S-shapes, K = 5); in
    protocol 2's physical box, with the task's sensing (`sensing="task"`):
    `ContinuumFitPhysical-v1` (`task="paper"`), `ContinuumFitSyntheticPhysical-v1`,
    `ContinuumFitNoisyPhysical-v1` (`task="noisy"`: its noise without `sensor_noise`) and
    `ContinuumFitSShapePhysical-v1`, any task of `tasks.TASKS` passed as `task=` (for example
    `"sparse"`) observed as it senses. Superseded by them, with the legacy sensing:
    `ContinuumFitPhysical-v0`, `ContinuumFitSyntheticPhysical-v0`, `ContinuumFitNoisyPhysical-v0`
    (`task="noisy", sensor_noise=0.01`) and `ContinuumFitSShapePhysical-v0`, also registered
    under their first ids `ContinuumFit-v1`, `ContinuumFitSynthetic-v1`, `ContinuumFitNoisy-v1`
    and `ContinuumFitSShape-v1` (aliases); making any of these warns `DeprecationWarning` that it
    is out of date, naming its `-v1`, and makes the env it always made.

    ## Version History

    - v0: initial release. Amended in place (dynamics and rewards unchanged): the reset option
      `target_id` renamed `target_index` (the old name deprecated), `info["target_index"]` added
      and `info["target_id"]` now the dataset's shape id (it was the index); actions of a
      non-real kind (complex, boolean, string, object) raise `ValueError`.
      The ids register task names (plain JSON, so their specs survive `EnvSpec.to_json` and
      pickling; entry point `contirob_gym.envs.protocol1_env`), which they read in protocol 1: a
      task name passed to a `-v0` id names protocol 1's task (before, protocol 2's of that
      name, in the physical box); the registered behaviour is unchanged.
    - Names: protocol 2's envs (the v1 below) are the `...Physical` ids, a different task
      (another box, another protocol) rather than a newer version of the protocol-1 envs, so
      names of their own (Gymnasium takes `ContinuumFit-v1` for the successor of
      `ContinuumFit-v0` and tells its users to upgrade). Their first ids, `ContinuumFit-v1` and
      its variants, remain registered as aliases of them.
    - v1 of the protocol-1 names (`ContinuumFit-v1`, `ContinuumFitSynthetic-v1`,
      `ContinuumFitNoisy-v1`, `ContinuumFitSShape-v1`, now aliases of `ContinuumFitPhysical-v0`
      and its variants): protocol 2's tasks in the physical box, otherwise the v0 rules (every
      point observed, `sensor_noise` drawn per step, success `1.1 optimum + 1e-6`); their
      registered behaviour is unchanged. Amended in place: a task those rules cannot honour is
      refused with `ValueError` instead of being observed wrongly (before, `task="sparse"` or
      `"fewer"` showed all eight points and `task="noisy"` without `sensor_noise` was
      noise-free).
    - `sensing="task"` (a constructor keyword, default `"legacy"`, so no registered id changes):
      the task's sensing contract (its sensed points only, its fixed reading per target) and its
      protocol's success rule, the leaderboards' `2 optimum + 1e-9` for protocol 2.
    - `...Physical-v1` (`ContinuumFitPhysical-v1`, `ContinuumFitSyntheticPhysical-v1`,
      `ContinuumFitNoisyPhysical-v1`, `ContinuumFitSShapePhysical-v1`): the `...Physical-v0` env
      with `sensing="task"`, the fixed protocol-2 behaviour. A partial-sensing task observes only
      its sensed points (unsensed ones as 0) and the reward's MSE1 is over them; a noisy task
      shows its fixed reading per target (`ContinuumFitNoisyPhysical-v1` registers no
      `sensor_noise`: the task's is used, so `task=` may name any task); an episode succeeds at
      `2 optimum + 1e-9` (v0: `1.1 optimum + 1e-6`). A genuine upgrade, hence a new version of
      the same names: `gymnasium.make` of a `...Physical-v0` id warns that it is out of date and
      names `v1`, and of an alias (`ContinuumFit-v1`, ...) that it makes the superseded env,
      naming the `...Physical-v1` id. Both keep making exactly the env they made.
    - `target` (a constructor keyword, default `None`, so no registered id changes): a target
      given as data (`TargetReading`), with no dataset and no optimum in the env; it truncates
      only. For benchmark protocol 3, whose isolated workers hold a target's reading only.
    """

    # gymnasium declares ``metadata`` without ClassVar, though it is class-level data
    metadata: ClassVar[dict[str, Any]] = {  # type: ignore[misc]
        "render_modes": ["human", "rgb_array"],
        "render_fps": RENDER_FPS,
    }

    def __init__(
        self,
        task: str | Task = "paper",
        split: str = "train",
        max_step: float = 0.2,
        start: str = "zeros",
        sensor_noise: float = 0.0,
        success_factor: float = 1.1,
        success_atol: float = 1e-6,
        n_segments: int = DEFAULT_SEGMENTS,
        render_mode: str | None = None,
        sensing: str = "legacy",
        target: TargetReading | None = None,
        **unknown: Any,
    ) -> None:
        if unknown:
            raise ValueError(
                f"unknown ContinuumFitEnv argument(s) {sorted(unknown)}; valid arguments: "
                f"{argument_names()}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.config = _core.make_config(
            task,
            split,
            max_step,
            start,
            sensor_noise,
            success_factor,
            success_atol,
            n_segments,
            sensing,
            target,
        )
        self.render_mode = render_mode
        self._batch = _core.Batch(self.config, 1)
        K = self.config.task.K
        self._action_shape = (2 * K,)
        self.action_space = spaces.Box(-1.0, 1.0, self._action_shape, dtype=np.float32)
        self.observation_space = observation_space(K)
        self._renderer: ShapeRenderer | None = None

    @property
    def K(self) -> int:
        """Chebyshev modes per axis."""
        return self.config.task.K

    @property
    def targets(self) -> ShapeSet:
        """The :class:`~contirob_gym.datasets.ShapeSet` the episodes draw from (``ValueError``
        for an env made with ``target=``, which has none)."""
        shapes = self._batch.shapes
        if shapes is None:
            raise ValueError(
                "this env was made with target= (a TargetReading): it has no target set; "
                "env.target is its one target"
            )
        return shapes

    @property
    def target(self) -> TargetReading | None:
        """The target given as data (``target=``), or ``None`` (targets from the task)."""
        return self.config.target

    @property
    def coeffs(self) -> np.ndarray:
        """Current coefficients, shape ``(2, K)`` (a copy)."""
        return self._batch.coeffs[0].copy()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        batch = self._batch
        a = _core.as_actions(action, "action")
        if a.shape != self._action_shape:
            raise ValueError(f"action must have shape {self._action_shape}, got shape {a.shape}")
        batch.actions[0] = a
        batch.act[0] = True
        batch.check_actions()
        if batch.noise_scale > 0:
            batch.read(0, self.np_random)
        batch.advance()
        info = batch.info(0)
        reward = -(info["mse1"] + info["mse2"])
        if self.render_mode == "human":
            self.render()
        return batch.obs[0].copy(), reward, info["is_success"], False, info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        batch = self._batch
        batch.reset_row(0, self.np_random, _core.reset_options(options))
        batch.advance()
        if self.render_mode == "human":
            self.render()
        return batch.obs[0].copy(), batch.info(0)

    def render(self) -> np.ndarray | None:
        from contirob_gym.envs.rendering import render_env

        return render_env(
            self, "ContinuumFit-v0", lambda: frame_data(self._batch, 0, self.config.n_segments)
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def observation_space(K: int) -> spaces.Box:
    """The observation box of the layout table in :class:`ContinuumFitEnv`."""
    high = np.ones(_core.obs_size(K), dtype=np.float32)
    high[_core.IDEAL_POINTS] = _core.IDEAL_POINT_LIMIT
    return spaces.Box(-high, high, dtype=np.float32)


def argument_names() -> list[str]:
    """Constructor keywords of :class:`ContinuumFitEnv` (the variant arguments)."""
    params = inspect.signature(ContinuumFitEnv.__init__).parameters.values()
    return [p.name for p in params if p.name != "self" and p.kind is p.POSITIONAL_OR_KEYWORD]


def frame_data(batch: _core.Batch, b: int, n_segments: int) -> dict[str, Any]:
    """What :class:`~contirob_gym.envs.rendering.ShapeRenderer` draws for row ``b``."""
    tid = int(batch.target[b])
    model = forward_kinematics(batch.coeffs[b], batch.length, n_segments)
    if batch.shapes is None:  # a target given as data: the polyline through base and reading
        sensed = batch.mask if batch.partial else np.ones(len(batch.true[b]), dtype=bool)
        ideal = np.vstack([np.zeros((1, 3)), batch.true[b][sensed]])
    else:
        ideal = batch.shapes.backbone[tid]
    return {
        "ideal_backbone": ideal,
        "ideal_points": batch.true[b],
        "sensed_points": batch.seen[b] if batch.seen is not batch.true else None,
        "model_backbone": model.positions,
        "model_points": batch.model_points(b),
        "mse1": float(batch.state[b, 0]),
        "mse2": float(batch.state[b, 1]),
        "evaluations": int(batch.evals[b]),
    }
