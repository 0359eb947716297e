"""A lab's own saliency profile as a TOML file, and the profile a policy carries.

    name = "my-lab"
    environment = 5
    [gcs]
    speaking = 90
    [proxemics]
    personal = 600

Every key of :class:`~rlbam.world.saliency.SaliencyProfile` may be set; one left out keeps the
paper's value; an unknown key or a value of the wrong type is an error naming it
(``lab.toml: gcs.speking: unknown key``). ``examples/profile.toml`` lists every key with the
paper's values and what each means (docs/design.md#own-saliency-profile).

The profile a policy was trained with travels with it: the run config holds it (in the env's
settings), the exported policy file's meta record holds it, and the runtime scores and encodes
scenes with it (:func:`profile_of`). Numpy-free: the robot's runtime imports it.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rlbam.world.saliency import PAPER, PROFILES, SaliencyProfile, get_profile, profile_from_dict

META_KEY = "profile"  # where a policy file's meta record keeps its profile


def load_profile_toml(path: str | Path) -> SaliencyProfile:
    """A profile from a TOML file; a ValueError names the file and the key."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such profile file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the profile ({getattr(exc, 'strerror', None) or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None
    data.setdefault("name", path.stem)
    try:
        return profile_from_dict(data, where="profile")
    except ValueError as exc:
        raise ValueError(f"{path}: {str(exc).removeprefix('profile.').removeprefix('profile: ')}") from None


def resolve_profile(value: str | Path | SaliencyProfile | Mapping[str, Any]) -> SaliencyProfile:
    """A named profile (``paper``), a ``.toml`` file, a profile or its data."""
    if isinstance(value, (SaliencyProfile, Mapping)):
        return get_profile(value)
    text = str(value)
    if text in PROFILES:
        return PROFILES[text]
    if text.endswith(".toml") or Path(text).is_file():
        return load_profile_toml(text)
    raise ValueError(f"profile: {text!r} is neither a known profile ({', '.join(PROFILES)}) nor a .toml file")


def profile_digest(profile: SaliencyProfile) -> str:
    """A short content hash of a profile's tables (its name left out): equal tables, equal digest."""
    data = {k: v for k, v in profile.to_dict().items() if k != "name"}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:12]


def same_tables(a: SaliencyProfile, b: SaliencyProfile) -> bool:
    return profile_digest(a) == profile_digest(b)


def env_settings(profile: SaliencyProfile) -> dict[str, Any]:
    """What a run config's ``env`` gets for a profile: nothing for the paper's (so that the
    paper's configs, and the hashes of studies made with them, stay as they were), else its data."""
    return {} if same_tables(profile, PAPER) and profile.name == PAPER.name else {"profile": profile.to_dict()}


def profile_of_env(env: Mapping[str, Any] | None) -> SaliencyProfile:
    """The profile of a run config's ``env`` settings (the paper's when none is set)."""
    value = (env or {}).get("profile", "paper")
    return get_profile(value)


def profile_of(policy: Any) -> SaliencyProfile:
    """The profile a policy (its ``meta`` record) was trained with; the paper's for older files."""
    meta = getattr(policy, "meta", None) or {}
    data = meta.get(META_KEY)
    if data is None:
        return PAPER
    return profile_from_dict(data, where=f"policy meta {META_KEY}")


def check_profile(policy_profile: SaliencyProfile, given: SaliencyProfile | None, allow_mismatch: bool,
                  option: str = "--profile",
                  hint: str = "leave --profile out to use the policy's, or pass --allow-profile-mismatch") -> SaliencyProfile:
    """The profile to run a policy with: its own, or ``given`` if it has the same tables or the
    user said so (``allow_mismatch``). A policy scored with other tables than it learnt is wrong
    silently, so a difference is an error by default."""
    if given is None or same_tables(policy_profile, given):
        return policy_profile if given is None else given
    if allow_mismatch:
        return given
    raise ValueError(f"{option}: {given.name!r} differs from the profile the policy was trained with "
                     f"({policy_profile.name!r}, digest {profile_digest(policy_profile)} vs {profile_digest(given)}); "
                     f"{hint}")
