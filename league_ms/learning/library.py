"""SkillLibrary: trained skills on disk as weights + a JSON manifest, one folder per operator.

This is what skill transfer (StowHammer -> MakeCoffee) and the demo load. A skill is only
reusable where its observation means the same thing, so the manifest records the observation
layout (the named segments of EXTRACT's output) and `load` refuses a target whose layout differs,
naming the first segment that does. The manifest also records the operator's name and
signature, the algorithm, training steps, the task it was trained in and the league_ms version.

A weights file is tied to its manifest both ways: the manifest records the file's SHA-256
(`weights_sha256`), and the file's checkpoint header repeats the operator and observation
layout; `load` (and `verify`) refuse a mismatch, naming both sides, so Place's weights copied
under Pick's name no longer load silently. A manifest written before the hash existed loads
with a one-line warning that prints the hash to pin it with.

Layout on disk::

    <root>/<operator>/manifest.json            human-readable, written last (atomically)
    <root>/<operator>/weights-<id>.ckpt        checked checkpoint (checkpoint.py) of the learner
"""

from __future__ import annotations

import json
import os
import sys
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch

import league_ms
from league_ms.learning.checkpoint import (
    atomic_write_text,
    inspect_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from league_ms.learning.layout import LayoutError, ObservationLayout
from league_ms.learning.ppo import PPO, PPOConfig
from league_ms.learning.sac import SAC, SACConfig
from league_ms.learning.training import config_dict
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
    weights_sha256: str | None = None
    """SHA-256 of the whole weights file (None: a manifest from before it was recorded)."""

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
            **({"weights_sha256": self.weights_sha256} if self.weights_sha256 else {}),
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
                weights_sha256=(
                    None if data.get("weights_sha256") is None else str(data["weights_sha256"])
                ),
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
        learned = learner.state_dict()
        learned.pop("anchor", None)  # a fine-tuning run's state, not the skill (SAC.anchor)
        weights = save_checkpoint(
            folder / manifest.weights,
            {"learner": learned},
            WEIGHTS_KIND,
            header={"operator": name, "observation": layout.to_json()},
        )
        _, digest = inspect_checkpoint(weights)  # the file as written, read back
        manifest = replace(manifest, weights_sha256=digest)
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

    def verify(self, operator: LiftedOperator | str) -> SkillManifest:
        """The manifest of `operator`, once its weights file is shown to be the one it was saved
        with: the file's SHA-256 is the manifest's, and the operator and observation layout the
        file's header repeats are the manifest's. Refuses (SkillLibraryError) naming both."""
        m = self.manifest(operator)
        mpath = self._dir(m.operator) / "manifest.json"
        wpath = self._dir(m.operator) / m.weights
        header, digest = inspect_checkpoint(wpath)
        if m.weights_sha256 is None:
            if mpath not in _WARNED:
                _WARNED.add(mpath)
                print(
                    f"league-ms: warning: {mpath} has no weights_sha256 (an older league_ms "
                    f"wrote it), so {m.weights} is unverified; pin it: "
                    f'"weights_sha256": "{digest}"',
                    file=sys.stderr,
                )
        elif digest != m.weights_sha256:
            raise SkillLibraryError(
                f"skill {m.operator}: {wpath} has sha256 {digest[:16]}..., but {mpath} was "
                f"saved with {m.weights_sha256[:16]}...: not this skill's weights"
            )
        saved_for = header.extra.get("operator")
        if saved_for is not None and saved_for != m.operator:
            raise SkillLibraryError(
                f"skill {m.operator}: {wpath} holds the weights of {saved_for} (its checkpoint "
                f"header), not of {m.operator} ({mpath})"
            )
        layout = header.extra.get("observation")
        if layout is not None and layout != m.observation.to_json():
            try:
                theirs: Any = ObservationLayout.from_json(layout)
            except (LayoutError, TypeError, ValueError, KeyError):
                theirs = layout
            raise SkillLibraryError(
                f"skill {m.operator}: {wpath} was saved for observation layout {theirs}, "
                f"{mpath} says {m.observation}"
            )
        return m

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
        m = self.verify(operator)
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
        mpath = self._dir(m.operator) / "manifest.json"
        try:
            cfg = cfg_cls(**cfg_fields)
        except (TypeError, ValueError) as e:  # an unknown field, or one out of range
            raise SkillLibraryError(
                f"skill {m.operator}: {mpath}: config does not fit {cfg_cls.__name__} ({e})"
            ) from e
        learner = learner_cls(m.observation.dim, m.act_dim, cfg, device)
        wpath = self._dir(m.operator) / m.weights
        state = load_checkpoint(wpath, WEIGHTS_KIND, map_location=device)
        try:
            learner.load_state_dict(state["learner"])
        except (KeyError, RuntimeError, ValueError) as e:  # tensors of another shape or skill
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise SkillLibraryError(
                f"skill {m.operator}: {wpath} does not fit the {m.algorithm} learner its "
                f"manifest describes ({first})"
            ) from e
        return LoadedSkill(m, learner)


_WARNED: set[Path] = set()
"""Manifests without a weights hash already warned about (once per process each)."""
