"""SkillLibrary: trained skills on disk as weights + a JSON manifest, one folder per operator.

This is what skill transfer (StowHammer -> MakeCoffee) and the demo load. A skill is only
reusable where its observation means the same thing, so the manifest records the observation
layout (the named segments of EXTRACT's output) and `load` refuses a target whose layout differs,
naming the first segment that does. The manifest also records the operator's name and
signature, the algorithm, training steps, the task it was trained in and the league_ms version.

Layout on disk::

    <root>/<operator>/manifest.json            human-readable, written last (atomically)
    <root>/<operator>/weights-<id>.ckpt        checked checkpoint (checkpoint.py) of the learner
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

import league_ms
from league_ms.skills.checkpoint import atomic_write_text, load_checkpoint, save_checkpoint
from league_ms.skills.layout import LayoutError, ObservationLayout
from league_ms.skills.ppo import PPO, PPOConfig
from league_ms.skills.sac import SAC, SACConfig
from league_ms.skills.training import config_dict
from league_ms.symbolic.structs import LiftedOperator

MANIFEST_VERSION = 1
WEIGHTS_KIND = "skill-weights"
_ALGORITHMS: dict[str, tuple[type[Any], type[Any]]] = {
    "sac": (SAC, SACConfig),
    "ppo": (PPO, PPOConfig),
}


class SkillLibraryError(RuntimeError):
    """A skill could not be saved or loaded; the message names the skill and the file."""


class SkillNotFoundError(SkillLibraryError):
    pass


class ObservationLayoutMismatchError(SkillLibraryError):
    """The library's skill was trained on a different observation layout than the target's."""


@dataclass(frozen=True)
class SkillManifest:
    """Everything about a saved skill except its weights (manifest.json)."""

    operator: str
    parameters: tuple[tuple[str, str], ...]
    """The lifted operator's signature: (variable, type) pairs in parameter order."""
    observation: ObservationLayout
    act_dim: int
    algorithm: str
    training_steps: int
    task: str
    """The task the skill was trained in (its origin for transfer)."""
    league_ms_version: str
    config: dict[str, Any]
    """The algorithm config the learner was built with."""
    weights: str = "weights.ckpt"
    """File name of the weights checkpoint next to the manifest."""
    format_version: int = MANIFEST_VERSION

    def to_json(self) -> dict[str, Any]:
        return {
            "format_version": self.format_version,
            "operator": self.operator,
            "parameters": [list(p) for p in self.parameters],
            "observation": self.observation.to_json(),
            "act_dim": self.act_dim,
            "algorithm": self.algorithm,
            "training_steps": self.training_steps,
            "task": self.task,
            "league_ms_version": self.league_ms_version,
            "config": self.config,
            "weights": self.weights,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any], where: Path) -> SkillManifest:
        try:
            version = int(data["format_version"])
            if version != MANIFEST_VERSION:
                raise SkillLibraryError(
                    f"{where}: manifest format version {version}, this league_ms reads "
                    f"{MANIFEST_VERSION}"
                )
            return cls(
                operator=str(data["operator"]),
                parameters=tuple((str(v), str(t)) for v, t in data["parameters"]),
                observation=ObservationLayout.from_json(data["observation"]),
                act_dim=int(data["act_dim"]),
                algorithm=str(data["algorithm"]),
                training_steps=int(data["training_steps"]),
                task=str(data["task"]),
                league_ms_version=str(data["league_ms_version"]),
                config=dict(data["config"]),
                weights=str(data["weights"]),
                format_version=version,
            )
        except (KeyError, TypeError, ValueError, LayoutError) as e:
            raise SkillLibraryError(f"{where}: malformed manifest ({e})") from e


