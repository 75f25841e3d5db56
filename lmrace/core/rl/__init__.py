"""Learning agents: a Gymnasium environment over the simulator, rewards, training glue.

The paper's end-to-end baselines (TD3 and SAC trained with the trajectory-aided-learning
reward) rebuilt on the ecosystem's tools:

- :mod:`~lmrace.core.rl.spaces`: the agent's observation (stacked, down-sampled scans plus
  the speed) and action mapping, as pure numpy functions shared by training and racing;
- :mod:`~lmrace.core.rl.rewards`: the TAL reward against a pure-pursuit expert, and a
  progress reward;
- :mod:`~lmrace.core.rl.env`: :class:`~lmrace.core.rl.env.RaceEnv`, a ``gymnasium.Env``
  registered as ``lmrace/Race-v0`` when the module is imported (or made in one call with
  ``gymnasium.make("lmrace.core.rl.env:lmrace/Race-v0", track="gbr")``);
- :mod:`~lmrace.core.rl.policy`: saving and loading Stable-Baselines3 policies;
- :mod:`~lmrace.core.rl.selection`: choosing the policy to keep by evaluation laps on the
  training track;
- :mod:`~lmrace.core.rl.train`: TD3 and SAC from Stable-Baselines3 configured as the
  paper, and the training run (``lmrace train``).

Gymnasium, Stable-Baselines3 and PyTorch come with the ``rl`` extra
(``pip install 'lmrace[rl]'``); this package imports them only where they are used, so
the rest of lmrace (and :mod:`~lmrace.core.rl.spaces`) works without them.
"""

from lmrace.errors import LmraceError

RL_EXTRA_HINT = "install the rl extra: pip install 'lmrace[rl]'"
"""How to get the learning libraries, for messages."""


class MissingExtraError(LmraceError):
    """Gymnasium, Stable-Baselines3 or PyTorch is not installed."""


def require_rl() -> None:
    """Raise :class:`MissingExtraError` unless the ``rl`` extra's libraries import."""
    try:
        import gymnasium  # noqa: F401
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise MissingExtraError(f"{exc.name or 'a library'} is missing: {RL_EXTRA_HINT}") from None
