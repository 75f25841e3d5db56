"""Saved policies: Stable-Baselines3 ``.zip`` files that know how they see and act.

:func:`save_policy` writes the SB3 model (``model.save``) with one extra attribute,
``lmrace_policy``: the algorithm and the observation and action settings it was trained
with (SB3 stores an algorithm's attributes in the zip's ``data`` and restores them on
load). :func:`load_policy` reads it back as a :class:`LoadedPolicy`, whose :meth:`act`
is the deterministic policy on one observation: TD3's actor, SAC's tanh of the mean.
The racing planners (:mod:`lmrace.core.planners.learned`) need nothing else, so
``--set planner.model=PATH`` races any policy that ``lmrace train`` wrote.
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lmrace import __version__
from lmrace.core.config import ConfigError, from_dict
from lmrace.core.rl import require_rl
from lmrace.core.rl.spaces import OBS_DTYPE, ActionConfig, ObservationConfig
from lmrace.errors import LmraceError

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

META_ATTR = "lmrace_policy"
"""Attribute of the SB3 model that carries the lmrace metadata into the zip."""
ALGORITHMS = ("td3", "sac")
"""The algorithms lmrace trains."""


class PolicyFileError(LmraceError):
    """A policy file that cannot be read, or was not written by ``lmrace train``."""


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """The Stable-Baselines3 class of ``algo`` (``td3`` or ``sac``)."""
    from stable_baselines3 import SAC, TD3

    classes: dict[str, type[BaseAlgorithm]] = {"td3": TD3, "sac": SAC}
    if algo not in classes:
        raise LmraceError(f"unknown algorithm '{algo}' (available: {', '.join(ALGORITHMS)})")
    return classes[algo]


def save_policy(
    model: BaseAlgorithm,
    path: Path,
    algo: str,
    observation: ObservationConfig,
    action: ActionConfig,
) -> Path:
    """Write ``model`` and its lmrace metadata to ``path`` (atomically); return the path."""
    from lmrace.core.io import atomic_path

    setattr(
        model,
        META_ATTR,
        {
            "algo": algo,
            "observation": dataclasses.asdict(observation),
            "action": dataclasses.asdict(action),
            "lmrace_version": __version__,
        },
    )
    path = Path(path)
    with atomic_path(path) as tmp:  # the temporary name ends in .zip: SB3 keeps it
        model.save(tmp)
    return path


class LoadedPolicy:
    """A saved policy ready to race (deterministic actions, CPU).

    Attributes:
        algo: ``td3`` or ``sac``.
        observation: the observation settings it was trained with.
        action: the action settings it was trained with.
        path: the file.
    """

    def __init__(self, model: BaseAlgorithm, meta: dict[str, Any], path: Path) -> None:
        import torch

        self.path = path
        self.algo = str(meta["algo"])
        try:
            self.observation = from_dict(ObservationConfig, dict(meta["observation"]))
            self.action = from_dict(ActionConfig, dict(meta["action"]))
        except (ConfigError, KeyError, TypeError) as exc:
            raise PolicyFileError(f"{path}: malformed lmrace metadata ({exc})") from None
        self._policy = model.policy
        self._policy.set_training_mode(False)
        self._torch = torch
        expected = (self.observation.size,)
        if tuple(model.observation_space.shape) != expected:
            raise PolicyFileError(f"{path}: observation shape does not match its metadata")

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action, (2,) float64 in [-1, 1], for one (size,) observation."""
        x = self._torch.as_tensor(np.asarray(obs, dtype=OBS_DTYPE)[None, :])
        with self._torch.no_grad():
            a = self._policy._predict(x, deterministic=True)
        return a[0].numpy().astype(np.float64)


def read_metadata(path: Path) -> dict[str, Any]:
    """The lmrace metadata of a policy file.

    Raises:
        PolicyFileError: missing file, not an SB3 zip, or no lmrace metadata.
    """
    from stable_baselines3.common.save_util import load_from_zip_file

    path = Path(path).expanduser()
    if not path.is_file():
        raise PolicyFileError(f"{path}: no such policy file")
    try:
        data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
    except (zipfile.BadZipFile, ValueError, KeyError, OSError) as exc:
        raise PolicyFileError(f"{path}: not a Stable-Baselines3 policy ({exc})") from None
    meta = (data or {}).get(META_ATTR)
    if not isinstance(meta, dict) or meta.get("algo") not in ALGORITHMS:
        raise PolicyFileError(f"{path}: no lmrace metadata (not written by lmrace train)")
    return meta


def load_policy(path: str | Path, algo: str | None = None) -> LoadedPolicy:
    """Load a policy written by :func:`save_policy`.

    Args:
        path: the ``.zip`` file.
        algo: the algorithm the caller races (``td3``/``sac``); a policy trained with the
            other one is refused.

    Raises:
        MissingExtraError: the rl extra is not installed.
        PolicyFileError: an unreadable file, or a policy of the other algorithm.
    """
    require_rl()
    path = Path(path).expanduser()
    meta = read_metadata(path)
    if algo is not None and meta["algo"] != algo:
        raise PolicyFileError(
            f"{path}: a {meta['algo']} policy; race it with --planner {meta['algo']}"
        )
    model = algorithm_class(meta["algo"]).load(path, device="cpu")
    return LoadedPolicy(model, meta, path)