@dataclass
class LoadedSkill:
    """A skill ready to act (or to continue training: `learner` is a full SAC/PPO)."""

    manifest: SkillManifest
    learner: SAC | PPO

    def act(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        return self.learner.act(obs, deterministic)


def _signature(operator: LiftedOperator | str, parameters: Sequence[tuple[str, str]] | None):
    if isinstance(operator, LiftedOperator):
        return operator.name, tuple((v.name, v.type.name) for v in operator.parameters)
    return str(operator), tuple((str(v), str(t)) for v, t in (parameters or ()))


class SkillLibrary:
    """A folder of saved skills keyed by lifted operator name."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)

    def _dir(self, operator: str) -> Path:
        return self.root / operator

    def names(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if (p / "manifest.json").is_file())

    def __contains__(self, operator: object) -> bool:
        name = operator.name if isinstance(operator, LiftedOperator) else str(operator)
        return (self._dir(name) / "manifest.json").is_file()

    def save(
        self,
        operator: LiftedOperator | str,
        learner: SAC | PPO,
        layout: ObservationLayout,
        task: str,
        parameters: Sequence[tuple[str, str]] | None = None,
    ) -> Path:
        """Save `learner` as the skill of `operator`; returns the manifest path.

        Weights go to a new file and the manifest that names them is replaced atomically after,
        so a crash at any point leaves either the old skill or the new one, never a mix.
        """
        name, signature = _signature(operator, parameters)
        algorithm = next(
            (k for k, (cls, _) in _ALGORITHMS.items() if isinstance(learner, cls)), None
        )
        if algorithm is None:
            raise SkillLibraryError(
                f"skill {name}: cannot save a {type(learner).__name__} (known: SAC, PPO)"
            )
        if layout.dim != learner.obs_dim:
            raise SkillLibraryError(
                f"skill {name}: observation layout has {layout.dim} dims ({layout}) but the "
                f"learner takes {learner.obs_dim}"
            )
        manifest = SkillManifest(
            operator=name,
            parameters=signature,
            observation=layout,
            act_dim=learner.act_dim,
            algorithm=algorithm,
            training_steps=learner.env_steps,
            task=task,
            league_ms_version=league_ms.__version__,
            config=config_dict(learner.cfg),
            weights=f"weights-{uuid.uuid4().hex[:12]}.ckpt",
        )
        folder = self._dir(name)
        save_checkpoint(folder / manifest.weights, {"learner": learner.state_dict()}, WEIGHTS_KIND)
        path = folder / "manifest.json"
        atomic_write_text(path, json.dumps(manifest.to_json(), indent=2) + "\n")
        for old in folder.glob("weights-*.ckpt"):  # only now is the previous version unused
            if old.name != manifest.weights:
                old.unlink(missing_ok=True)
        return path

    def manifest(self, operator: LiftedOperator | str) -> SkillManifest:
        name = operator.name if isinstance(operator, LiftedOperator) else str(operator)
        path = self._dir(name) / "manifest.json"
        if not path.is_file():
            raise SkillNotFoundError(
                f"skill {name!r} is not in the library at {self.root} (has: "
                f"{', '.join(self.names()) or 'nothing'})"
            )
        try:
            data = json.loads(path.read_text("utf-8"))
        except json.JSONDecodeError as e:
            raise SkillLibraryError(f"{path}: manifest is not valid JSON ({e})") from e
        return SkillManifest.from_json(data, path)

    def load(
        self,
        operator: LiftedOperator | str,
        layout: ObservationLayout | None,
        device: str | torch.device = "cpu",
        act_dim: int | None = None,
    ) -> LoadedSkill:
        """Load the skill of `operator` for a target whose observation layout is `layout`.

        Refuses (ObservationLayoutMismatchError) when the saved layout differs from `layout`,
        and when a LiftedOperator is given whose signature differs from the saved one.
        `layout=None` skips the check (inspection only).
        """
        m = self.manifest(operator)
        if layout is not None:
            diff = m.observation.mismatch(layout, ("in the library", "in the target"))
            if diff is not None:
                raise ObservationLayoutMismatchError(
                    f"skill {m.operator} (trained in {m.task}) cannot run on this target: "
                    f"observation layout mismatch, {diff}. "
                    f"Library: {m.observation}; target: {layout}"
                )
        if isinstance(operator, LiftedOperator):
            _, signature = _signature(operator, None)
            if signature != m.parameters:
                raise SkillLibraryError(
                    f"skill {m.operator}: saved signature {list(m.parameters)} differs from "
                    f"the target operator's {list(signature)}"
                )
        if act_dim is not None and act_dim != m.act_dim:
            raise SkillLibraryError(
                f"skill {m.operator}: saved act_dim {m.act_dim}, target env has {act_dim}"
            )
        if m.algorithm not in _ALGORITHMS:
            raise SkillLibraryError(
                f"skill {m.operator}: unknown algorithm {m.algorithm!r} (known: "
                f"{', '.join(_ALGORITHMS)})"
            )
        learner_cls, cfg_cls = _ALGORITHMS[m.algorithm]
        cfg_fields = {k: tuple(v) if isinstance(v, list) else v for k, v in m.config.items()}
        try:
            cfg = cfg_cls(**cfg_fields)
        except TypeError as e:
            raise SkillLibraryError(
                f"skill {m.operator}: config does not fit {cfg_cls.__name__} ({e})"
            ) from e
        learner = learner_cls(m.observation.dim, m.act_dim, cfg, device)
        state = load_checkpoint(
            self._dir(m.operator) / m.weights, WEIGHTS_KIND, map_location=device
        )
        learner.load_state_dict(state["learner"])
        return LoadedSkill(m, learner)
